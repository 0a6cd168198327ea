"""In a real Chromium, during a trial (the "live" serve: a trial runs until the test ends it,
so nothing here races a trial's end on a slow machine):

- the participant sees the robot move in a trial started from the console, and a second
  console tab gets no controls;
- a drag on the twin's handle pushes the robot and LQR+L learns from it;
- closing the console mid-trial stops the trial and makes the robot safe;
- the console's e-stop (issue 23, item 2) stays in view however far the panel is scrolled and
  whatever is opened, and it — and the Escape key — put the robot in its safe state;
- the console is never stale silently (item 1): when serve stops answering, a red bar says so
  within seconds, and goes when serve answers again.
"""

from __future__ import annotations

import os
import re
import signal

import numpy as np
import pytest
from br_helpers import (
    PATIENCE,
    blue_centroid,
    field,
    green_pixels,
    live_trial,
    make_ready,
    open_page,
    press,
    register,
    scene_point,
    shot,
    start_trial,
    trial_running,
    trials,
    wait_until,
)

from hardware.control.samples import INTERACTING
from study.store import Store

WAIT = 300.0  # s: a GUI round trip took over 60 s with the 2 shared cores at a load of 30
#: the console's first load alone took 240 s at a load of 30 (canvas 220 s, controls 16 s more)
pytestmark = pytest.mark.timeout(2400)


def _estop(console):
    return console.get_by_role("button", name="EMERGENCY STOP")


START = re.compile(r"^Start (familiarisation|recorded) ")


def _scroll_to_the_end(console) -> None:
    """Open every folder and scroll the console's panel to its very end."""
    console.get_by_text("Plan", exact=True).first.click(force=True)  # shut at first
    end = console.get_by_role("button", name="End session")
    end.scroll_into_view_if_needed()
    console.evaluate("""() => document.querySelectorAll('.mantine-ScrollArea-viewport')
                          .forEach(v => { v.scrollTop = v.scrollHeight; })""")
    assert wait_until(lambda: console.evaluate("""() => {
        const v = [...document.querySelectorAll('.mantine-ScrollArea-viewport')]
            .find(v => v.querySelector("[data-lqrl-beat]"));
        return v && v.scrollTop > 0 && v.scrollTop + v.clientHeight >= v.scrollHeight - 2;
    }"""), WAIT), "the panel did not scroll to its end"


def _fully_in_view_and_on_top(console) -> bool:
    """The e-stop is inside the window, not clipped, and nothing covers its centre."""
    return console.evaluate("""() => {
        const b = [...document.querySelectorAll('button')]
            .find(b => b.textContent.includes('EMERGENCY STOP'));
        if (!b) return false;
        const r = b.getBoundingClientRect();
        if (r.top < 0 || r.left < 0 || r.bottom > innerHeight || r.right > innerWidth) return false;
        let clip = b.parentElement;  // clipped by a scrolled ancestor?
        for (; clip; clip = clip.parentElement) {
            const c = clip.getBoundingClientRect();
            if (getComputedStyle(clip).overflowY !== 'visible'
                && (r.top < c.top - 1 || r.bottom > c.bottom + 1)) return false;
        }
        const hit = document.elementFromPoint((r.left + r.right) / 2, (r.top + r.bottom) / 2);
        return hit !== null && b.contains(hit);
    }""")


def _text_beside_the_estop(console) -> int:
    """Dark pixels in the 8 px strips left and right of the e-stop: what scrolled under its
    pinned row shows there unless the row's background hides it (0 when it does)."""
    import io

    from PIL import Image

    r = console.evaluate("""() => {
        const b = [...document.querySelectorAll('button')]
            .find(b => b.textContent.includes('EMERGENCY STOP'));
        const r = b.getBoundingClientRect();
        return {left: r.left, right: r.right, top: r.top, height: r.height};
    }""")
    dark = 0
    for x in (r["left"] - 8, r["right"] + 1):
        png = shot(console, {"x": x, "y": r["top"], "width": 7, "height": r["height"]})
        img = np.asarray(Image.open(io.BytesIO(png)).convert("L"))
        dark += int((img < 128).sum())
    return dark


def _safe(console) -> bool:
    return console.get_by_text("ROBOT IN SAFE STATE").count() > 0


def _estops(served, code: str) -> int:
    with Store(served.data / "lqrl-study.sqlite") as store:
        events = store.events()
    return int(((events["kind"] == "estop") & (events["participant"] == code)).sum())


def test_the_estop_stays_in_view_scrolled_and_stops_the_robot_by_click_and_by_key(
        browser, served_live):
    console = open_page(browser, served_live.console, WAIT)
    code = f"E{os.getpid()}"
    field(console, "New code").wait_for(state="visible", timeout=WAIT * 1000)
    try:
        register(console, code)
    except Exception:
        print(served_live.output()[-3000:])  # what serve said (a page dropped? late?)
        raise
    # the page said it was connecting until its controls came, then hid that
    assert console.locator("#lqrl-connecting").count() == 1
    assert not console.locator("#lqrl-connecting").is_visible()
    for how in ("click", "key"):
        before = _estops(served_live, code)
        start_trial(console, served_live, START)
        _scroll_to_the_end(console)
        assert wait_until(lambda: _fully_in_view_and_on_top(console), WAIT), \
            "the e-stop is out of view with the panel scrolled to its end"
        assert _text_beside_the_estop(console) == 0, \
            "the status lines scrolled under the pinned e-stop show beside it"
        if how == "click":
            # at its place on screen, which nothing covers (checked above); forced: Playwright's
            # wait for two equal animation frames can take minutes with software WebGL
            _estop(console).click(force=True, timeout=WAIT * 1000)
        else:  # the console's page has the focus (its panel was just clicked and scrolled)
            console.keyboard.press("Escape")
        assert wait_until(lambda n=before: _estops(served_live, code) > n, WAIT, 0.3), \
            f"the e-stop by {how} was not stored"
        assert wait_until(lambda: _safe(console), WAIT), f"no safe state after the {how}"
        assert wait_until(lambda: not trial_running(served_live), WAIT), \
            f"the trial went on after the e-stop by {how}"
        assert trials(served_live, code)["status"].iloc[-1] == "aborted"


def test_a_console_that_gets_no_updates_says_so_and_recovers(browser, served_live):
    """serve frozen (SIGSTOP: as if its process were starved): within seconds a red bar over
    the console says it gets no updates; serve going on (SIGCONT), the bar goes."""
    console = open_page(browser, served_live.console, WAIT)
    _estop(console).wait_for(timeout=WAIT * 1000)
    console.get_by_text("Loop:").first.wait_for(timeout=WAIT * 1000)
    bar = console.locator("#lqrl-stale")
    assert wait_until(lambda: bar.count() == 1 and not bar.is_visible(), WAIT), \
        "the stale bar shows while serve runs"
    served_live.proc.send_signal(signal.SIGSTOP)
    try:
        assert wait_until(bar.is_visible, 60), "no sign of a console gone stale"
        assert "No update from serve" in bar.inner_text()
    finally:
        served_live.proc.send_signal(signal.SIGCONT)
    assert wait_until(lambda: not bar.is_visible(), WAIT), "the stale bar stayed"


# -- the participant's view during a trial ------------------------------------------------------
PS_ROW = -0.62  # app.participant.display's PS gauge


def _idle_robot(page) -> tuple[float, float]:
    """Where the participant's page draws the robot between trials (its canvas, once drawn)."""
    canvas = page.locator("canvas").first
    taken = {}

    def drawn():
        taken["png"] = shot(page, of=canvas)
        return blue_centroid(taken["png"]) is not None

    assert wait_until(drawn, PATIENCE, 0.5), "the robot marker is not drawn"
    return blue_centroid(taken["png"])


def test_a_trial_started_from_the_console_moves_the_robot_for_the_participant(browser,
                                                                              served_live):
    participant = open_page(browser, served_live.participant)
    console = open_page(browser, served_live.console)
    register(console)
    participant.bring_to_front()  # a background tab does not redraw its canvas
    participant.get_by_text("Please wait").first.wait_for()
    rest = _idle_robot(participant)  # the robot at rest, where this page draws it now
    moved = []  # px the robot was from rest in a screenshot that shows the trial

    def watch() -> bool:
        """Screenshots while the trial runs (each can take a second on a busy machine) until
        one shows the trial's green trajectory and the robot away from rest."""
        participant.bring_to_front()
        canvas = participant.locator("canvas").first
        while trial_running(served_live):
            png = shot(participant, of=canvas)
            robot = blue_centroid(png)
            if green_pixels(png) > 200 and robot is not None:
                moved.append(abs(robot[0] - rest[0]) + abs(robot[1] - rest[1]))
                if moved[-1] > 2.0:
                    return True
        return False

    live_trial(console, served_live, "Start familiarisation trial", watch)
    assert moved and max(moved) > 2.0, f"the robot did not move on the display ({moved} px)"
    # a second console tab gets no controls
    second_console = open_page(browser, served_live.console)
    second_console.get_by_text("Console already open").wait_for()
    assert second_console.get_by_role("button", name="EMERGENCY STOP").count() == 0


def _samples(served, trial_id: int):
    with Store(served.data / "lqrl-study.sqlite") as store:
        return store.samples(trial_id), np.array(store.protocol().tasks["training"].theta0)


def test_a_drag_on_the_handle_changes_theta_under_lqrl(browser, served_live):
    participant = open_page(browser, served_live.participant)
    console = open_page(browser, served_live.console)
    code = register(console)

    def learned() -> bool:
        """The running trial's stored samples show the push and θ's PS offset c moved."""
        samples, theta0 = _samples(served_live,
                                   int(trials(served_live, code)["trial_id"].iloc[-1]))
        pushed = (samples["flags"] & INTERACTING) != 0
        return bool(pushed.any()) and samples["theta"][-1][2] - theta0[2] > 1e-3

    def drag() -> bool:
        participant.bring_to_front()  # a background tab does not redraw (or pick) its scene
        following = participant.get_by_text("Follow the green point")  # the ramp is over
        if not wait_until(lambda: following.is_visible() or not trial_running(served_live),
                          PATIENCE, 0.2) or not trial_running(served_live):
            return False  # the supervisor ended it (a stall under load): live_trial redoes it
        # the PS handle's arrow sits at the robot's PS angle (about 0 in the training task)
        x, y = scene_point(participant, 0.05, PS_ROW)
        participant.mouse.move(x, y)
        participant.mouse.down()
        participant.mouse.move(x + 144, y, steps=12)
        # hold the handle there until the trial's stored samples show what the drag did
        seen = wait_until(lambda: learned() or not trial_running(served_live), PATIENCE, 0.3)
        participant.mouse.up()
        return seen and learned()

    trial_id = int(live_trial(console, served_live, "Start familiarisation trial", drag)
                   ["trial_id"])
    samples, theta0 = _samples(served_live, trial_id)
    pushed = (samples["flags"] & INTERACTING) != 0
    assert pushed.any(), "the drag did not push the robot"
    # θ̇ = α (∂ξ/∂θ)ᵀ Λ u_h: no tick without a push moves θ. Checked tick by tick on the
    # estimator's u_h, not on the INTERACTING flag: a push that grows through the soft
    # deadband is learned from before ‖u_h‖ reaches the interaction threshold
    theta, still = samples["theta"], np.all(samples["u_h"] == 0.0, axis=1)
    assert np.array_equal(theta[0], theta0) or not still[0], "θ moved before any push"
    assert np.array_equal(theta[1:][still[1:]], theta[:-1][still[1:]]), \
        "θ moved on a tick without a push"
    assert samples["u_h"][pushed, 0].mean() > 0, "dragging right should pull PS positive"
    # the PS arrow alone pushes PS alone (issue 23, item 3): FE and RU get no push
    with Store(served_live.data / "lqrl-study.sqlite") as store:
        threshold = store.protocol().interaction_threshold  # ‖u_h‖ that counts, N·m
    other = np.abs(samples["u_h"][:, 1:]).max()
    assert other < threshold, f"a PS-only drag pushed FE/RU with {other:.4f} N·m"
    change = samples["theta"][-1] - theta0
    assert change[2] > 1e-3, f"LQR+L did not learn the PS offset c from the drag: {change}"
    # and only the PS offset c is learned: the FE-RU ellipse (a, b, d, e, f) and the rate g
    # stay (the defect learned -0.11 to -0.18 rad of them)
    assert np.abs(np.delete(change, 2)).max() < 1e-6, f"θ changed beyond c: {change}"


def test_closing_the_console_mid_trial_stops_the_trial_and_makes_the_robot_safe(browser,
                                                                                served_live):
    console = open_page(browser, served_live.console)
    code = register(console)
    make_ready(console)
    press(console.get_by_role("button", name="Start familiarisation trial"))
    assert wait_until(lambda: len(trials(served_live, code)) == 1, PATIENCE, 0.3), \
        "the trial did not start"
    console.close()  # the experimenter closes the last console tab mid-trial
    assert wait_until(lambda: trials(served_live, code)["status"].iloc[-1] != "incomplete",
                      PATIENCE, 0.3)
    assert trials(served_live, code)["status"].iloc[-1] == "aborted"
    assert wait_until(lambda: "the experimenter console was closed" in served_live.output()
                      or "console closed" in served_live.output(), PATIENCE)
    console = open_page(browser, served_live.console)
    console.get_by_text("Fault:").first.wait_for()  # safe state, in plain words
