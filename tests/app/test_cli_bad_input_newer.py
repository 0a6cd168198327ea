"""Bad input on the newer surfaces (issues 27, 29.4-29.6): power designs and settings, Dask
addresses, protocols that simulate study cannot run. Each: one line naming the input and what
is expected, exit 2, nothing written."""

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from app_helpers import short_protocol

from app.cli.main import main

ROOT = Path(__file__).resolve().parents[2]
DESIGN = (ROOT / "analysis" / "designs" / "example-cost.toml").read_text()
LQRL_STUDY = str(Path(sys.executable).with_name("lqrl-study"))


def _run(capsys, *argv):
    try:
        code = main(list(argv))
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def _design(tmp_path, text=DESIGN):
    path = tmp_path / "design.toml"
    path.write_text(text)
    return str(path)


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize("edit, says", [
    (lambda t: t.replace("sd = 30.0", "sd = 1e200"), "within ±1e+100"),
    (lambda t: t.replace('tasks = ["global", "local", "timing"]',
                         'tasks = ["all", "local", "timing"]').replace("global = [", "all = ["),
     "'all' names the rows over all tasks"),
    (lambda t: t.replace('measure = "cost"', 'measure = "a\\nb"'), "measure: must be a name"),
    (lambda t: "x = " + "[" * 5000, "not valid TOML"),
])
def test_a_design_that_cannot_run_is_one_line(tmp_path, capsys, edit, says):
    out = tmp_path / "out"
    code, _, err = _run(capsys, "power", "--design", _design(tmp_path, edit(DESIGN)), "--out",
                        str(out))
    assert code == 2 and says in _one_line(err)
    assert not out.exists()


@pytest.mark.parametrize("argv, says", [
    (["--participants", "100000000"], "GiB"),
    (["--sims", "1000000000"], "--sims must be <= 100,000"),
    (["--skip-damaged"], "--skip-damaged goes with --from"),
    (["--scheduler", "foo://bar"], "expected tcp://HOST:PORT"),
    (["--scheduler", "tcp://127.0.0.1:18979/../x"], "expected tcp://HOST:PORT"),
])
def test_power_settings_that_cannot_run_are_refused_before_any_work(tmp_path, capsys, argv,
                                                                    says):
    out = tmp_path / "out"
    code, _, err = _run(capsys, "power", "--design", _design(tmp_path), "--out", str(out),
                        *argv)
    assert code == 2 and says in _one_line(err)
    assert not out.exists()


def test_power_pool_is_bounded(tmp_path, capsys):
    code, _, err = _run(capsys, "power", "--simulate", "--pool", "100000", "--out",
                        str(tmp_path / "out"))
    assert code == 2 and "at most 1000" in _one_line(err)


def test_a_dollar_in_a_task_name_is_drawn_as_text(tmp_path, capsys):
    text = DESIGN.replace('tasks = ["global", "local", "timing"]',
                          'tasks = ["$x", "local", "timing"]').replace("global = [", '"$x" = [')
    out = tmp_path / "out"
    code, stdout, _ = _run(capsys, "power", "--design", _design(tmp_path, text), "--sims", "50",
                           "--participants", "6", "--out", str(out))
    assert code == 0 and "$x" in stdout
    assert (out / "power.png").stat().st_size > 0 and "$x" in (out / "power.svg").read_text()


@pytest.mark.parametrize("variable", [False, True])
def test_simulate_study_refuses_a_bad_address_before_it_starts(tmp_path, capsys, monkeypatch,
                                                               variable):
    data = tmp_path / "data"
    argv = ["simulate", "study", "--data", str(data), "--participants", "1"]
    if variable:
        monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", "inproc://x")
    else:
        argv += ["--scheduler", "tcp://"]
    code, _, err = _run(capsys, *argv)
    line = _one_line(err)
    assert code == 2 and "expected tcp://HOST:PORT" in line
    assert ("DASK_SCHEDULER_ADDRESS" in line) == variable
    assert not list(data.glob("*.sqlite*")) if data.exists() else True


def test_simulate_study_refuses_a_share_ramp_of_zero(tmp_path, capsys):
    proto = short_protocol(tmp_path, strategies=("share", "lqrl"), duration=0.5, ramp=0.1)
    proto.write_text(proto.read_text().replace("ramp = 2.5", "ramp = 0.0"))
    data = tmp_path / "data"
    code, _, err = _run(capsys, "simulate", "study", "--data", str(data), "--participants", "1",
                        "--protocol", str(proto), "--workers", "1")
    assert code == 2 and "strategies.share.ramp: must be > 0" in _one_line(err)
    assert not data.exists() or not list(data.glob("*.sqlite*"))


def test_sigterm_stops_power_and_writes_nothing(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [LQRL_STUDY, "power", "--design", _design(tmp_path), "--sims", "100000",
         "--participants", "6,9,12,18,24", "--out", str(out)],
        stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, start_new_session=True)
    try:
        for line in proc.stderr:  # the work starts after this line
            if "power analysis in this process" in line:
                break
        proc.send_signal(signal.SIGTERM)
        rest = proc.stderr.read()
        assert proc.wait(timeout=60) == 130
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert "interrupted" in rest and "Traceback" not in rest
    assert not out.exists() or not any(out.iterdir())
