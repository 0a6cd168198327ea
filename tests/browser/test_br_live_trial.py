"""The console's e-stop in a real Chromium (issue 23, item 2): it stays in view however far
the panel is scrolled and whatever is opened, and it — and the Escape key — put the robot in its
safe state. And the page is never stale silently (item 1): when serve stops answering, a red bar
says so within seconds, and goes when serve answers again."""

from __future__ import annotations

import os
import re
import signal

import pytest
from br_helpers import field, make_ready, open_page, press, register, trials, wait_until

WAIT = 300.0  # s: a GUI round trip took over 60 s with the 2 shared cores at a load of 30
#: the console's first load alone took 240 s at a load of 30 (canvas 220 s, controls 16 s more)
pytestmark = pytest.mark.timeout(2400)


def _estop(console):
    return console.get_by_role("button", name="EMERGENCY STOP")


def _start_trial(console, served) -> None:
    """Start the participant's next trial and wait until it is stored as running."""
    before = len(trials(served))
    make_ready(console)
    start = console.get_by_role("button", name=re.compile(r"^Start (familiarisation|recorded) "))
    try:
        press(start, WAIT)
    except Exception:
        console.screenshot(path=str(served.data / "no-start.png"))
        print(served.data / "no-start.png", served.output()[-2000:])
        raise
    assert wait_until(lambda: len(trials(served)) > before, WAIT, 0.3), "no trial started"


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


def _safe(console) -> bool:
    return console.get_by_text("ROBOT IN SAFE STATE").count() > 0


def _estops(served, code: str) -> int:
    from study.store import Store

    with Store(served.data / "lqrl-study.sqlite") as store:
        events = store.events()
    return int(((events["kind"] == "estop") & (events["participant"] == code)).sum())


def test_the_estop_stays_in_view_scrolled_and_stops_the_robot_by_click_and_by_key(
        browser, served):
    console = open_page(browser, served.console, WAIT)
    code = f"E{os.getpid()}"
    field(console, "New code").wait_for(state="visible", timeout=WAIT * 1000)
    try:
        register(console, code)
    except Exception:
        print(served.output()[-3000:])  # what serve said (a page dropped? late?)
        raise
    # the page said it was connecting until its controls came, then hid that
    assert console.locator("#lqrl-connecting").count() == 1
    assert not console.locator("#lqrl-connecting").is_visible()
    for how in ("click", "key"):
        before = _estops(served, code)
        _start_trial(console, served)
        _scroll_to_the_end(console)
        assert wait_until(lambda: _fully_in_view_and_on_top(console), WAIT), \
            "the e-stop is out of view with the panel scrolled to its end"
        if how == "click":
            # at its place on screen, which nothing covers (checked above); forced: Playwright's
            # wait for two equal animation frames can take minutes with software WebGL
            _estop(console).click(force=True, timeout=WAIT * 1000)
        else:  # the console's page has the focus (its panel was just clicked and scrolled)
            console.keyboard.press("Escape")
        assert wait_until(lambda n=before: _estops(served, code) > n, WAIT, 0.3), \
            f"the e-stop by {how} was not stored"
        assert wait_until(lambda: _safe(console), WAIT), f"no safe state after the {how}"


def test_a_console_that_gets_no_updates_says_so_and_recovers(browser, served):
    """serve frozen (SIGSTOP: as if its process were starved): within seconds a red bar over
    the console says it gets no updates; serve going on (SIGCONT), the bar goes."""
    console = open_page(browser, served.console, WAIT)
    _estop(console).wait_for(timeout=WAIT * 1000)
    console.get_by_text("Loop:").first.wait_for(timeout=WAIT * 1000)
    bar = console.locator("#lqrl-stale")
    assert wait_until(lambda: bar.count() == 1 and not bar.is_visible(), WAIT), \
        "the stale bar shows while serve runs"
    served.proc.send_signal(signal.SIGSTOP)
    try:
        assert wait_until(bar.is_visible, 60), "no sign of a console gone stale"
        assert "No update from serve" in bar.inner_text()
    finally:
        served.proc.send_signal(signal.SIGCONT)
    assert wait_until(lambda: not bar.is_visible(), WAIT), "the stale bar stayed"
