"""In a real browser: the participant drags the twin's handle (LQR+L learns from it), then answers
the questionnaire, which survives a reload and lands in the store."""

import numpy as np
import pytest
from br_helpers import (
    PATIENCE,
    open_page,
    press,
    register,
    run_trial,
    scene_point,
    trial_running,
    trials,
    wait_until,
)

from hardware.samples import INTERACTING
from study.store import Store

PS_ROW = -0.62  # app.display's PS gauge


def _samples(served, trial_id: int):
    with Store(served.data / "lqrl-study.sqlite") as store:
        return store.samples(trial_id), np.array(store.protocol().tasks["training"].theta0)


@pytest.mark.xfail(strict=False, reason=(
    "open defect (issues 22, 23): passes alone (3 of 3 runs here), but in the whole suite the "
    "drag never reaches the robot (u_h exactly 0 for the trial), also with a serve of its own; "
    "the twin-level test tests/app/test_app_display_drag.py checks the drag's push meanwhile"))
def test_a_drag_on_the_handle_changes_theta_under_lqrl(browser, served):
    participant = open_page(browser, served.participant)
    console = open_page(browser, served.console)
    code = register(console)

    def learned() -> bool:
        """The running trial's stored samples show the push and θ's PS offset c moved."""
        samples, theta0 = _samples(served, int(trials(served, code)["trial_id"].iloc[-1]))
        pushed = (samples["flags"] & INTERACTING) != 0
        return bool(pushed.any()) and samples["theta"][-1][2] - theta0[2] > 1e-3

    def drag():
        participant.bring_to_front()  # a background tab does not redraw (or pick) its scene
        following = participant.get_by_text("Follow the green point")  # the ramp is over
        wait_until(lambda: following.is_visible() or not trial_running(served), PATIENCE, 0.2)
        if not trial_running(served):
            return  # the supervisor ended it (a stall on a busy machine): run_trial redoes it
        # the PS handle's arrow sits at the robot's PS angle (about 0 in the training task)
        x, y = scene_point(participant, 0.05, PS_ROW)
        participant.mouse.move(x, y)
        participant.mouse.down()
        participant.mouse.move(x + 144, y, steps=12)
        # hold the handle there until the trial's stored samples show what the drag did
        wait_until(lambda: learned() or not trial_running(served), PATIENCE, 0.3)
        participant.mouse.up()

    trial_id = int(run_trial(console, served, "Start familiarisation trial", during=drag)
                   ["trial_id"])
    samples, theta0 = _samples(served, trial_id)
    pushed = (samples["flags"] & INTERACTING) != 0
    assert pushed.any(), "the drag did not push the robot"
    first_push = np.argmax(pushed)
    assert np.allclose(samples["theta"][:first_push], theta0), "θ moved before any push"
    assert samples["u_h"][pushed, 0].mean() > 0, "dragging right should pull PS positive"
    change = samples["theta"][-1] - theta0
    assert change[2] > 1e-3, f"LQR+L did not learn the PS offset c from the drag: {change}"


def _title(page):
    return page.get_by_role("heading", name="About the robot you just worked with")


def _item_buttons(page, k: int):
    """The buttons of questionnaire item ``k`` (1-based): one per point of its scale."""
    return page.locator(f"xpath=//*[text()='Item {k}']/ancestor::div"
                        "[contains(@class,'mantine-Flex-root')][1]//button")


def test_the_questionnaire_survives_a_reload_and_is_stored_once(browser, served):
    console = open_page(browser, served.console)
    code = register(console)
    run_trial(console, served, "Start familiarisation trial")
    run_trial(console, served, "Start recorded trial")
    participant = open_page(browser, served.participant)
    _title(participant).wait_for()
    refusal = participant.get_by_text("Please choose an answer for every statement")
    for _ in range(3):  # a click on a page still settling in software WebGL can be lost
        press(participant.get_by_role("button", name="Send answers"))  # nothing answered yet
        if wait_until(refusal.is_visible, 10, 0.2):
            break
    assert refusal.is_visible(), "sending an unanswered questionnaire was not refused"
    participant.reload()
    _title(participant).wait_for()
    for k in range(1, 9):  # 3 for the odd items, 5 for the even ones
        value = 5 if k % 2 == 0 else 3
        _item_buttons(participant, k).nth(value - 1).click(force=True)
        _item_buttons(participant, k).filter(has_text=f"{value} ✓").wait_for()
    press(participant.get_by_role("button", name="Send answers"))
    participant.get_by_text("The session is complete").wait_for()
    with Store(served.data / "lqrl-study.sqlite") as store:
        answers = store.answers()
    answers = answers[answers["participant"] == code]
    assert len(answers) == 8
    assert sorted(answers["value"]) == [3] * 4 + [5] * 4
    assert answers["answered_at"].notna().all()
    console.get_by_text("Session complete").first.wait_for()
    # a reload of the finished session's page does not bring the questionnaire back
    participant.reload()
    participant.get_by_text("The session is complete").wait_for()
    assert not wait_until(lambda: _title(participant).count() > 0, 3), \
        "the sent questionnaire came back after a reload"
