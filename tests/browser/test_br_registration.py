"""In a real browser: the experimenter registers a participant with the protocol's
demographics chosen in the console's dropdowns; the choices land in the store with them, and
the dropdowns are back at "not asked" for the next participant (issue 26)."""

from br_helpers import PATIENCE, open_page, register, wait_until

from app.console.page import NOT_ASKED
from study.protocol import PREFER_NOT
from study.store import Store


def test_the_chosen_demographics_are_stored_with_the_participant(browser, served):
    console = open_page(browser, served.console)
    code = register(console, choices={"Age range": "25-29", "Sex": PREFER_NOT,
                                      "Hand used on the robot": "left"})
    with Store(served.data / "lqrl-study.sqlite", readonly=True) as store:
        people = store.participants().set_index("participant")
    assert people.loc[code, "age_range"] == "25-29" and people.loc[code, "hand_used"] == "left"
    assert people.loc[code, ["sex", "handedness", "technical_background"]].isna().all()
    labels = ("Age range", "Sex", "Hand used on the robot")
    assert wait_until(lambda: all(console.get_by_role("combobox", name=label,
                                                      exact=True).input_value() == NOT_ASKED
                                  for label in labels), PATIENCE)
