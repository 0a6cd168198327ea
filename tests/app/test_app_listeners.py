"""Listeners (app.lab.listeners) hear every stored batch and the session's events; a failing one
never stops the recording."""

import numpy as np
import pytest
from app_helpers import PATIENCE, ThreadProcess, wait_for

from app.runtime.keeper import ControllerKeeper
from app.runtime.rooms import StudyApp
from study.protocol import load_protocol
from study.session import SessionManager
from study.store import Store


class Ear:
    def __init__(self):
        self.batches, self.events = [], []

    def samples(self, batch, trial):
        self.batches.append((batch.copy(), trial))

    def event(self, kind, detail, info):
        self.events.append((kind, detail, info))

    def kinds(self):
        return [k for k, _, _ in self.events]


class Broken:
    calls = 0

    def samples(self, batch, trial):
        Broken.calls += 1
        raise RuntimeError("the network is down")

    def event(self, kind, detail, info):
        raise RuntimeError("the network is down")


@pytest.fixture
def built(tmp_path, protocol_file):
    store = Store(tmp_path / "s.sqlite", create=True, protocol=load_protocol(protocol_file))
    made, logged, ear = [], [], Ear()

    def make():
        made.append(ThreadProcess(speed=4.0))
        return made[-1]

    app = StudyApp(store, ControllerKeeper(make), SessionManager, log=logged.append,
                   listeners=[Broken(), ear])
    app.start()
    yield app, ear, logged, made
    app.shutdown("test over")
    store.close()


def _finish(app):
    assert wait_for(lambda: app.desk.session.state != "running", PATIENCE)


def test_listeners_get_every_stored_batch_and_the_trial_events(built):
    app, ear, logged, _ = built
    app.desk.register("P01")
    app.desk.start_next()
    _finish(app)
    trial = app.store.trials().iloc[0]
    stored = app.store.samples(int(trial["trial_id"]))
    heard = np.concatenate([b for b, _ in ear.batches])
    assert heard.tobytes() == stored.tobytes()  # exactly what was stored, in order
    info = ear.batches[0][1]
    assert info == {"participant": "P01", "step": 0, "strategy": "lqrl", "task": "training",
                    "attempt": 1, "trial_id": int(trial["trial_id"]), "kind": trial["kind"]}
    assert ear.kinds() == ["session_start", "trial_start", "trial_end"]
    kind, detail, end = ear.events[-1]
    assert detail == "complete" and end["status"] == "complete" and end["reason"] == ""
    # a failing listener was logged once, however often it failed
    assert Broken.calls > 1
    assert len([m for m in logged if "Broken" in m]) == 1


def test_an_abort_an_estop_and_the_fault_are_heard_with_their_reasons(built):
    app, ear, _, made = built
    app.desk.register("P02")
    app.desk.start_next()
    assert wait_for(lambda: app.keeper.tee.status().t > 0.1, PATIENCE)
    app.desk.abort()
    assert ear.kinds()[-2:] == ["abort", "trial_end"]
    assert ear.events[-2][1] == "aborted by the experimenter"
    assert ear.events[-1][2]["status"] == "aborted"
    assert ear.events[-1][2]["reason"] == "aborted by the experimenter"
    app.desk.start_next()
    assert wait_for(lambda: app.keeper.tee.status().t > 0.1, PATIENCE)
    made[-1].fault = "motor current over its limit"
    app.desk.estop()
    assert wait_for(lambda: "fault" in ear.kinds(), PATIENCE)
    kinds = ear.kinds()
    at = kinds.index("estop")
    assert kinds[at - 2:at] == ["abort", "trial_end"]  # the trial it stopped, then the e-stop
    fault = next(e for e in ear.events if e[0] == "fault")
    assert fault[1] == "motor current over its limit" and fault[2]["participant"] == "P02"
    assert [e[1] for e in ear.events if e[0] == "abort"] == ["aborted by the experimenter",
                                                             "emergency stop"]


def test_the_questionnaire_and_the_session_end_are_heard(built):
    app, ear, _, _ = built
    app.desk.register("P03")
    while app.desk.session.state in ("familiarisation", "recorded"):
        app.desk.start_next()
        _finish(app)
    strategy, items = app.participant.due_questionnaire()
    app.desk.submit_answers({it.id: 4 for it in items})
    assert ear.events[-1][:2] == ("questionnaire", strategy)
    app.desk.end_session()
    assert ear.events[-1] == ("session_end", "ended by the experimenter", {"participant": "P03"})
