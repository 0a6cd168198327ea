"""Exit codes that mean what they say (issue 24.4): the person's mistake is one line and exit 2,
a fault of the controller process, the robot or the machine one line naming it and exit 1.
The serve ones run it as a subprocess (slow)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from app_helpers import free_port

from app.cli import main as cli
from lqrl.errors import ControllerFault, Fault, InputError, RobotFault

ROOT = Path(__file__).resolve().parents[2]


def _lines(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.strip()]


@pytest.mark.parametrize(("error", "code", "word"), [
    (InputError("--data: not a folder"), 2, "error"),
    (ControllerFault("the controller process has stopped"), 1, "fault"),
    (RobotFault("Q8-USB: opening the card failed: no Q8-USB found"), 1, "fault"),
    (Fault("the Dask scheduler lost its workers"), 1, "fault"),
])
def test_each_error_type_is_one_line_and_its_exit_code(monkeypatch, capsys, tmp_path, error,
                                                        code, word):
    def load(name):  # the command fails with ``error``
        raise error

    monkeypatch.setattr(cli, "_load", load)
    assert cli.main(["serve", "--data", str(tmp_path)]) == code
    assert _lines(capsys.readouterr().err) == [f"lqrl-study: {word}: {error}"]


def _serve(tmp_path, *more, patch: str = ""):
    script = textwrap.dedent(f"""
        import sys
        {patch}
        from app.cli.main import main
        sys.exit(main(sys.argv[1:]))
    """)
    return subprocess.run(
        [sys.executable, "-c", script, "serve", "--data", str(tmp_path / "d"),
         "--console-port", str(free_port()), "--participant-port", str(free_port()), *more],
        cwd=ROOT, capture_output=True, text=True, timeout=120)


@pytest.mark.slow  # serve as a subprocess
def test_a_controller_that_does_not_start_in_time_is_a_fault_exit_1(tmp_path):
    # the real controller process, given no time to start: what a stuck start-up looks like
    patch = textwrap.dedent("""
        import functools
        from hardware.realtime.process import ControllerProcess
        ControllerProcess.start = functools.partialmethod(ControllerProcess.start, timeout=0.0)
    """).replace("\n", "\n        ")
    r = _serve(tmp_path, patch=patch)
    assert r.returncode == 1, r.stderr
    assert _lines(r.stderr) == ["lqrl-study: fault: the controller process did not start in "
                                "time"], r.stderr


@pytest.mark.slow  # serve as a subprocess
def test_a_bad_protocol_is_the_persons_mistake_exit_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("this is = = not TOML\n")
    r = _serve(tmp_path, "--protocol", str(bad))
    assert r.returncode == 2, r.stderr
    lines = _lines(r.stderr)
    assert len(lines) == 1 and lines[0].startswith("lqrl-study: error: ") and "bad.toml" in lines[0]
    assert "Traceback" not in r.stderr
