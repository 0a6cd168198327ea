"""The controller process's life (issue 11): it ignores the terminal's Ctrl-C from its first
instruction, it stops when its parent dies (also during its start-up), replacing it while other
threads read its shared memory is safe, and on the twin a stall of the loop pauses the simulated
time and is counted and recorded, tripping only beyond the twin's own limit.

Each test runs a controller process for a few seconds. Timing is only reported, never asserted.
"""

import multiprocessing
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

from hardware.control.samples import STALLED
from hardware.control.trial import TrialSpec
from hardware.realtime import process as realtime
from hardware.realtime.process import ControllerProcess
from hardware.realtime.status import State
from hardware.robots.openwrist import OpenWrist
from hardware.robots.twin import OpenWristTwin
from lqrl.errors import ControllerFault
from study.protocol import load_protocol
from study.session import SessionManager
from study.store import Store

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
CHILD = HERE / "hw_life_child.py"
GAIN = ((6.25, 0, 0, 0.29, 0, 0), (0, 5.0, 0, 0, 0.25, 0), (0, 0, 5.0, 0, 0, 0.0625))


def _child(*args, timeout):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, str(CHILD), *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)


def _gone(pid: int) -> bool:
    """The process has exited (a zombie nobody reaps counts as gone)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


def _wait(pred, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.01)
    return pred()


def test_replacing_the_controller_while_threads_read_its_memory_never_crashes():
    # before: stop() unmapped the status block and rings under the readers: a segfault
    r = _child("replace", "6", timeout=300)
    assert r.returncode == 0, f"exit {r.returncode}\n{r.stdout}\n{r.stderr[-3000:]}"
    assert r.stdout.startswith("ok"), r.stdout
    assert "Traceback" not in r.stderr and "leaked" not in r.stderr, r.stderr[-3000:]
    reads = [int(v) for v in r.stdout.split()[1:]]
    assert min(reads) > 100  # the readers really ran through the replacements
    print(f"\n6 replacements under {reads[0]} status and {reads[1]} sample reads")


def test_the_controller_ignores_sigint_from_its_first_instruction(capfd):
    """As Ctrl-C in a terminal: SIGINT to the child while it bootstraps and while it runs."""
    p = ControllerProcess("twin", participant="none", priority=False)
    failed = []

    def start():  # from a thread that is not the main one, as the recorder's restarts are
        try:
            p.start()
        except Exception as exc:  # noqa: BLE001 - reported below
            failed.append(exc)

    starter = threading.Thread(target=start)
    starter.start()
    try:
        assert _wait(lambda: p._proc is not None and p._proc.pid is not None, 30)
        pid = p._proc.pid
        sent = 0
        while starter.is_alive() and sent < 200:  # all through its start-up
            os.kill(pid, signal.SIGINT)
            sent += 1
            time.sleep(0.005)
        starter.join()
        assert not failed, failed
        for _ in range(3):
            os.kill(pid, signal.SIGINT)
        time.sleep(0.3)
        st = p.status()
        assert st.alive and st.state is State.IDLE and st.fault is None, st
    finally:
        p.stop()
    assert p.released  # it was stopped by its parent, and disabled the twin on the way out
    err = capfd.readouterr().err
    assert "KeyboardInterrupt" not in err and "Traceback" not in err, err
    print(f"\n{sent} SIGINTs during start-up: ignored")


def test_the_controller_stops_when_its_parent_dies_during_its_start_up(tmp_path):
    # before: the child took its parent's pid when its loop began; a parent already gone by
    # then left it running for ever
    pid_file = tmp_path / "pid"
    r = _child("orphan", str(pid_file), timeout=60)
    assert r.returncode == 0, r.stderr
    pid = int(pid_file.read_text())
    try:
        assert _wait(lambda: _gone(pid), 60), "the orphaned controller is still running"
    finally:
        if not _gone(pid):
            os.kill(pid, signal.SIGKILL)


def _spec(duration):
    return TrialSpec("lqrl", (0.2, 0.2, 0, 0, 0, 0, 1), (0.4, 0.3, 0.1, 0, 0, 0, 1), GAIN,
                     duration=duration, ramp=0.2)


def _stall(pid: int, seconds: float) -> None:
    """Stop the loop for ``seconds``, as a busy machine can."""
    os.kill(pid, signal.SIGSTOP)
    time.sleep(seconds)
    os.kill(pid, signal.SIGCONT)


@pytest.mark.skipif("forkserver" not in multiprocessing.get_all_start_methods(),
                    reason="no fork server on this platform: controllers are spawned")
def test_controllers_are_forked_from_one_fork_server_of_this_process():
    """The second controller comes from the same fork server as the first (which imported the
    loop's modules once), a child of this process."""
    servers = []
    for _ in range(2):
        p = ControllerProcess("twin", participant="none", priority=False)
        p.start()
        try:
            server = psutil.Process(p._proc.pid).parent()
            assert "multiprocessing.forkserver" in " ".join(server.cmdline())
            assert server.ppid() == os.getpid()
            servers.append(server.pid)
        finally:
            p.stop()
    assert servers[0] == servers[1]


@pytest.mark.parametrize("way", ["forkserver", "spawn"])
def test_a_controller_writes_to_this_processs_stderr_however_it_is_started(way, capfd,
                                                                          monkeypatch):
    """Its crash's traceback reaches the stderr this process has now (a test's capture here),
    forked from a fork server started earlier or spawned (platforms without one)."""
    if way not in multiprocessing.get_all_start_methods():
        pytest.skip(f"no {way} on this platform")
    monkeypatch.setattr(realtime, "_context", lambda: multiprocessing.get_context(way))
    with pytest.raises(ControllerFault, match="controller crashed"):
        ControllerProcess("twin", participant="none", priority=False,
                          robot_options={"wheels": 4}).start()
    err = capfd.readouterr().err
    assert "Traceback" in err and "wheels" in err, err


def test_the_stall_limit_is_the_robots():
    assert OpenWrist.stall_limit == 0.010  # a physical robot: 10 ms
    assert OpenWristTwin.stall_limit == 0.250  # the twin's time pauses over a shorter stall


def test_on_the_twin_a_stall_pauses_its_time_is_recorded_and_trips_only_beyond_its_limit(
        tmp_path):
    store = Store(tmp_path / "s.sqlite", create=True, protocol=load_protocol(None))
    p = ControllerProcess("twin", participant="none", end="hold")
    p.start()
    try:
        session = SessionManager(store, p)
        session.register("P01")
        session.start_trial()
        assert _wait(lambda: session.poll().state is State.RUNNING, 10)
        before = p.status()
        _stall(p._proc.pid, 0.06)  # 60 ms: beyond the OpenWrist's 10 ms, within the twin's
        time.sleep(0.3)
        st = session.poll()
        assert st.state is State.RUNNING and session.state == "running", (  # no trip
            st, store.events().to_dict("records"))  # what ended the trial, if one did
        assert st.stalls > before.stalls and st.stall_max_ms >= 55.0, st
        session.abort_trial("test over")
        trial = int(store.trials()["trial_id"][0])
        s = store.samples(trial)
        stalled = np.flatnonzero(s["flags"] & STALLED)
        assert len(stalled) >= 1 and stalled[0] > 0
        # the twin's time paused over every stall (the 60 ms one, and any the machine made):
        # one period of trial time and of motion. (Its ``late`` may be small: a stop in the
        # middle of a tick re-anchors the deadline, and the gap shows in the tick after it.)
        dt = np.diff(s["t"])
        typical = np.median(np.abs(np.diff(s["q"], axis=0)).max(axis=1))
        for k in stalled:
            assert abs(dt[k - 1] - 1e-3) < 1e-4, (k, dt[k - 2:k + 2])
            step = np.abs(s["q"][k] - s["q"][k - 1]).max()
            assert step < 5 * typical + 1e-5, (k, step, typical)
        events = store.events()
        detail = events.loc[events["kind"] == "stalls", "detail"]
        assert len(detail) == 1 and "longest" in detail.iloc[0], events
        # a stall beyond the twin's limit (250 ms) trips it
        _stall(p._proc.pid, 0.4)
        assert _wait(lambda: p.status().state is State.SAFE, 5)
        assert "stalled tick" in p.status().fault
    finally:
        p.stop()
        store.close()
