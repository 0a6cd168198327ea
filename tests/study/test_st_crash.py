"""kill -9 during a trial: the file is intact, all but the last ~100 ms are kept, the trial is
marked incomplete (until the next serve marks it aborted), and reopening resumes at that trial."""

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from st_helpers import tiny_dict, to_toml

from study.session import SessionManager
from study.store import Store

HERE = Path(__file__).parent


def _kill_group(child) -> float:
    """SIGKILL the child's process group (if it still runs) and reap it; the time of the kill."""
    killed_at = time.time()
    if child.poll() is None:
        os.killpg(child.pid, signal.SIGKILL)
    child.wait(timeout=10)
    if child.stdout is not None:
        child.stdout.close()
    return killed_at


def test_kill_9_mid_trial_loses_at_most_the_last_batch(tmp_path):
    raw = tiny_dict(duration=5.0, ramp=0.5)
    proto = tmp_path / "crash.toml"
    proto.write_text(to_toml(raw))
    path = tmp_path / "study.sqlite"
    child = subprocess.Popen([sys.executable, str(HERE / "st_crash_child.py"), str(path),
                              str(proto)], stdout=subprocess.PIPE, text=True,
                             start_new_session=True)
    try:
        line = child.stdout.readline()
        assert line.startswith("t0 "), line
        t0 = float(line.split()[1])
        time.sleep(random.uniform(1.2, 1.8))  # somewhere between two commits
    finally:
        killed_at = _kill_group(child)

    produced = (killed_at - t0) * 1000  # samples the ring had handed out by the kill
    with Store(path) as store:
        assert store.integrity_check() == "ok"
        trial = store.trials().iloc[0]
        assert trial["status"] == "incomplete"
        samples = store.samples(int(trial["trial_id"]))
        assert len(samples) == trial["n_samples"]
        lost_ms = produced - len(samples)
        print(f"lost {lost_ms:.0f} ms of {produced:.0f} ms")
        # recorder polls every 50 ms; a shared, loaded 2-core machine can delay it a little
        assert 0 <= lost_ms <= 150
        assert (samples["t"][1:] - samples["t"][:-1] > 0).all()

        # the next serve marks it aborted at its last stored sample, and redoes the step
        (marked,) = store.abort_interrupted()
        trial = store.trials().iloc[0]
        assert trial["status"] == "aborted" and "last sample at" in marked["detail"]
        assert marked["ended_at"] == pytest.approx(
            trial["started_at"].timestamp() + samples["t"][-1], abs=1e-5)
        sm = SessionManager(store)
        assert sm.open("P01").index == 0 and sm.state == "familiarisation"
        sm.start_trial()
        assert store.trials()["attempt"].tolist() == [1, 2]


def test_kill_9_of_a_serve_like_process_with_the_realtime_controller(tmp_path):
    """The same with ``ControllerProcess``: the twin at 1 kHz in its own process, drained by the
    session every 50 ms; the whole process group (recorder and controller) is killed."""
    proto = tmp_path / "crash.toml"
    proto.write_text(to_toml(tiny_dict(duration=10.0, ramp=0.5)))
    path, log = tmp_path / "study.sqlite", tmp_path / "poll.log"
    child = subprocess.Popen([sys.executable, str(HERE / "st_crash_child.py"), str(path),
                              str(proto), "--realtime", str(log)], start_new_session=True,
                             stdout=subprocess.DEVNULL)
    try:
        deadline = time.time() + 60
        while time.time() < deadline and child.poll() is None:
            lines = log.read_text().splitlines() if log.exists() else []
            if lines and len(lines[-1].split()) == 3 and float(lines[-1].split()[1]) > 1.0:
                break
            time.sleep(0.05)
        assert child.poll() is None and time.time() < deadline, (
            "the 1 kHz loop never ran 1 s of a trial without a safety stop on this machine")
        time.sleep(random.uniform(0.2, 0.6))
    finally:
        killed_at = _kill_group(child)

    last = [line.split() for line in log.read_text().splitlines() if len(line.split()) == 3][-1]
    attempt = int(last[0])
    produced_t = float(last[1]) + (killed_at - float(last[2]))  # controller's t at the kill
    with Store(path) as store:
        assert store.integrity_check() == "ok"
        trials = store.trials()
        trial = trials.iloc[-1]
        assert trial["attempt"] == attempt and trial["status"] == "incomplete"
        assert set(trials["status"].iloc[:-1]) <= {"aborted"}  # safety stops, redone
        samples = store.samples(int(trial["trial_id"]))
        lost_ms = (produced_t - samples["t"][-1]) * 1000
        print(f"lost {lost_ms:.0f} ms of {produced_t * 1000:.0f} ms (real-time controller)")
        assert lost_ms <= 150
        assert len(samples) == trial["n_samples"] > 900
