"""Child process of the crash test: a session recording a trial whose samples arrive at 1 kHz.

The samples of one trial are computed up front by the one controller tick (unpaced) and handed
out by ``Replay`` as a real-time ring would: every sample becomes available at its wall-clock
time. The session polls every 50 ms, as the app's recorder does, until the parent kills it.
With ``--realtime LOG`` the trial runs on ``hardware.realtime.process.ControllerProcess`` (the twin
at
1 kHz in its own process, a simulated person) and each poll appends "attempt t wall" to LOG.
Usage: python st_crash_child.py STUDY.sqlite PROTOCOL.toml [--realtime LOG]
"""

import sys
import time

import numpy as np

from hardware.control.controller import run_trial
from hardware.realtime.status import ControllerStatus, State
from hardware.robots.sim import LinearJoints
from lqrl.errors import InputError
from person.models import ActualParticipant
from study.protocol import load_protocol
from study.session import SessionManager
from study.store import Store


class Replay:
    paced = True

    def __init__(self, protocol):
        self.protocol = protocol
        self.t0 = None

    def start_trial(self, spec):
        p = self.protocol
        self.samples = run_trial(LinearJoints(p.inertia, p.damping), spec,
                                 ActualParticipant(np.ones(3)))
        self.given = 0
        self.t0 = time.time()
        print(f"t0 {self.t0!r}", flush=True)

    def status(self):
        ready = self.t0 is not None and self._available() < len(self.samples)
        return ControllerStatus(state=State.RUNNING if ready else State.DONE, trial_running=ready)

    def _available(self):
        return min(len(self.samples), int((time.time() - self.t0) * 1000))

    def drain(self):
        end = self._available()
        out = self.samples[self.given:end]
        self.given = end
        return out

    def abort_trial(self):
        pass


def main(path, protocol_path):
    protocol = load_protocol(protocol_path)
    store = Store(path, create=True, protocol=protocol)
    sm = SessionManager(store, Replay(protocol))
    sm.register("P01")
    sm.start_trial()
    while sm.state == "running":
        sm.poll()
        time.sleep(0.05)
    print("finished before the kill", flush=True)


def main_realtime(path, protocol_path, log_path):
    """As an experimenter would: a trial that the safety layer stops (a stalled tick on a busy
    machine) is aborted; re-enable and redo it as a new attempt."""
    from hardware.realtime.process import ControllerProcess

    protocol = load_protocol(protocol_path)
    store = Store(path, create=True, protocol=protocol)
    cp = ControllerProcess("twin", participant="realistic", seed=1)  # real-time priority if allowed
    cp.start()
    try:
        sm = SessionManager(store, cp)
        sm.register("P01")
        with open(log_path, "a") as log:
            for _ in range(2000):
                cp.heartbeat()
                if sm.state != "running":
                    if cp.status().halted:
                        cp.reenable()
                    else:
                        try:
                            sm.start_trial()
                        except InputError:  # tripped again before it took the start
                            pass
                else:
                    wall = time.time()  # before status(): t + (kill − wall) never underestimates
                    status = sm.poll()
                    if sm.state == "running" and status.moving:
                        attempt = sm.progress()["attempt"]
                        log.write(f"{attempt} {status.t!r} {wall!r}\n")
                        log.flush()
                time.sleep(0.05)
        print("finished before the kill", flush=True)
    finally:
        cp.stop()


if __name__ == "__main__":
    if len(sys.argv) > 4 and sys.argv[3] == "--realtime":
        main_realtime(sys.argv[1], sys.argv[2], sys.argv[4])
    else:
        main(sys.argv[1], sys.argv[2])
