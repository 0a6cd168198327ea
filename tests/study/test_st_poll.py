"""poll(): a paced runner's samples go to the store in batches; its end or fault ends the trial."""

import numpy as np

from hardware.control.samples import INTERACTING, LATE, sample_dtype
from hardware.realtime.status import ControllerStatus, State
from study.session import SessionManager


class FakeRealtime:
    """Behaves like ControllerProcess from the outside: takes the start command a poll late,
    hands out samples in chunks, reports done (or a fault) when the samples run out."""

    paced = True

    def __init__(self, n=1000, chunk=60, fault_at=None):
        self.n, self.chunk, self.fault_at = n, chunk, fault_at
        self.state, self.running, self.fault = State.DONE, False, None  # the previous trial's end
        self.pending = None
        self.aborted = False

    def start_trial(self, spec):
        s = np.zeros(self.n, sample_dtype(3, 7))
        s["t"] = np.arange(self.n) * 1e-3
        s["late"] = np.linspace(0, 50e-6, self.n)
        s["flags"][200:400] |= INTERACTING
        s["flags"][500] |= LATE
        self.pending, self.k = s, None  # started on the next status()

    def status(self):
        if self.pending is not None and self.k is None:
            self.k = 0
            return ControllerStatus(state=self.state)
        if self.pending is not None:
            if self.fault_at is not None and self.k >= self.fault_at:
                self.state, self.running, self.fault = State.SAFE, False, "velocity limit"
            elif self.k >= self.n:
                self.state, self.running = State.DONE, False
            else:
                self.state, self.running = State.RUNNING, True
        return ControllerStatus(state=self.state, trial_running=self.running, fault=self.fault,
                                rate_hz=999.9)

    def drain(self):
        if self.pending is None or self.k is None:
            return None
        out = self.pending[self.k:self.k + self.chunk]
        self.k += len(out)
        return out

    def abort_trial(self):
        self.aborted = True


def test_poll_stores_batches_and_completes_only_after_this_trial_ran(study):
    runner = FakeRealtime()
    sm = SessionManager(study, runner)
    sm.register("P10")
    sm.start_trial()
    polls = 0
    while sm.state == "running":
        sm.poll()
        polls += 1
    assert polls > 10  # a stale "done" at the start did not end the trial
    t = study.trials().iloc[0]
    assert t["status"] == "complete" and t["n_samples"] == 1000
    assert t["missed"] == 1 and 49 < t["late_max_us"] < 51 and t["rate_hz"] > 0
    kinds = study.events(int(t["trial_id"]))["kind"].tolist()
    assert kinds.count("interaction_start") == 1 and kinds.count("interaction_end") == 1
    ev = study.events(int(t["trial_id"]))
    assert ev.loc[ev["kind"] == "interaction_start", "t"].iloc[0] == 0.2


def test_a_fault_aborts_the_trial_and_keeps_its_samples(study):
    sm = SessionManager(study, FakeRealtime(fault_at=300))
    sm.register("P11")
    sm.start_trial()
    while sm.state == "running":
        sm.poll()
    t = study.trials().iloc[0]
    assert t["status"] == "aborted" and 300 <= t["n_samples"] < 1000
    ev = study.events(int(t["trial_id"]))
    assert "velocity limit" in ev.loc[ev["kind"] == "fault", "detail"].iloc[0]
    assert sm.state == "familiarisation"  # the same step, to be redone


class CountingRealtime(FakeRealtime):
    """A trial so short that no poll ever sees it running; the runner counts trials started."""

    def __init__(self):
        super().__init__(n=1000, chunk=1000)
        self.started = 0

    def start_trial(self, spec):
        super().start_trial(spec)
        self.k = self.n  # over before the first poll
        self.started += 1

    def drain(self):
        out, self.pending = (self.pending, None) if self.pending is not None else (None, None)
        return out

    def status(self):
        return ControllerStatus(state=State.DONE, trials_started=self.started)


def test_a_trial_over_between_two_polls_still_completes(study):
    sm = SessionManager(study, CountingRealtime())
    sm.register("P12")
    sm.start_trial()
    sm.poll()
    assert sm.state != "running"
    t = study.trials().iloc[0]
    assert t["status"] == "complete" and t["n_samples"] == 1000
