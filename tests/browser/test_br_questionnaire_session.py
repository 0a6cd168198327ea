"""In a real browser: the participant answers the questionnaire, which survives a reload and
lands in the store."""

from br_helpers import (
    open_page,
    press,
    register,
    run_trial,
    wait_until,
)

from study.store import Store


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
