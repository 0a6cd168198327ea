"""Status and progress a person understands (issue 23, items 5 and 7): the console's words for
the robot between trials, its missed-tick count, the review's slider and plot, what ``serve``
and ``simulate study`` say while they work, and the controller's one line when serve dies."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def test_when_serve_dies_the_controller_says_so_in_one_line(tmp_path):
    """A serve killed outright (here: its process ends at once, as kill -9) leaves the
    controller's end of the command pipe at EOF: one line, no EOFError traceback."""
    script = textwrap.dedent("""
        import os
        from hardware.realtime.process import ControllerProcess
        p = ControllerProcess("twin", participant="none", priority=False)
        p.start()
        print("ticking", flush=True)
        os._exit(1)
    """)
    # the controller inherits stderr: reading it to its end waits for the controller to exit
    r = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True,
                       text=True, timeout=120)
    assert r.stdout.strip() == "ticking", r.stderr
    assert "Traceback" not in r.stderr and "EOFError" not in r.stderr, r.stderr
    # (the dead parent's resource tracker may also warn, in its own words, that it removed the
    # shared memory the parent left: Python's, not the controller's)
    lines = [line for line in r.stderr.splitlines() if line.strip()
             and "resource_tracker" not in line and "warnings.warn(" not in line]
    assert lines == ["lqrl-study controller: serve has gone (its command pipe closed); "
                     "disabling the robot and stopping"], r.stderr


# -- the console's words ------------------------------------------------------------------------
def _status(state, q=(0.0, 0.0, 0.0), qd=(0.0, 0.0, 0.0), **more):
    from hardware.realtime.status import ControllerStatus, State

    return ControllerStatus(state=State[state.upper()], q=np.asarray(q, float),
                            qd=np.asarray(qd, float), rate_hz=1000.0, late_p50_us=5.0,
                            late_p99_us=20.0, late_max_us=50.0, missed=123456, **more)


def test_between_trials_the_console_says_when_the_robot_is_at_rest():
    from app.console.page import status_text

    returning = status_text(_status("done", q=(0.0, 0.2, -0.1), qd=(0.0, -0.3, 0.1)), None, 35)
    assert "returning to rest" in returning
    # the return path starts from standstill too: still is not enough, it must be at rest
    assert "returning to rest" in status_text(_status("done", q=(0.0, 0.2, -0.1)), None, 35)
    rested = status_text(_status("done"), None, 35)
    assert "robot at rest" in rested and "returning" not in rested


def test_the_missed_ticks_shown_are_the_trials_not_the_loops_lifetime_count():
    from app.console.page import status_text

    idle = status_text(_status("idle"), None, None, {"updates": 0, "trial_missed": None})
    assert "123456" not in idle and "no trial yet" in idle
    running = status_text(_status("running", trial_running=True), None, 35,
                          {"updates": 0, "trial_missed": 3})
    assert "missed ticks this trial: 3" in running and "123456" not in running
    after = status_text(_status("done"), None, 35, {"updates": 0, "trial_missed": 3})
    assert "missed ticks last trial: 3" in after


def test_the_console_says_when_the_python_tick_runs_instead_of_the_compiled_one():
    from app.console.page import status_text

    assert "Python tick" in status_text(_status("idle", compiled=False), None, None)
    for compiled in (True, None):  # the norm, or a runner that does not say
        assert "Python tick" not in status_text(_status("idle", compiled=compiled), None, None)


def test_the_publisher_counts_the_late_ticks_of_each_trial():
    import numpy as np

    from app.runtime.publisher import Publisher
    from hardware.control.samples import LATE, sample_dtype
    from hardware.realtime.status import ControllerStatus, State

    def batch(t0, n, late):
        s = np.zeros(n, sample_dtype(3, 7))
        s["t"] = t0 + 1e-3 * np.arange(n)
        s["flags"][late] = LATE
        return s

    batches = [batch(0.0, 100, [3, 50]), batch(0.1, 100, [7]), batch(0.0, 50, [])]
    status = ControllerStatus(state=State.RUNNING, trial_running=True, q=np.zeros(3))
    pub = Publisher(lambda: batches.pop(0), lambda: status, display=lambda frame: None)
    assert pub.stats()["trial_missed"] is None
    pub.round()
    pub.round()
    assert pub.stats()["trial_missed"] == 3
    pub.round()  # a new trial: its clock starts again
    assert pub.stats()["trial_missed"] == 0


# -- the review -----------------------------------------------------------------------------------
def test_the_review_slider_ends_at_the_trials_duration_in_its_step():
    from app.console.review_view import slider_end

    assert slider_end(34.999162) == 35.0
    assert slider_end(12.3) == 12.3 and slider_end(0.0) == 0.01


def test_the_theta_plot_has_units_and_a_target_unlike_its_theta():
    import numpy as np

    from app.console.review import TrialReview
    from app.console.review_view import theta_chart
    from hardware.control.samples import sample_dtype
    from hardware.control.trial import build_family
    from study.protocol import load_protocol

    protocol = load_protocol(None)
    spec = protocol.trial_spec("lqrl", "timing")
    samples = np.zeros(200, sample_dtype(3, 7))
    samples["t"] = 1e-3 * np.arange(200)
    samples["theta"] = np.asarray(spec.theta0, float)
    review = TrialReview(row={}, samples=samples, family=build_family(spec),
                         theta0=np.asarray(spec.theta0, float),
                         theta_star=np.asarray(spec.theta_star, float), measures=None)
    data, series, axes = theta_chart(review)
    labels = [s["label"] for s in series[1:]]
    assert all(label.endswith(("(°)", "(rad/s)")) for label in labels), labels
    rate = [s for s in series[1:] if s["label"].endswith("(rad/s)")]
    assert rate and all(s["scale"] == "rate" for s in rate)
    assert {a.get("scale") for a in axes} >= {"deg", "rate"}
    half = (len(series) - 1) // 2
    for target, theta in zip(series[1:1 + half], series[1 + half:], strict=True):
        assert target["label"].split(" ")[0] == theta["label"].split(" ")[0] + "*"
        assert target["width"] > 2 * theta["width"] and target["stroke"] != theta["stroke"]
    for j, k in enumerate(review.learned_parameters()):
        theta = samples["theta"][:, k]
        assert np.allclose(data[1 + half + j],
                           theta if k == review.family.rate_index else np.degrees(theta))


# -- what the commands say while they work -----------------------------------------------------
def test_serve_says_it_is_starting_before_its_modules_load(monkeypatch, capsys, tmp_path):
    from app.cli import main as cli
    from lqrl.errors import InputError

    said_before = []

    def load(name):  # stands for the seconds of imports: what was said by then?
        said_before.append(capsys.readouterr().err)
        raise InputError("stopped here by the test")

    monkeypatch.setattr(cli, "_load", load)
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)  # a person at a terminal
    assert cli.main(["serve", "--data", str(tmp_path)]) == 2
    assert said_before and said_before[0].startswith("lqrl-study serve: starting"), said_before
    capsys.readouterr()
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False)  # piped: only the error's line
    assert cli.main(["serve", "--data", str(tmp_path)]) == 2
    assert said_before[1] == ""
    assert capsys.readouterr().err.count("\n") == 1


def test_simulate_study_shows_participants_done_and_time_left(capsys):
    from rich.progress import TimeRemainingColumn

    from study.simulated import _Progress

    where = {"workers": 2, "scheduler": "tcp://127.0.0.1:1"}
    with _Progress("lines", 3, where) as progress:  # piped: plain lines on stderr
        for done in range(4):
            progress.update(done, 3)
    lines = capsys.readouterr().err.splitlines()
    assert lines[0] == "simulated study: 0/3 participants, on 2 Dask workers at tcp://127.0.0.1:1"
    assert [line.split(", ")[0] for line in lines[1:]] == [
        f"simulated study: {n}/3 participants" for n in (1, 2, 3)]
    assert all("s elapsed, about" in line and line.endswith("s left") for line in lines[1:])
    with _Progress(True, 3, where) as progress:  # a terminal: rich's bar, on stderr
        assert any(isinstance(c, TimeRemainingColumn) for c in progress.bar.columns)
        assert progress.bar.console.stderr
        progress.update(1, 3)
    assert capsys.readouterr().out == ""


def test_simulate_study_piped_prints_lines_and_json_nothing(monkeypatch, tmp_path):
    import argparse
    import contextlib

    import study.simulated
    from app.cli import simulate_study as cmd_simulate_study
    seen = []
    monkeypatch.setattr(study.simulated, "simulate_study", lambda *a, **k: seen.append(
        k["progress"]) or {"path": "p", "participants": 1, "trials": 1, "simulated_s": 1,
                           "wall_s": 1, "workers": 1, "realtime_factor": 1, "robot": "twin"})

    class Engine(contextlib.nullcontext):
        info = {"scheduler": "s", "workers": 1}
        in_process = False

        def __init__(self, **kw):
            super().__init__(self)

        def prefork(self):
            """No cluster: the command's words are the test."""

    monkeypatch.setattr(cmd_simulate_study, "Engine", Engine)
    args = argparse.Namespace(protocol=None, data=str(tmp_path), workers=1, scheduler=None,
                              participants=1, seed=0, person=[], recorded_only=False,
                              sim_robot="twin", force=False, json=False)
    monkeypatch.setattr("sys.stderr.isatty", lambda: False)
    cmd_simulate_study.run(args)
    args.json = True
    cmd_simulate_study.run(args)
    assert seen == ["lines", False]
