"""``lqrl-study serve`` as a person meets it: bad ports and a missing SDK are one-line errors,
and stopping mid-trial keeps the trial (marked) with the robot safe. Uses the real controller
process on the twin."""

import argparse
import importlib.util
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from app_helpers import PATIENCE, free_port, short_protocol, wait_for

from app.cli.serve import Served, _process_factory

ROOT = Path(__file__).resolve().parents[2]



def _serve(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "app.cli.main", "serve", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def test_a_port_in_use_is_one_line_exit_2_and_nothing_written(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        taken = s.getsockname()[1]
        r = _serve("--data", str(tmp_path / "d"), "--console-port", str(taken),
                   "--participant-port", str(free_port()))
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert f"port {taken}" in r.stderr and "--console-port" in r.stderr
    assert not (tmp_path / "d").exists()


def test_openwrist_without_the_quanser_sdk_is_one_line_exit_2(tmp_path):
    if importlib.util.find_spec("quanser") is not None:
        pytest.skip("the Quanser SDK is installed here")
    r = _serve("--robot", "openwrist", "--data", str(tmp_path), "--console-port", str(free_port()),
               "--participant-port", str(free_port()))
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("lqrl-study")]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert "quanser" in lines[0].lower() or "sdk" in lines[0].lower()
    assert r.stdout == "" and not (tmp_path / "lqrl-study.sqlite").exists()


def test_stopping_serve_mid_trial_stores_the_trial_marked_and_leaves_the_robot_safe(tmp_path):
    args = argparse.Namespace(
        robot="twin", data=str(tmp_path), protocol=str(short_protocol(tmp_path, duration=5.0)),
        console_port=free_port(), participant_port=free_port(), participant_host="127.0.0.1")
    served = Served(args, _process_factory("twin"))
    process = served.app.keeper.tee.process
    try:
        served.app.desk.register("P01")
        served.app.desk.start_next()
        assert wait_for(lambda: served.app.desk.session.progress()["samples"] > 300, PATIENCE)
    finally:
        served.close("serve stopped (Ctrl-C)")
    assert not process.status().alive  # the loop is gone: the robot was disabled on exit
    from study.store import Store

    with Store(tmp_path / "lqrl-study.sqlite") as store:
        trials = store.trials()
        assert list(trials["status"]) == ["aborted"]
        assert len(store.samples(int(trials["trial_id"][0]))) > 300
        assert "serve stopped (Ctrl-C)" in set(store.events()["detail"])


def _served(tmp_path, duration=5.0):
    args = argparse.Namespace(
        robot="twin", data=str(tmp_path), protocol=str(short_protocol(tmp_path, duration=duration)),
        console_port=free_port(), participant_port=free_port(), participant_host="127.0.0.1")
    return Served(args, _process_factory("twin"))


def test_the_controller_process_dying_mid_trial_is_marked_and_the_study_resumes(tmp_path):
    import os
    import signal

    served = _served(tmp_path)
    app = served.app
    try:
        app.desk.register("P01")
        app.desk.start_next()
        assert wait_for(lambda: app.desk.session.progress()["samples"] > 200, PATIENCE)
        dead = app.keeper.tee.process
        os.kill(dead._proc.pid, signal.SIGKILL)
        assert wait_for(lambda: app.keeper.tee.process is not dead, PATIENCE)
        assert list(app.store.trials()["status"]) == ["aborted"]
        assert "stopped unexpectedly" in app.model.session_view()["next"]
        assert "controller_restart" in set(app.store.events()["kind"])
        assert wait_for(lambda: app.keeper.tee.status().alive, PATIENCE)
        app.desk.start_next()  # the redo runs on the new controller
        assert wait_for(lambda: app.desk.session.progress()["samples"] > 100, PATIENCE)
    finally:
        served.close()


def test_ctrl_c_stops_serve_cleanly(tmp_path):
    import signal

    cport, pport = free_port(), free_port()
    proc = subprocess.Popen([sys.executable, "-m", "app.cli.main", "serve", "--data", str(tmp_path),
                             "--console-port", str(cport), "--participant-port", str(pport)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stdout.readline()
        assert first.startswith(f"experimenter console: http://127.0.0.1:{cport}")
        assert proc.stdout.readline().startswith(f"participant display:  http://127.0.0.1:{pport}")
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert "stopped: robot safe" in err and "Traceback" not in err
    assert (tmp_path / "lqrl-study.sqlite").exists()
