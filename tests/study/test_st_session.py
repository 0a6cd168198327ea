"""The session manager walks a participant through the plan; the store keeps every attempt."""

import numpy as np
import pytest

from hardware.control.samples import sample_dtype
from lqrl.errors import InputError
from study.protocol import load_protocol
from study.session import SessionManager
from study.store import Store

ANSWERS = {"learned": 6, "not_learned": 2, "anticipate": 5, "unpredictable": 3,
           "quick": 6, "slow": 2, "little_effort": 5, "much_force": 2}


def _walk(sm, until=None):
    """Run steps until the session is done (or the state ``until`` is reached)."""
    while sm.state != "done" and sm.state != until:
        if sm.state in ("familiarisation", "recorded"):
            sm.run_trial(poll_interval=0)
        elif sm.state == "questionnaire":
            sm.submit_answers(ANSWERS)
        elif sm.state == "break":
            sm.end_break()


def test_a_whole_session_is_recorded(study, runner, tiny_protocol):
    sm = SessionManager(study, runner)
    sm.register("P01")
    assert sm.state == "familiarisation" and len(sm.plan()) == 26
    assert "strategy order: share, deform, lqrl" in sm.plan_text()
    _walk(sm)
    trials = study.trials()
    assert len(trials) == 21 and set(trials["status"]) == {"complete"}
    assert (trials["kind"] == "recorded").sum() == 9
    assert set(trials["attempt"]) == {1}
    n = int(round(tiny_protocol.duration / tiny_protocol.dt))
    s = study.samples(int(trials["trial_id"].iloc[0]))
    assert s.dtype == sample_dtype(3, 7) and len(s) == n
    assert (trials["n_samples"] == n).all()
    answers = study.answers()
    assert len(answers) == 24 and set(answers["strategy"]) == {"share", "deform", "lqrl"}
    assert answers.loc[answers["item"] == "not_learned", "reverse"].all()
    ev = study.events()
    assert {"registered", "break_end", "interaction_start"} <= set(ev["kind"])
    assert study.sessions()["status"].iloc[0] == "done"
    assert not trials["synthetic"].any()


def test_abort_keeps_the_attempt_and_the_redo_is_a_new_attempt(study, runner):
    sm = SessionManager(study)  # no runner: the caller feeds samples
    sm.register("P02")
    spec = sm.start_trial()
    from hardware.control.controller import run_trial
    from hardware.robots.sim import LinearJoints

    samples = run_trial(LinearJoints([0.01, 0.01, 0.005]), spec)
    sm.feed(samples[:100])
    sm.abort_trial("participant let go")
    assert sm.state == "familiarisation"
    sm.start_trial()
    sm.feed(samples)
    sm.finish_trial()
    t = study.trials()
    assert list(t["attempt"]) == [1, 2] and list(t["status"]) == ["aborted", "complete"]
    assert list(t["n_samples"]) == [100, len(samples)]
    ev = study.events(int(t["trial_id"].iloc[0]))
    assert "abort" in set(ev["kind"])
    assert sm.current_step.index == 1


def test_resume_after_a_closed_app_continues_at_the_first_incomplete_step(tmp_path,
                                                                         tiny_protocol, runner):
    path = tmp_path / "s.sqlite"
    store = Store(path, create=True, protocol=tiny_protocol, durable=False)
    sm = SessionManager(store, runner)
    sm.register("P03")
    _walk(sm, until="questionnaire")
    plan = sm.plan()
    store.close()  # the app closes before the questionnaire is answered

    store = Store(path, protocol=tiny_protocol)
    sm2 = SessionManager(store, runner)
    sm2.open("P03")
    assert sm2.state == "questionnaire" and sm2.plan() == plan
    sm2.submit_answers(ANSWERS)
    assert sm2.state == "break"
    sm2.end_break()
    sm2.start_trial()  # crash mid-trial: the attempt stays incomplete
    store.close()

    store = Store(path)
    assert SessionManager.unfinished(store) == ["P03"]
    sm3 = SessionManager(store, runner)
    step = sm3.open("P03")
    assert step.index == 9 and sm3.state == "familiarisation"
    _walk(sm3)
    t = store.trials()
    stale = t[t["status"] == "incomplete"]
    assert len(stale) == 1 and int(stale["step"].iloc[0]) == 9
    assert (t[t["step"] == 9]["attempt"].tolist()) == [1, 2]
    assert SessionManager.unfinished(store) == []
    store.close()


def test_bad_input_is_refused_and_nothing_is_written(study, runner):
    sm = SessionManager(study, runner)
    with pytest.raises(InputError, match="no participant"):
        sm.start_trial()
    with pytest.raises(InputError, match="pseudonym"):
        sm.register("Alice Smith")
    sm.register("P04")
    with pytest.raises(InputError, match="already registered"):
        SessionManager(study).register("P04")
    with pytest.raises(InputError, match="unknown participant"):
        SessionManager(study).open("P99")
    with pytest.raises(InputError, match="no questionnaire"):
        sm.submit_answers(ANSWERS)

    manual = SessionManager(study)
    manual.open("P04")
    manual.start_trial()
    with pytest.raises(InputError, match="already running"):
        manual.start_trial()
    manual.abort_trial()
    _walk(sm, until="questionnaire")
    before = len(study.answers())
    for bad, match in [({**ANSWERS, "learned": 8}, "from 1 to 7"),
                       ({**ANSWERS, "learned": 0}, "from 1 to 7"),
                       ({**ANSWERS, "learned": 4.5}, "whole number"),
                       ({**ANSWERS, "fun": 4}, "unknown questionnaire item"),
                       ({"learned": 4}, "missing")]:
        with pytest.raises(InputError, match=match):
            sm.submit_answers(bad)
    assert len(study.answers()) == before and sm.state == "questionnaire"
    assert len(study.participants()) == 1


def test_a_study_refuses_a_different_protocol(tmp_path, tiny_protocol):
    path = tmp_path / "s.sqlite"
    Store(path, create=True, protocol=tiny_protocol).close()
    before = path.read_bytes()
    with pytest.raises(InputError, match="does not match"):
        Store(path, protocol=load_protocol())
    assert path.read_bytes() == before


def test_samples_read_back_exactly(study):
    sm = SessionManager(study)
    sm.register("P05")
    sm.start_trial()
    data = np.zeros(2500, sample_dtype(3, 7))
    data["t"] = np.arange(2500) * 1e-3
    data["q"] = np.random.default_rng(0).normal(size=(2500, 3))
    for k in range(0, 2500, 100):
        sm.feed(data[k:k + 100])
    tid = sm.finish_trial()
    back = study.samples(tid)
    assert back.tobytes() == data.tobytes() and back.flags.writeable
