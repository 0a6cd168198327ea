"""``lqrl-study export --bids`` (issue 26): the official validator (bids-validator-deno) finds 0
errors in the export of a simulated study and of a session run with ``serve``, and every
warning it gives is explained in docs/sharing.md; the dataset's files carry the codebook;
``analyze`` on the dataset gives the study file's results.json; bad places are one line."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from app_helpers import free_port, short_protocol

from app.cli import export_bids
from app.cli.main import main
from study.bids import BidsStudy
from study.codebook import codebook, samples_table
from study.protocol import load_protocol
from study.store import Store

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
VALIDATOR = Path(sys.executable).with_name("bids-validator-deno")
DOCS = ROOT / "docs" / "sharing.md"

pytestmark = pytest.mark.skipif(not VALIDATOR.exists(),
                                reason="needs bids-validator-deno (the test extras)")


def validate(folder: Path) -> list[dict]:
    """The validator's issues (every row of every TSV, the derivative dataset too)."""
    r = subprocess.run([str(VALIDATOR), str(folder), "--format", "json", "--recursive",
                        "--max-rows", "-1"], capture_output=True, text=True, timeout=600)
    return json.loads(r.stdout)["issues"]["issues"]


def errors_and_unexplained(issues: list[dict]) -> tuple[list[dict], set[str]]:
    """The errors, and the warnings whose code (and key) docs/sharing.md does not explain."""
    docs = DOCS.read_text()
    errors = [i for i in issues if i["severity"] == "error"]
    warned = {i.get("subCode") or i["code"] for i in issues if i["severity"] == "warning"}
    return errors, {w for w in warned if f"`{w}`" not in docs}


@pytest.fixture(scope="module")
def simulated(bids_study, tmp_path_factory):
    """The run's simulated BIDS study (``bids_study``, tests/app/conftest.py), copied for a module
    (its tests add reports and exports to it)."""
    root = tmp_path_factory.mktemp("bids-copy")
    shutil.copytree(bids_study, root, symlinks=True, dirs_exist_ok=True)
    return root


def test_a_simulated_study_exported_as_bids_has_0_errors_and_explained_warnings(simulated):
    errors, unexplained = errors_and_unexplained(validate(simulated / "bids"))
    assert errors == []
    assert unexplained == set()


def test_analyze_on_the_bids_dataset_gives_the_study_files_results(simulated, capsys):
    capsys.readouterr()
    assert main(["analyze", str(simulated / "data"), "--out", str(simulated / "r1"),
                 "--json"]) == 0
    from_file = json.loads(capsys.readouterr().out)
    assert main(["analyze", str(simulated / "bids"), "--out", str(simulated / "r2"),
                 "--json"]) == 0
    from_bids = json.loads(capsys.readouterr().out)
    assert from_bids == from_file
    assert from_file["n_participants"] == 3 and from_file["measures"]
    derived = simulated / "bids" / "derivatives" / "lqrl-study"
    assert json.loads((derived / "results.json").read_text()) == from_file
    assert (simulated / "r1" / "results.json").read_bytes() == (
        simulated / "r2" / "results.json").read_bytes()


def test_the_dataset_says_what_it_is_and_carries_the_codebook(simulated):
    bids = simulated / "bids"
    desc = json.loads((bids / "dataset_description.json").read_text())
    assert desc["Name"] == "lqrl-study: paper (simulated participants)"
    assert desc["DatasetType"] == "raw" and desc["BIDSVersion"]
    assert desc["GeneratedBy"][0]["Name"] == "lqrl-study"
    assert "simulated participants" in desc["GeneratedBy"][0]["Description"]
    assert desc["Authors"] == ["A. Researcher", "B. Researcher"]  # --authors, --license
    assert desc["License"] == "CC0-1.0"
    readme = (bids / "README.md").read_text()
    assert "Authors: A. Researcher; B. Researcher." in readme and "License: CC0-1.0." in readme
    people = pd.read_csv(bids / "participants.tsv", sep="\t")
    assert list(people["participant_id"]) == ["sub-S01", "sub-S02", "sub-S03"]

    with Store(next((simulated / "data").glob("*.sqlite")), readonly=True) as store:
        attempts, protocol = store.trials(), store.protocol()
    motion = sorted(bids.glob("sub-*/motion/*_motion.tsv"))
    assert len(motion) == len(attempts)  # every attempt, familiarisation included
    assert {p.name.split("_")[1] for p in motion} == {f"task-{t}" for t in protocol.tasks}
    scans = pd.read_csv(bids / "sub-S01" / "sub-S01_scans.tsv", sep="\t")
    assert set(scans["kind"]) == {"practice", "recorded"}

    columns = [c.name for c in samples_table()]
    first = motion[0]
    channels = pd.read_csv(first.with_name(first.name.replace("_motion.tsv", "_channels.tsv")),
                           sep="\t")
    assert list(channels["name"]) == columns
    assert dict(zip(channels["name"], channels["units"], strict=True))["u_h_PS"] == "N.m"
    assert pd.read_csv(first, sep="\t", header=None).shape[1] == len(columns)
    side = json.loads(first.with_name(first.name.replace(".tsv", ".json")).read_text())
    assert side["SamplingFrequency"] == 1000 and side["MotionChannelCount"] == len(columns)

    events = pd.concat([pd.read_csv(p, sep="\t") for p in bids.glob("sub-*/motion/*_events.tsv")])
    assert {"ramp", "interaction"} <= set(events["trial_type"])
    assert set(events["trial_type"]) <= set(export_bids.EVENT_TYPES)

    beh = json.loads((bids / "task-questionnaire_beh.json").read_text())
    for item in protocol.questionnaire:
        assert beh[item.id]["LongName"] == item.text
        assert beh[item.id]["ReverseKeyed"] is item.reverse
        assert beh[item.id]["Levels"]["1"].endswith(item.anchors[0])
        assert set(beh[item.id]["Levels"]) == {str(v) for v in range(1, 8)}
    answers = pd.read_csv(bids / "sub-S02" / "beh" / "sub-S02_task-questionnaire_beh.tsv",
                          sep="\t")
    assert set(answers["strategy"]) == set(protocol.strategies)

    measures = pd.read_csv(bids / "derivatives" / "lqrl-study" / "measures.tsv", sep="\t")
    meanings = json.loads((bids / "derivatives" / "lqrl-study" / "measures.json").read_text())
    assert set(measures.columns) == set(meanings)
    assert len(measures) == 3 * len(protocol.strategies) * len(protocol.recorded_tasks)
    book = codebook(protocol).to_json()
    assert meanings["cost"] == book["measures"]["cost"]


def test_the_motion_files_read_back_bit_for_bit(simulated):
    """Every sample of the study file, read back from its BIDS motion file, is the same float64
    (the writer's shortest exact text, pandas' reader), NaN where it was NaN; the lateness
    (float32 s in the file, µs in the dataset) to float32 precision. Bit for bit holds on any
    machine: it is a property of the text format (shortest round-trip digits, a correctly
    rounded parser), not of a CPU's arithmetic."""
    (path,) = (simulated / "data").glob("*.sqlite")
    with Store(path) as store, BidsStudy(simulated / "bids") as shared:
        ids = [int(i) for i in store.trials()["trial_id"]]
        assert ids
        for trial in ids:
            mine, theirs = store.samples(trial), shared.samples(trial)
            assert mine.dtype.names == theirs.dtype.names
            for name in mine.dtype.names:
                a, b = mine[name], theirs[name]
                if name == "late":
                    np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-12)
                else:
                    np.testing.assert_array_equal(a, b, strict=True)


def test_refuses_a_folder_it_did_not_write_unless_forced_and_reruns_into_its_own(
        simulated, tmp_path, capsys):
    data, out = simulated / "data", tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert main(["export", str(data), "--bids", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--force" in err
    assert [p.name for p in out.iterdir()] == ["notes.txt"]
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # nothing staged left behind
    assert main(["export", str(data), "--bids", str(out), "--force"]) == 0
    assert not (out / "notes.txt").exists() and (out / "dataset_description.json").exists()
    assert main(["export", str(data), "--bids", str(out)]) == 0  # its own earlier export
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_a_failed_export_leaves_nothing(simulated, tmp_path, monkeypatch, capsys):
    def full(self, store):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(export_bids._Writer, "_questionnaire", full)
    assert main(["export", str(simulated / "data"), "--bids", str(tmp_path / "out")]) == 2
    assert "No space left on device" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_a_study_file_with_no_trials_is_one_line(tmp_path, capsys):
    protocol = load_protocol(short_protocol(tmp_path))
    with Store(tmp_path / "data" / "lqrl-study.sqlite", create=True, protocol=protocol,
               durable=False) as store:
        store.add_participant("P01")
    for argv in (["--bids", str(tmp_path / "bids")], ["--out", str(tmp_path / "csv")]):
        assert main(["export", str(tmp_path / "data"), *argv]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "no trials" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data", "short.toml"]


@pytest.mark.slow
def test_a_session_run_with_serve_exported_as_bids_has_0_errors(tmp_path):
    """serve on the twin: P01 registered, their first trial started, serve stopped mid-trial
    (the trial kept, aborted): its export validates."""
    data = tmp_path / "data"
    argv = [sys.executable, str(HERE / "serve_driver.py"), "serve", "--data", str(data),
            "--protocol", str(short_protocol(tmp_path, duration=30.0)), "--console-port",
            str(free_port()), "--participant-port", str(free_port())]
    serve = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True, start_new_session=True)
    try:
        for line in serve.stdout:
            if "trial running" in line:
                break
        os.kill(serve.pid, signal.SIGTERM)
        serve.communicate(timeout=120)
    finally:
        if serve.poll() is None:
            os.killpg(serve.pid, signal.SIGKILL)
            serve.wait()
    with Store(data / "lqrl-study.sqlite", readonly=True) as store:
        assert list(store.trials()["status"]) == ["aborted"]
        assert list(store.trials()["robot"]) == ["twin"]  # serve's --robot, on each trial
    assert main(["export", str(data), "--bids", str(tmp_path / "bids")]) == 0
    assert all("_tracksys-twin_" in p.name for p in (tmp_path / "bids").glob("sub-*/motion/*"
                                                                             "_motion.tsv"))
    errors, unexplained = errors_and_unexplained(validate(tmp_path / "bids"))
    assert errors == [] and unexplained == set()
    events = pd.concat([pd.read_csv(p, sep="\t")
                        for p in (tmp_path / "bids").glob("sub-*/motion/*_events.tsv")])
    assert "abort" in set(events["trial_type"])
    assert "No analysis" in (tmp_path / "bids" / "derivatives" / "lqrl-study" /
                             "README.md").read_text()


@pytest.mark.parametrize("flags, words", [
    (["--authors", "A. One; ; B. Two"], "--authors: names separated by ';'"),
    (["--authors", "A. One\tTab"], "--authors: plain text"),
    (["--license", "x" * 300], "--license: plain text"),
])
def test_bad_credits_are_one_line_exit_2_before_anything_is_written(simulated, tmp_path,
                                                                   capsys, flags, words):
    out = tmp_path / "bids"
    assert main(["export", str(simulated / "data"), "--bids", str(out), *flags]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_credits_without_bids_are_one_line_exit_2(simulated, tmp_path, capsys):
    out = tmp_path / "csv"
    assert main(["export", str(simulated / "data"), "--out", str(out),
                 "--license", "CC0-1.0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--license is for --bids" in err[0], err
    assert not out.exists()
