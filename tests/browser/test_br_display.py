"""In a real browser: the participant's view, a trial started from the console, one console only."""

import time

from br_helpers import blue_centroid, green_pixels, open_page, register, run_trial


def test_participant_page_renders_the_scene(browser, served):
    page = open_page(browser, served.participant)
    page.get_by_text("Please wait").first.wait_for(timeout=20000)
    time.sleep(1.0)
    png = page.locator("canvas").first.screenshot()
    (served.data / "participant_idle.png").write_bytes(png)
    from io import BytesIO

    import numpy as np
    from PIL import Image

    img = np.asarray(Image.open(BytesIO(png)).convert("RGB"))
    colours = len(np.unique(img.reshape(-1, 3), axis=0))
    assert colours > 30, f"the scene looks blank ({colours} colours)"
    assert blue_centroid(png) is not None, "the robot marker is not drawn"
    page.close()


def test_console_is_not_served_on_the_participant_port(browser, served):
    page = open_page(browser, served.participant)
    page.get_by_text("Please wait").first.wait_for(timeout=20000)
    text = page.locator("body").inner_text()
    for console_only in ("EMERGENCY STOP", "Register new participant", "Start next trial",
                         "Abort trial", "experimenter console"):
        assert console_only not in text
    assert page.get_by_role("button", name="Share").count() == 0
    page.close()


def test_a_trial_started_from_the_console_moves_the_robot_for_the_participant(browser, served):
    participant = open_page(browser, served.participant)
    console = open_page(browser, served.console)
    register(console, "P01")
    moved = []

    def watch():
        participant.bring_to_front()  # a background tab does not redraw its canvas
        try:
            participant.get_by_text("Follow the green point").wait_for(timeout=15000)
        except Exception:
            return  # the loop tripped at once (a stall on a busy machine): run_trial redoes it
        canvas = participant.locator("canvas").first
        during_trial = []  # robot centre in a screenshot that shows the correct trajectory
        for _ in range(3):  # a screenshot can take seconds on a busy machine
            png = canvas.screenshot()
            if green_pixels(png) > 200:
                during_trial.append(blue_centroid(png))
                (served.data / "participant_trial.png").write_bytes(png)
            if during_trial:
                break
        # the robot leaves its rest pose (where the idle page showed it) for the trajectory
        rest = blue_centroid((served.data / "participant_idle.png").read_bytes())
        for c in during_trial:
            if c is not None:
                moved.append(abs(c[0] - rest[0]) + abs(c[1] - rest[1]))

    run_trial(console, served, "Start familiarisation trial", during=watch)
    assert moved and max(moved) > 2.0, f"the robot did not move on the display ({moved} px)"
    console.get_by_text("Next: step 2/3").wait_for(timeout=10000)
    # a second console tab gets no controls
    second_console = open_page(browser, served.console)
    second_console.get_by_text("Console already open").wait_for(timeout=10000)
    assert second_console.get_by_role("button", name="EMERGENCY STOP").count() == 0
    second_console.close()
    participant.close()
    console.close()


def test_closing_the_console_mid_trial_stops_the_trial_and_makes_the_robot_safe(browser, served):
    from br_helpers import make_ready, press, trials, wait_until

    console = open_page(browser, served.console)
    make_ready(console)
    before = len(trials(served))
    press(console.get_by_role("button", name="Start recorded trial"))
    assert wait_until(lambda: len(trials(served)) > before, 60)
    console.close()  # the experimenter closes the last console tab mid-trial
    assert wait_until(lambda: trials(served)["status"].iloc[-1] == "aborted", 15)
    assert wait_until(lambda: "the experimenter console was closed" in served.output()
                      or "console closed" in served.output(), 5)
    console = open_page(browser, served.console)
    console.get_by_text("Fault:").first.wait_for(timeout=15000)  # safe state, in plain words
    console.close()


def test_only_the_printed_console_url_reaches_the_console(browser, served):
    """Without the token the console is a 403 page; a page of another origin — the participant
    display, same site, with the console's cookie in this browser — cannot open its websocket."""
    browser.clear_cookies()  # as a browser that never opened the printed URL
    plain = browser.new_page()
    for url in (f"http://127.0.0.1:{served.console_port}/",
                f"http://127.0.0.1:{served.console_port}/?token=guess"):
        response = plain.goto(url)
        assert response.status == 403 and "token" in plain.locator("body").inner_text()
    plain.close()
    console = open_page(browser, served.console)  # the printed URL: sets the cookie
    console.get_by_role("button", name="EMERGENCY STOP").wait_for(timeout=30000)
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
    assert (f"console: refused a websocket from 127.0.0.1: Origin "
            f"'http://127.0.0.1:{served.participant_port}' is not this server's own page"
            in served.output())
    participant.close()
