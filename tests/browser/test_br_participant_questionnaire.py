"""In a real browser: the participant's questionnaire (app.participant.questionnaire) on a
participant
display server of its own. An unanswered item looks unanswered, an answer (4 included) is one
click, an incomplete questionnaire is refused, and every protocol string is shown as text:
markup in it is neither rendered nor run (the protocol's validation refuses markup too; the
view does not rely on it, so its items here are made directly, past that validation)."""

import dataclasses
import threading

import pytest
from br_helpers import free_port, open_page, press, wait_until

from app.participant.questionnaire import QuestionnaireDesk
from app.web.access import participant_access
from app.web.servers import bind
from study.protocol import load_protocol

PAYLOAD = "<iframe srcdoc=\"<script>parent.document.body.dataset.x='1'</script>\">"
MARKDOWN = "**bold** and [a link](http://example.com/)"
ANCHOR = "<b>never</b>"
TITLE = "About the robot you just worked with"


class _Desk:
    """The questionnaire's side of the study desk: due while not yet answered; stores once."""

    def __init__(self, items):
        self.items = items
        self.stored: list[dict] = []
        self.lock = threading.Lock()

    def due(self):
        with self.lock:
            return None if self.stored else ("lqrl", self.items)

    def submit(self, values: dict) -> None:
        with self.lock:
            self.stored.append(dict(values))


@pytest.fixture(scope="module")
def questionnaire():
    items = list(load_protocol().questionnaire)
    items[0] = dataclasses.replace(items[0], text=PAYLOAD)
    items[1] = dataclasses.replace(items[1], text=MARKDOWN, anchors=(ANCHOR, "always"))
    port = free_port()
    server = bind("127.0.0.1", port, "--participant-port", label="participant display",
                  access=participant_access("127.0.0.1", port, print))
    desk = _Desk(items)
    QuestionnaireDesk(server, desk.due, desk.submit)
    try:
        yield f"http://127.0.0.1:{port}", desk
    finally:
        server.stop()


def _item_buttons(page, k: int):
    """The buttons of questionnaire item ``k`` (1-based)."""
    return page.locator(f"xpath=//*[text()='Item {k}']/ancestor::div"
                        "[contains(@class,'mantine-Flex-root')][1]//button")


def test_unanswered_items_look_unanswered_and_four_is_one_click(browser, questionnaire):
    url, desk = questionnaire
    page = open_page(browser, url)
    page.get_by_role("heading", name=TITLE).wait_for(timeout=60000)
    n = len(desk.items)

    # the protocol's strings are text: shown as written, no element made from them, no script
    page.get_by_text(PAYLOAD).wait_for(timeout=30000)
    page.get_by_text(MARKDOWN).wait_for(timeout=30000)
    page.get_by_text(f"1 = {ANCHOR}", exact=True).wait_for(timeout=30000)
    assert page.locator("iframe").count() == 0
    assert page.locator("a[href='http://example.com/']").count() == 0
    assert page.evaluate("document.body.dataset.x") is None

    # nothing is chosen before the participant chooses: every item says so, no button marked
    assert page.get_by_text("not answered yet", exact=True).count() == n
    for k in range(1, n + 1):
        labels = [s.strip() for s in _item_buttons(page, k).all_inner_texts()]
        assert labels == [str(v) for v in range(1, 8)], labels

    refusal = page.get_by_text("Please choose an answer for every statement")
    for _ in range(3):  # a click on a page still settling in software WebGL can be lost
        press(page.get_by_role("button", name="Send answers"))
        if wait_until(refusal.is_visible, 10, 0.2):
            break
    assert refusal.is_visible(), "an unanswered questionnaire was not refused"
    assert desk.stored == []

    # one click on 4 answers 4 (the middle of the scale, where the sliders used to start)
    for k in range(1, n + 1):
        _item_buttons(page, k).nth(3).click(force=True)
        _item_buttons(page, k).filter(has_text="4 ✓").wait_for(timeout=30000)
    assert wait_until(lambda: page.get_by_text("your answer: 4", exact=True).count() == n, 30)
    assert page.get_by_text("not answered yet", exact=True).count() == 0

    press(page.get_by_role("button", name="Send answers"))
    assert wait_until(lambda: desk.stored, 30), "the answers were not sent"
    assert desk.stored == [{item.id: 4 for item in desk.items}]
    assert wait_until(lambda: page.get_by_role("heading", name=TITLE).count() == 0, 30)
    assert page.evaluate("document.body.dataset.x") is None
