"""In a real browser: the participant's view between trials, and who may reach the console."""

from io import BytesIO

import numpy as np
from br_helpers import (
    PATIENCE,
    blue_centroid,
    open_page,
    shot,
    wait_until,
)
from PIL import Image


def _colours(png: bytes) -> int:
    img = np.asarray(Image.open(BytesIO(png)).convert("RGB"))
    return len(np.unique(img.reshape(-1, 3), axis=0))


def _live(page) -> None:
    """Wait until the participant page's panel has come: its legend, shown in every state
    (the shared serve's current participant may be anywhere in a session, or done)."""
    page.get_by_text("where the robot should be now").first.wait_for()


def test_participant_page_renders_the_scene(browser, served):
    page = open_page(browser, served.participant)
    _live(page)
    canvas = page.locator("canvas").first
    assert wait_until(lambda: _colours(shot(page, of=canvas)) > 30, PATIENCE, 0.5), \
        "the scene looks blank"
    assert blue_centroid(shot(page, of=canvas)) is not None, "the robot marker is not drawn"


def test_console_is_not_served_on_the_participant_port(browser, served):
    page = open_page(browser, served.participant)
    _live(page)
    text = page.locator("body").inner_text()
    for console_only in ("EMERGENCY STOP", "Register new participant", "Start next trial",
                         "Abort trial", "experimenter console"):
        assert console_only not in text
    assert page.get_by_role("button", name="Share").count() == 0


def test_only_the_printed_console_url_reaches_the_console(browser, served):
    """Without the token the console is a 403 page; a page of another origin — the participant
    display, same site, with the console's cookie in this browser — cannot open its websocket."""
    browser.clear_cookies()  # as a browser that never opened the printed URL
    plain = browser.new_page()
    try:
        for url in (f"http://127.0.0.1:{served.console_port}/",
                    f"http://127.0.0.1:{served.console_port}/?token=guess"):
            response = plain.goto(url)
            assert response.status == 403 and "token" in plain.locator("body").inner_text()
    finally:
        plain.close()
    console = open_page(browser, served.console)  # the printed URL: sets the cookie
    console.get_by_role("button", name="EMERGENCY STOP").wait_for()
    console.close()
    participant = open_page(browser, served.participant)
    import viser

    outcome = participant.evaluate(
        """([url, protocol]) => new Promise(done => {
            const ws = new WebSocket(url, [protocol]);
            ws.onopen = () => { ws.close(); done("open"); };
            ws.onerror = () => done("refused");
        })""", [f"ws://127.0.0.1:{served.console_port}", f"viser-v{viser.__version__}"])
    assert outcome == "refused"
    assert wait_until(lambda: (
        f"console: refused a websocket from 127.0.0.1: Origin "
        f"'http://127.0.0.1:{served.participant_port}' is not this server's own page"
        in served.output()), 10)
