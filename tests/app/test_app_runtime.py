"""The serve runtime with a stand-in controller: trials reach the store, faults are handled."""

import time

import numpy as np
import pytest
from app_helpers import ThreadProcess, wait_for

from app.runtime.keeper import ControllerKeeper
from app.runtime.rooms import StudyApp
from hardware.realtime.status import State
from lqrl.errors import ControllerFault, InputError
from study.protocol import load_protocol
from study.session import SessionManager
from study.store import Store

#: s, the bound of every wait for a condition here (met in milliseconds on a quiet machine; a
#: 2-core machine at a load of 25 took over 3 s)
PATIENCE = 120.0


@pytest.fixture
def app(tmp_path, protocol_file):
    store = Store(tmp_path / "s.sqlite", create=True, protocol=load_protocol(protocol_file))
    made = []

    def make():
        made.append(ThreadProcess(speed=4.0))
        return made[-1]

    a = StudyApp(store, ControllerKeeper(make), SessionManager, log=lambda m: None)
    a.made = made
    a.start()
    yield a
    a.shutdown("test over")
    store.close()


def _finish(app, timeout=PATIENCE):
    assert wait_for(lambda: app.desk.session.state != "running", timeout)


def test_a_trial_is_stored_whole_and_the_session_moves_on(app):
    app.desk.register("P01")
    assert app.model.session_view()["can_start"]
    app.desk.start_next()
    shown = []
    while app.desk.session.state == "running":  # the display pulls at the same time
        s = app.keeper.tee.pull()
        if s is not None:
            shown.append(s)
    _finish(app)
    trials = app.store.trials()
    assert list(trials["status"]) == ["complete"]
    stored = app.store.samples(int(trials["trial_id"][0]))
    assert len(stored) == 1000  # 1 s at 1 kHz: nothing lost between display and store
    assert np.array_equal(stored["t"], np.arange(1000) * 1e-3)
    assert sum(len(s) for s in shown) > 0
    assert "2/" in app.model.session_view()["next"]


def test_abort_keeps_the_attempt_and_the_redo_is_a_new_one(app):
    app.desk.register("P02")
    app.desk.start_next()
    assert wait_for(lambda: app.keeper.tee.status().t > 0.1, PATIENCE)
    app.desk.abort()
    view = app.model.session_view()
    assert "attempt 2" in view["start_label"]
    app.desk.redo()
    _finish(app)
    trials = app.store.trials()
    assert list(trials["status"]) == ["aborted", "complete"]
    assert list(trials["attempt"]) == [1, 2]
    assert "abort" in set(app.store.events()["kind"])


def test_controller_dying_mid_trial_marks_it_and_the_study_goes_on(app):
    app.desk.register("P03")
    app.desk.start_next()
    assert wait_for(lambda: app.keeper.tee.status().t > 0.1, PATIENCE)
    app.made[-1].die()
    assert wait_for(lambda: len(app.made) == 2, PATIENCE)
    assert list(app.store.trials()["status"]) == ["aborted"]
    assert "stopped unexpectedly" in app.model.session_view()["next"]
    app.desk.start_next()  # the new controller runs the redo
    _finish(app)
    assert list(app.store.trials()["status"]) == ["aborted", "complete"]


def test_closing_the_console_mid_trial_makes_the_robot_safe(app):
    app.desk.register("P04")
    app.desk.start_next()
    app.desk.console_lost()
    assert app.made[-1].status().state is State.SAFE
    assert list(app.store.trials()["status"]) == ["aborted"]
    with pytest.raises(InputError, match="re-enable"):
        app.desk.start_next()
    app.desk.reenable()
    app.desk.start_next()
    _finish(app)


def test_stopping_serve_mid_trial_stores_it_marked(app):
    app.desk.register("P05")
    app.desk.start_next()
    assert wait_for(lambda: app.keeper.tee.status().t > 0.1, PATIENCE)
    app.shutdown("serve stopped (Ctrl-C)")
    trials = app.store.trials()
    assert list(trials["status"]) == ["aborted"]
    assert len(app.store.samples(int(trials["trial_id"][0]))) > 50
    assert "stop" in app.made[-1].calls


def test_questionnaire_is_due_after_the_block_and_stored_once(app):
    app.desk.register("P06")
    while app.desk.session.state in ("familiarisation", "recorded"):
        app.desk.start_next()
        _finish(app)
    assert app.desk.session.state == "questionnaire"
    strategy, items = app.participant.due_questionnaire()
    assert strategy == "lqrl" and len(items) == 8
    app.desk.submit_answers({it.id: 5 for it in items})
    answers = app.store.answers()
    assert len(answers) == 8 and set(answers["value"]) == {5}
    assert app.participant.due_questionnaire() is None
    with pytest.raises(InputError):
        app.desk.submit_answers({it.id: 5 for it in items})


def test_the_twin_can_be_restarted_between_trials_but_not_during_one(app):
    app.desk.register("P07")
    app.desk.start_next()
    with pytest.raises(InputError, match="abort it first"):
        app.desk.restart_robot()
    app.desk.abort()
    app.made[-1].estop()
    app.desk.restart_robot()
    assert len(app.made) == 2 and app.made[-1].status().state is State.IDLE
    assert "stop" in app.made[0].calls and "start" in app.made[-1].calls
    app.desk.start_next()
    _finish(app)
    assert list(app.store.trials()["status"]) == ["aborted", "complete"]


def test_a_controller_gone_while_serve_stops_is_not_restarted(app):
    app.desk.register("P08")
    app.desk.start_next()
    assert wait_for(lambda: app.keeper.tee.status().t > 0.1, PATIENCE)
    app.made[-1].die()  # the controller goes as serve stops
    app.shutdown("stopped by the experimenter")
    app.recorder.round()  # a recorder round that comes late
    assert len(app.made) == 1 and app.keeper.restarts == 0
    events = app.store.events()
    assert "controller_restart" not in set(events["kind"])
    with pytest.raises(ControllerFault, match="stopping"):
        app.desk.restart_robot()
    assert len(app.made) == 1


def test_a_controller_that_cannot_be_started_again_is_reported_once(tmp_path, protocol_file):
    store = Store(tmp_path / "s.sqlite", create=True, protocol=load_protocol(protocol_file))
    made, logged = [], []

    def make():  # the first controller runs; no later one can start (a robot unplugged)
        made.append(ThreadProcess(fail_start=None if not made else "the card is gone"))
        return made[-1]

    a = StudyApp(store, ControllerKeeper(make), SessionManager, log=logged.append)
    a.start()
    try:
        made[0].die()
        assert wait_for(lambda: len(made) == 2, PATIENCE)
        assert wait_for(lambda: "could not be started again" in a.model.session_view()["next"],
                        PATIENCE)
        time.sleep(0.5)  # ten recorder rounds: no retry loop
        assert len(made) == 2 and len(logged) == 1 and "the card is gone" in logged[0]
    finally:
        a.shutdown("test over")
        store.close()
