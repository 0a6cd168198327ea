"""In a real browser: the participant drags the twin's handle (LQR+L learns from it), then answers
the questionnaire, which survives a reload and lands in the store."""

import time

import numpy as np
from br_helpers import open_page, press, register, run_trial, scene_point, wait_until

from hardware.samples import INTERACTING
from study.store import Store

PS_ROW = -0.62  # app.display's PS gauge


def test_a_drag_on_the_handle_changes_theta_under_lqrl(browser, served):
    participant = open_page(browser, served.participant)
    console = open_page(browser, served.console)
    register(console, "P01")

    def drag():
        participant.bring_to_front()  # a background tab does not redraw (or pick) its scene
        try:
            participant.get_by_text("Follow the green point").wait_for(timeout=15000)
        except Exception:
            return  # the loop tripped at once (a stall on a busy machine): run_trial redoes it
        # the PS handle's arrow sits at the robot's PS angle (about 0 in the training task)
        x, y = scene_point(participant, 0.05, PS_ROW)
        participant.mouse.move(x, y)
        participant.mouse.down()
        for k in range(1, 13):
            participant.mouse.move(x + 12 * k, y)
            time.sleep(0.05)
        time.sleep(0.6)
        participant.mouse.up()

    trial_id = int(run_trial(console, served, "Start familiarisation trial", during=drag)
                   ["trial_id"])
    with Store(served.data / "lqrl-study.sqlite") as store:
        samples = store.samples(trial_id)
        theta0 = np.array(store.protocol().tasks["training"].theta0)
    pushed = (samples["flags"] & INTERACTING) != 0
    assert pushed.any(), "the drag did not push the robot"
    first_push = np.argmax(pushed)
    assert np.allclose(samples["theta"][:first_push], theta0), "θ moved before any push"
    assert samples["u_h"][pushed, 0].mean() > 0, "dragging right should pull PS positive"
    change = samples["theta"][-1] - theta0
    assert change[2] > 1e-3, f"LQR+L did not learn the PS offset c from the drag: {change}"
    participant.close()
    console.close()


def _title(page):
    return page.get_by_role("heading", name="About the robot you just worked with")


def _move_every_slider(page) -> None:
    sliders = page.get_by_role("slider")
    assert sliders.count() == 8
    for k in range(8):
        sliders.nth(k).focus()
        sliders.nth(k).press("ArrowRight" if k % 2 else "ArrowLeft")


def test_the_questionnaire_survives_a_reload_and_is_stored_once(browser, served):
    console = open_page(browser, served.console)
    run_trial(console, served, "Start recorded trial")
    participant = open_page(browser, served.participant)
    _title(participant).wait_for(timeout=15000)
    refusal = participant.get_by_text("Please move the slider of every statement")
    for _ in range(3):  # a click on a page still settling in software WebGL can be lost
        press(participant.get_by_role("button", name="Send answers"))  # nothing moved yet
        if wait_until(refusal.is_visible, 10, 0.2):
            break
    assert refusal.is_visible(), "sending with untouched sliders was not refused"
    participant.reload()
    _title(participant).wait_for(timeout=15000)
    _move_every_slider(participant)
    time.sleep(0.5)
    press(participant.get_by_role("button", name="Send answers"))
    participant.get_by_text("The session is complete").wait_for(timeout=15000)
    with Store(served.data / "lqrl-study.sqlite") as store:
        answers = store.answers()
    assert len(answers) == 8 and set(answers["participant"]) == {"P01"}
    assert sorted(answers["value"]) == [3] * 4 + [5] * 4
    assert answers["answered_at"].notna().all()
    console.get_by_text("Session complete").first.wait_for(timeout=10000)
    participant.reload()
    time.sleep(2.0)
    assert _title(participant).count() == 0
    participant.close()
    console.close()
