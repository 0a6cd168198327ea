"""A trial cut off by a crash (still ``incomplete``, no end time) is marked aborted by the next
``serve``: ended at its last stored sample, with a ``crash`` event; the resume redoes the step."""

import pytest

from app.cli.serve import STUDY_FILE, _open_store
from hardware.control.controller import run_trial
from hardware.robots.sim import LinearJoints
from study.session import SessionManager
from study.store import CRASH_REASON, Store


@pytest.fixture
def cut_off(tmp_path, tiny_protocol):
    """A study whose first trial got 120 samples and then its process died (never finished)."""
    path = tmp_path / STUDY_FILE
    store = Store(path, create=True, protocol=tiny_protocol, durable=False)
    sm = SessionManager(store)
    sm.register("P01")
    spec = sm.start_trial()
    samples = run_trial(LinearJoints([0.01, 0.01, 0.005]), spec)[:120]
    sm.feed(samples)
    store.close()  # as a kill -9 leaves it: no finish_trial
    return path, float(samples["t"][-1])


def test_serve_marks_a_cut_off_trial_aborted_at_its_last_sample(cut_off, capsys):
    path, t_last = cut_off
    with Store(path, readonly=True) as ro:  # reading (analysis, export) changes nothing
        assert ro.trials()["status"].tolist() == ["incomplete"]
    store = _open_store(path.parent, None)
    try:
        trial = store.trials().iloc[0]
        assert trial["status"] == "aborted"
        ended = (trial["ended_at"] - trial["started_at"]).total_seconds()
        assert ended == pytest.approx(t_last, abs=1e-5)
        crash = store.events(int(trial["trial_id"]))
        crash = crash[crash["kind"] == "crash"]
        assert len(crash) == 1 and crash["t"].iloc[0] == pytest.approx(t_last)
        assert crash["detail"].iloc[0].startswith(f"{CRASH_REASON}; last sample at t = ")
        assert "P01 step 1 was cut off" in capsys.readouterr().err

        sm = SessionManager(store)  # the resume offers the same trial again
        assert sm.open("P01").index == 0 and sm.state == "familiarisation"
        sm.start_trial()
        assert store.trials()["attempt"].tolist() == [1, 2]
    finally:
        store.close()


def test_a_trial_cut_off_before_its_first_sample_ends_at_its_start(tmp_path, tiny_protocol):
    path = tmp_path / STUDY_FILE
    with Store(path, create=True, protocol=tiny_protocol, durable=False) as store:
        sm = SessionManager(store)
        sm.register("P02")
        sm.start_trial()
    with Store(path) as store:
        (marked,) = store.abort_interrupted()
        assert marked["detail"] == f"{CRASH_REASON}; no sample stored"
        trial = store.trials().iloc[0]
        assert trial["status"] == "aborted" and trial["ended_at"] == trial["started_at"]
        assert store.abort_interrupted() == []  # once only
