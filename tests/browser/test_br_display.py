"""In a real browser: the participant's view, a trial started from the console, one console only."""

from io import BytesIO

import numpy as np
from br_helpers import (
    PATIENCE,
    blue_centroid,
    green_pixels,
    make_ready,
    open_page,
    press,
    register,
    run_trial,
    trial_running,
    trials,
    wait_until,
)
from PIL import Image


def _colours(png: bytes) -> int:
    img = np.asarray(Image.open(BytesIO(png)).convert("RGB"))
    return len(np.unique(img.reshape(-1, 3), axis=0))


def _idle_robot(page) -> tuple[float, float]:
    """Where the participant's page draws the robot between trials (its canvas, once drawn)."""
    canvas = page.locator("canvas").first
    shot = {}

    def drawn():
        shot["png"] = canvas.screenshot()
        return blue_centroid(shot["png"]) is not None

    assert wait_until(drawn, PATIENCE, 0.5), "the robot marker is not drawn"
    return blue_centroid(shot["png"])


def test_participant_page_renders_the_scene(browser, served):
    page = open_page(browser, served.participant)
    page.get_by_text("Please wait").first.wait_for()
    canvas = page.locator("canvas").first
    assert wait_until(lambda: _colours(canvas.screenshot()) > 30, PATIENCE, 0.5), \
        "the scene looks blank"
    assert blue_centroid(canvas.screenshot()) is not None, "the robot marker is not drawn"


def test_console_is_not_served_on_the_participant_port(browser, served):
    page = open_page(browser, served.participant)
    page.get_by_text("Please wait").first.wait_for()
    text = page.locator("body").inner_text()
    for console_only in ("EMERGENCY STOP", "Register new participant", "Start next trial",
                         "Abort trial", "experimenter console"):
        assert console_only not in text
    assert page.get_by_role("button", name="Share").count() == 0


def test_a_trial_started_from_the_console_moves_the_robot_for_the_participant(browser, served):
    participant = open_page(browser, served.participant)
    console = open_page(browser, served.console)
    register(console)
    participant.bring_to_front()  # a background tab does not redraw its canvas
    participant.get_by_text("Please wait").first.wait_for()
    rest = _idle_robot(participant)  # the robot at rest, where this page draws it now
    moved = []  # px the robot was from rest in a screenshot that shows the trial

    def watch():
        participant.bring_to_front()
        canvas = participant.locator("canvas").first
        # screenshots for as long as the trial runs (each can take seconds on a busy machine),
        # until one shows the trial's green trajectory and the robot away from rest
        while trial_running(served) and not (moved and max(moved) > 2.0):
            png = canvas.screenshot()
            robot = blue_centroid(png)
            if green_pixels(png) > 200 and robot is not None:
                moved.append(abs(robot[0] - rest[0]) + abs(robot[1] - rest[1]))

    run_trial(console, served, "Start familiarisation trial", during=watch)
    assert moved and max(moved) > 2.0, f"the robot did not move on the display ({moved} px)"
    console.get_by_text("Next: step 2/3").wait_for()
    # a second console tab gets no controls
    second_console = open_page(browser, served.console)
    second_console.get_by_text("Console already open").wait_for()
    assert second_console.get_by_role("button", name="EMERGENCY STOP").count() == 0


def test_closing_the_console_mid_trial_stops_the_trial_and_makes_the_robot_safe(browser, served):
    console = open_page(browser, served.console)
    code = register(console)
    make_ready(console)
    press(console.get_by_role("button", name="Start familiarisation trial"))
    assert wait_until(lambda: len(trials(served, code)) == 1, PATIENCE, 0.3), \
        "the trial did not start"
    console.close()  # the experimenter closes the last console tab mid-trial
    assert wait_until(lambda: trials(served, code)["status"].iloc[-1] != "incomplete",
                      PATIENCE, 0.3)
    assert trials(served, code)["status"].iloc[-1] == "aborted"
    assert wait_until(lambda: "the experimenter console was closed" in served.output()
                      or "console closed" in served.output(), PATIENCE)
    console = open_page(browser, served.console)
    console.get_by_text("Fault:").first.wait_for()  # safe state, in plain words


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
