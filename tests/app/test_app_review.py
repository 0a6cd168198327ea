"""The console's trial review (issue 15) on a real viser server without a browser: a stored
trial is loaded, scrubbed and played in a scene of its own, with analysis's measures; never
while a trial runs."""


import numpy as np
import pytest
from app_helpers import PATIENCE, ThreadProcess, free_port, wait_for

from analysis import metrics
from app.console.review import load_review, trial_choices
from app.console.review_view import ReviewView
from app.participant.display import ParticipantDisplay, plane
from app.runtime.keeper import ControllerKeeper
from app.runtime.rooms import StudyApp
from app.web.access import console_access
from app.web.servers import bind
from lqrl.errors import InputError
from study.protocol import load_protocol
from study.session import SessionManager
from study.store import Store


@pytest.fixture(scope="module")
def server():
    port = free_port()
    srv = bind("127.0.0.1", port, "--console-port", label="test",
               access=console_access(port, "t" * 32, print))
    yield srv
    srv.stop()


@pytest.fixture
def study(tmp_path, protocol_file):
    """A study with P01's first trial complete and its second aborted early, and the app."""
    store = Store(tmp_path / "s.sqlite", create=True, protocol=load_protocol(protocol_file))
    app = StudyApp(store, ControllerKeeper(lambda: ThreadProcess(speed=4.0)), SessionManager,
                   log=lambda m: None)
    app.start()
    app.desk.register("P01")
    app.desk.start_next()
    assert wait_for(lambda: not app.desk.running(), PATIENCE)
    app.desk.start_next()
    assert wait_for(lambda: app.desk.session.progress()["samples"] > 50, PATIENCE)
    app.desk.abort()
    yield app
    app.shutdown("test over")
    store.close()


def test_a_stored_trial_reviews_as_it_was_recorded(study):
    store = study.store
    choices = trial_choices(store, "P01")
    assert len(choices) == 2 and [lbl.split(" · ")[-1].split(" (")[0] for lbl in choices] == [
        "complete", "aborted"]
    first, aborted = choices.values()
    review = load_review(store, first)
    samples = store.samples(first)
    protocol = store.protocol()
    assert review.measures == metrics.trial_measures(
        samples, Q=protocol.Q, R=protocol.R, threshold=protocol.interaction_threshold,
        theta_star=protocol.tasks["training"].theta_star)
    assert "SPARC" in review.measures_text() and "complete" in review.measures_text()
    frame = review.frame(0.5, 50)
    k = int(np.searchsorted(samples["t"], 0.5, side="right")) - 1
    assert frame.t == samples["t"][k] and np.array_equal(frame.q, samples["q"][k])
    assert np.array_equal(frame.theta, samples["theta"][k])
    assert len(frame.trail) == 50 and np.array_equal(frame.trail[-1], samples["q"][k])
    assert np.array_equal(frame.trail[0], samples["q"][0])  # the whole path so far
    # the training task learns a, b, c (θ0 → θ* differ there): θ and θ* of those are plotted
    data, names = review.theta_plot(points=100)
    assert names == ["a", "b", "c", "a*", "b*", "c*"] and len(data) == 7
    assert len(data[0]) == 100 and data[0][-1] == samples["t"][-1]
    assert np.all(data[4] == protocol.tasks["training"].theta_star[0])
    u, joints = review.u_h_plot(points=100)
    assert joints == ["PS", "FE", "RU"] and np.array_equal(u[1], samples["u_h"][
        np.unique(np.linspace(0, len(samples) - 1, 100).round().astype(int)), 0])
    assert load_review(store, aborted).row["status"] == "aborted"
    with pytest.raises(InputError, match="no trial #999"):
        load_review(store, 999)


def test_the_review_panel_scrubs_and_plays_in_its_own_scene(server, study):
    live = ParticipantDisplay(server, on_handle=None, panel=False, root="/live")
    view = ReviewView(server, study.store, live=live, busy=study.desk.running)
    view.build(server.gui)
    view.set_participants(["P01"])
    h = view.h
    assert h["who"].value == "P01" and h["trial"].value.endswith("aborted (#2)")
    h["trial"].value = next(iter(trial_choices(study.store, "P01")))
    view._load()
    assert view.scene.visible and not live.visible  # the live mirror hidden, not changed
    assert view.scene.correct.visible and len(h["charts"]) == 2
    assert h["charts"][0].title.startswith("θ(t)")
    samples = study.store.samples(1)
    assert view.scene.robot.position == pytest.approx(plane(samples["q"][0]), abs=1e-6)
    h["time"].value = 0.75  # the scrubber moves the robot marker
    k = int(np.searchsorted(samples["t"], 0.75, side="right")) - 1
    assert view.scene.robot.position == pytest.approx(plane(samples["q"][k]), abs=1e-6)
    assert view.scene.learned.visible
    h["time"].value = 0.0
    view.play()
    assert wait_for(lambda: h["time"].value >= view.review.duration - 1e-9, PATIENCE)
    assert view.scene.robot.position == pytest.approx(plane(samples["q"][-1]), abs=1e-6)
    view.back_to_live()
    assert live.visible and not view.scene.visible


def test_review_is_off_while_a_trial_runs(server, study):
    live = ParticipantDisplay(server, on_handle=None, panel=False, root="/live")
    view = ReviewView(server, study.store, live=live, busy=study.desk.running)
    view.build(server.gui)
    view.set_participants(["P01"])
    view.h["trial"].value = next(iter(trial_choices(study.store, "P01")))  # an older one
    view.load(1)
    study.desk.start_next()
    assert study.desk.running()
    view.set_busy(True)  # what the console does when the session shows a trial running
    assert live.visible and not view.scene.visible
    assert view.h["load"].disabled and view.h["time"].disabled and view.h["play"].disabled
    with pytest.raises(InputError, match="a trial is running"):
        view.load(1)
    before = view.scene.robot.position
    view.show(0.9)
    assert view.scene.robot.position == pytest.approx(before)
    assert wait_for(lambda: not study.desk.running(), PATIENCE)
    view.set_busy(False)
    view.set_participants(["P01"])  # the console's refresh after the trial
    assert not view.h["load"].disabled
    assert len(view.h["trial"].options) == 3  # the trial that just ended is listed, and picked
    assert view.h["trial"].value.endswith("(#3)")
