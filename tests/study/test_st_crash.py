"""kill -9 during a trial: the file is intact, all but the last ~100 ms are kept, the trial is
marked incomplete, and reopening resumes at that trial."""

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

from st_helpers import tiny_dict, to_toml

from study.session import SessionManager
from study.store import Store

HERE = Path(__file__).parent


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
        killed_at = time.time()
        os.killpg(child.pid, signal.SIGKILL)
    finally:
        if child.poll() is None:
            os.killpg(child.pid, signal.SIGKILL)
        child.wait(timeout=10)
        child.stdout.close()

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

        sm = SessionManager(store)
        assert sm.open("P01").index == 0 and sm.state == "familiarisation"
        sm.start_trial()
        assert store.trials()["attempt"].tolist() == [1, 2]
