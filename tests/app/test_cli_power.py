"""`lqrl-study power`: the outputs a lab gets, the errors a person can cause (one line, exit 2,
nothing written), and --simulate on the Dask engine."""

import json
from pathlib import Path

import pytest
from app_helpers import short_protocol

from app.cli.main import main

DESIGN = (Path(__file__).resolve().parents[2] / "analysis" / "designs"
          / "example-cost.toml").read_text()


def _design(tmp_path, text=DESIGN):
    path = tmp_path / "design.toml"
    path.write_text(text)
    return path


def _run(capsys, *argv):
    try:
        code = main(["power", *argv])
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def test_design_run_writes_every_output_and_prints_power_json(tmp_path, capsys):
    out = tmp_path / "out"
    code, stdout, _ = _run(capsys, "--design", str(_design(tmp_path)), "--participants",
                           "6,12", "--sims", "300", "--seed", "4", "--out", str(out), "--json")
    assert code == 0
    res = json.loads(stdout)
    assert res["participants"] == [6, 12] and res["sims"] == 300
    assert res["engine"] == {"scheduler": "in-process", "workers": 1}
    m = res["measures"]["cost"]
    assert set(m["anova"]) == {"strategy", "task", "strategy:task"}
    assert set(m["simple_effects"]) == {"global", "local", "timing"}
    assert all(len(v) == 2 for v in [*m["anova"].values(), *m["simple_effects"].values()])
    # 3 pairs within each of 3 tasks, and 3 over all tasks
    assert len(m["posthoc"]) == 12
    assert {(p["task"], p["A"], p["B"]) for p in m["posthoc"]} >= {("global", "lqrl", "share"),
                                                                  ("all", "share", "deform")}
    assert all(len(p["power"]) == 2 and len(p["mcse"]) == 2 for p in m["posthoc"])
    # the task effect (means 13..77, sd 30) is certain; more people, more power
    assert m["anova"]["task"] == [1.0, 1.0] and m["smallest_n"]["anova"]["task"] == 6
    assert m["anova"]["strategy"][1] > m["anova"]["strategy"][0]
    for name in ("power.json", "power.csv", "power.png", "power.svg", "power.html"):
        assert (out / name).stat().st_size > 0
    assert json.loads((out / "power.json").read_text()) == res
    assert "Power analysis" in (out / "power.html").read_text()
    csv = (out / "power.csv").read_text().splitlines()
    assert csv[0] == "measure,family,effect,task,A,B,n,power,mcse,smallest_n"
    assert len(csv) == 1 + 2 * (3 + 3 + 12)


def test_same_seed_same_power_and_table_on_the_terminal(tmp_path, capsys):
    design = str(_design(tmp_path))
    args = ["--design", design, "--participants", "6", "--sims", "200", "--out"]
    _, a, _ = _run(capsys, *args, str(tmp_path / "a"), "--json", "--seed", "1")
    _, b, _ = _run(capsys, *args, str(tmp_path / "b"), "--json", "--seed", "1")
    _, c, _ = _run(capsys, *args, str(tmp_path / "c"), "--json", "--seed", "2")
    power = [json.loads(x)["measures"] for x in (a, b, c)]
    assert power[0] == power[1] and power[0] != power[2]
    code, out, err = _run(capsys, *args, str(tmp_path / "d"))
    assert code == 0
    assert "ANOVA strategy × task" in out and "LQR+L vs Deform (global)" in out
    assert "engine: in-process" in out and "in this process" in err


@pytest.mark.parametrize("edit,message", [
    (lambda t: t.replace("timing = [48.0, 53.0, 73.0]\n", ""), "one row per task"),
    (lambda t: t.replace("[52.0, 55.0, 77.0]", "[52.0, 55.0]"), "expected 3 finite numbers"),
    (lambda t: t.replace("r = 0.5", "r = -0.9"), "not positive semi-definite"),
    (lambda t: t.replace("r = 0.5", "r = 1.5"), "within [-1, 1]"),
    (lambda t: t.replace("sd = 30.0", "sd = 0"), "sd: must be > 0"),
    (lambda t: t.replace("sd = 30.0", "sd = 30.0\nmeans_sd = 1"), "unknown key"),
    (lambda t: t.replace('tasks = ["global", "local", "timing"]', 'tasks = ["global"]'),
     "at least 2 distinct names"),
    (lambda t: t + "oops", "not valid TOML"),
])
def test_a_bad_design_file_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, edit,
                                                                   message):
    out = tmp_path / "out"
    code, _, err = _run(capsys, "--design", str(_design(tmp_path, edit(DESIGN))), "--out",
                        str(out))
    assert code == 2
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


def test_a_correlation_matrix_in_cell_order_is_read(tmp_path, capsys):
    rows = "\n".join("  [" + ", ".join("1.0" if i == j else "0.5" for j in range(9)) + "],"
                     for i in range(9))
    matrix = DESIGN.replace("r = 0.5", f"r = [\n{rows}\n]")
    args = ["--participants", "6", "--sims", "200", "--json"]
    _, a, _ = _run(capsys, "--design", str(_design(tmp_path, matrix)), *args,
                   "--out", str(tmp_path / "a"))
    _, b, _ = _run(capsys, "--design", str(_design(tmp_path)), *args,
                   "--out", str(tmp_path / "b"))
    assert json.loads(a)["measures"] == json.loads(b)["measures"]


@pytest.mark.parametrize("argv,message", [
    (["--participants", "2,6"], ">= 3"),
    (["--participants", "six"], "whole number"),
    (["--target", "1.5"], "--target must be between 0 and 1"),
    (["--resample"], "--resample goes with --from"),
    (["--pool", "5"], "--pool goes with --simulate"),
])
def test_bad_settings_are_one_line_exit_2(tmp_path, capsys, argv, message):
    code, _, err = _run(capsys, "--design", str(_design(tmp_path)), "--out",
                        str(tmp_path / "out"), *argv)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_from_a_folder_without_a_study_is_one_line_exit_2(tmp_path, capsys):
    code, _, err = _run(capsys, "--from", str(tmp_path), "--out", str(tmp_path / "out"))
    assert code == 2 and len(err.strip().splitlines()) == 1


def test_simulate_runs_its_pool_on_the_engine_and_reports_it(tmp_path, capsys, shared_dask):
    proto = short_protocol(tmp_path, strategies=("lqrl", "share", "deform"), duration=1.0,
                           ramp=0.2)
    code, stdout, err = _run(capsys, "--simulate", "--protocol", str(proto), "--pool", "4",
                             "--sims", "40", "--participants", "3,4",
                             "--out", str(tmp_path / "out"), "--json")
    assert code == 0
    res = json.loads(stdout)
    assert res["engine"] == {"scheduler": shared_dask, "workers": 2}
    assert f"on Dask, scheduler {shared_dask}, 2 workers" in err
    assert res["source"]["kind"] == "simulate" and res["source"]["pool"] == 4
    assert set(res["measures"]) == {"cost", "interaction_time", "smoothness"}
    assert all(len(v) == 2 for v in res["measures"]["cost"]["anova"].values())
