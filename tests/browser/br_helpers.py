"""Real-browser test infrastructure: Debian's Chromium driven by Playwright (docs/design.md §4).

``playwright install`` cannot download browsers here, so Playwright launches /usr/bin/chromium.
Without it the browser tests skip — unless LQRL_REQUIRE_BROWSER=1 (CI), where they fail.

The fixtures, for every test module in tests/browser/ (new ones included):

- ``browser``: one headless Chromium context for the whole run (a software-rendering browser
  takes most of 2 cores to start); every page a test opens with ``open_page`` is closed after
  it (``_close_pages``), so each test starts with no console tab open.
- ``served``: one ``lqrl-study serve`` on the "short" protocol (LQR+L, 2 s trials; plan:
  training, recorded global, questionnaire), and ``served_live``: one on the "live" protocol
  (trials that run until the test ends them, ``live_trial``), one of the two running at a time
  (``SERVE_KINDS``). Tests share them, so a test never relies on what an earlier one left: it
  ``register``s a participant of its own (a fresh code each call), starts that participant's
  trials with ``run_trial`` or ``live_trial`` (which first take the robot out of a safe state
  another test left) and reads only its own trials (``trials(served, code)``). A test that
  needs another protocol or command line starts its own ``Served`` in a module fixture.

Every browser test is marked ``browser`` and ``slow`` and put in the xdist group "browser":
with ``-n`` they all run on one worker, one after the other (they share the serve above, and
two software-rendered browsers at once would starve the 1 kHz loop).
"""

from __future__ import annotations

import functools
import itertools
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import pytest

CHROMIUM = "/usr/bin/chromium"
FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--no-first-run",
]
ROOT = Path(__file__).resolve().parents[2]
#: the pages' size: a laptop's window, wide enough for viser's desktop layout (the panel beside
#: the scene). Software WebGL draws every frame on the CPU, so the pixels cost: with a console
#: and a participant page open and idle, Chromium took 72 % of a core at 1280 x 800 and 35 %
#: at 1024 x 640 (measured here, 2-vCPU VM), CPU the 1 kHz loop and the other tests need
VIEWPORT = {"width": 1024, "height": 640}
#: s, the longest any one wait of these tests may take: what the page or serve is waited for
#: comes in well under a second on a quiet machine, but a GUI round trip took over 60 s with
#: the 2 shared cores at a load of 25-30 (several engineers' tests, each 1 kHz loop spinning)
PATIENCE = 180.0


def pytest_collection_modifyitems(items):
    here = Path(__file__).parent
    for item in items:
        if Path(str(item.fspath)).parent == here:
            item.add_marker(pytest.mark.browser)
            item.add_marker(pytest.mark.slow)
            item.add_marker(pytest.mark.xdist_group("browser"))
    # the tests on the "live" serve last, in the order pytest-randomly gave them (a stable sort
    # on top of its shuffle): the run then starts each shared serve once, never short, live,
    # short again (a serve's start and its pages' first load: 10-20 s on a loaded machine)
    items.sort(key=lambda item: "served_live" in getattr(item, "fixturenames", ()))


def _need_browser() -> None:
    if Path(CHROMIUM).exists():
        return
    if os.environ.get("LQRL_REQUIRE_BROWSER") == "1":
        pytest.fail(f"LQRL_REQUIRE_BROWSER=1 but {CHROMIUM} is missing (apt-get install chromium)")
    pytest.skip(f"{CHROMIUM} not installed")


@pytest.fixture(scope="session")
def browser():
    """One headless Chromium (its own profile directory) for the whole run."""
    _need_browser()
    from playwright.sync_api import sync_playwright

    profile = tempfile.mkdtemp(prefix="lqrl-chromium-")
    try:
        with sync_playwright() as pw:
            context = pw.chromium.launch_persistent_context(
                profile, executable_path=CHROMIUM, headless=True, args=FLAGS,
                viewport=VIEWPORT,
            )
            context.set_default_timeout(PATIENCE * 1000)  # every Playwright wait
            try:
                yield context
            finally:
                context.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_http(url: str, timeout: float, proc: subprocess.Popen | None = None) -> None:
    deadline = time.monotonic() + timeout
    while True:
        try:
            with urllib.request.urlopen(url, timeout=1.0) as r:
                if r.status == 200:
                    return
        except OSError:
            pass  # not answering yet: asked again below until the deadline
        if proc is not None and proc.poll() is not None:
            raise RuntimeError(f"serve exited early with code {proc.returncode}")
        if time.monotonic() > deadline:
            raise TimeoutError(f"{url} did not answer within {timeout} s")
        time.sleep(0.1)


@functools.cache
def _app_helpers():
    """tests/app/app_helpers.py, loaded once (not importable by name from here)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("app_test_helpers",
                                                  ROOT / "tests" / "app" / "app_helpers.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def short_protocol(folder: Path, **kw) -> Path:
    """tests/app/app_helpers.py's short protocol (short trials, LQR+L only)."""
    return _app_helpers().short_protocol(folder, **kw)


class Served:
    """A running ``lqrl-study serve`` subprocess and where to reach it: ``console`` is the URL
    serve printed (with its per-run token), as the experimenter opens it."""

    def __init__(self, data: Path, extra: list[str] | None = None):
        self.data = data
        self.console_port, self.participant_port = free_port(), free_port()
        self.console = None
        self.participant = f"http://127.0.0.1:{self.participant_port}"
        self.log = open(data / "serve.log", "w+b")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "app.cli.main", "serve", "--data", str(data),
             "--console-port", str(self.console_port),
             "--participant-port", str(self.participant_port), *(extra or [])],
            cwd=ROOT, stdout=self.log, stderr=subprocess.STDOUT,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        try:
            self.console = self._printed_console_url(2 * PATIENCE)  # 60-100 s at load 25
            wait_http(self.console, PATIENCE, self.proc)
            wait_http(self.participant, PATIENCE, self.proc)
        except Exception:
            self.stop()
            raise

    def _printed_console_url(self, timeout: float) -> str:
        prefix = "experimenter console: "
        deadline = time.monotonic() + timeout
        while True:
            for line in self.output().splitlines():
                if line.startswith(prefix):
                    return line.removeprefix(prefix).strip()
            if self.proc.poll() is not None:
                raise RuntimeError(f"serve exited early with code {self.proc.returncode}")
            if time.monotonic() > deadline:
                raise TimeoutError(f"serve printed no console URL within {timeout} s")
            time.sleep(0.1)

    def output(self) -> str:
        self.log.flush()
        return (self.data / "serve.log").read_text(errors="replace")

    def serving(self) -> bool:
        """Still running, with a controller (serve says when it could not restart one)."""
        return self.proc.poll() is None and "could not be started again" not in self.output()

    def stop(self, timeout: float = PATIENCE) -> int:
        """Ctrl-C, then wait; kill only if it does not stop in time. Once is enough."""
        if self.log.closed:
            return self.proc.returncode
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()
        return self.proc.returncode


#: the two protocols the shared serves run (both LQR+L, plan: training, recorded global,
#: questionnaire). "short": 2 s trials, for tests that need trials run to their end and look
#: at them afterwards. "live": trials longer than any test waits, for tests that watch or act
#: during a trial and then end it themselves (``live_trial``): on a loaded machine with
#: software WebGL one screenshot or drag can take seconds, so a trial of fixed length would
#: race the test's observation (issue 22's two failures were that race)
SERVE_KINDS = {"short": {"duration": 2.0, "ramp": 0.3}, "live": {"duration": 900.0, "ramp": 0.3}}


@pytest.fixture(scope="session")
def _serves():
    """The run's serves: at most one runs at a time (each 1 kHz twin loop takes half a core
    even idle); asking for the other kind stops the one running. Stopped at the end."""
    current: dict[str, Served] = {}
    yield current
    for s in current.values():
        s.stop()


def _serve_of(kind: str, serves: dict, tmp_path_factory) -> Served:
    """The running serve of ``kind``, started anew if there is none, it is of the other kind,
    or it no longer serves (the test that saw it stop has failed for that; the rest need not)."""
    running = serves.get(kind)
    if running is not None and running.serving():
        return running
    for old in list(serves):
        serves.pop(old).stop()  # the other kind, or what is left of a stopped one
    data = tmp_path_factory.mktemp(f"serve-{kind}")
    protocol = short_protocol(data, drop_tasks=("local", "timing"), **SERVE_KINDS[kind])
    serves[kind] = Served(data, ["--protocol", str(protocol)])
    return serves[kind]


@pytest.fixture
def served(_serves, tmp_path_factory):
    """The run's shared ``lqrl-study serve`` on the "short" protocol (2 s trials that run to
    their end, ``run_trial``); each test registers its own participant (``register``)."""
    return _serve_of("short", _serves, tmp_path_factory)


@pytest.fixture
def served_live(_serves, tmp_path_factory):
    """The run's shared serve on the "live" protocol: a trial runs until the test ends it
    (``live_trial``). Tests that take it are kept in one module and run after the others
    (``pytest_collection_modifyitems``), so the run switches serves once."""
    return _serve_of("live", _serves, tmp_path_factory)


# -- driving the pages ------------------------------------------------------------------------
def field(page, label: str):
    """The input next to a viser GUI label."""
    return page.locator(f"xpath=//label[text()='{label}']/ancestor::div"
                        "[contains(@class,'mantine-Flex-root')][1]//input")


def press(button, timeout: float = PATIENCE) -> None:
    """Click a GUI button once it is visible and enabled.

    Playwright's own wait for a "stable" element needs two animation frames with the same box,
    which a software-rendered WebGL page on a busy 2-core machine can take tens of seconds to
    produce; the panel's layout does not move (fixed-height status), so click directly.
    """
    button.wait_for(state="visible", timeout=timeout * 1000)
    assert wait_until(button.is_enabled, timeout), "the button stayed disabled"
    button.click(force=True)


_OPEN: list = []


@pytest.fixture(autouse=True)
def _close_pages():
    """Every page a test opened is closed after it, even when it fails (a console tab left
    open would make the next test's console the refused second one)."""
    yield
    while _OPEN:
        page = _OPEN.pop()
        if not page.is_closed():
            page.close()


def open_page(browser, url: str, timeout: float = PATIENCE):
    page = browser.new_page()
    _OPEN.append(page)
    page.goto(url)
    page.locator("canvas").first.wait_for(timeout=timeout * 1000)
    return page


_CODES = itertools.count(1)


def register(console, code: str | None = None, choices: dict[str, str] | None = None) -> str:
    """Register a participant from the console and wait until it is theirs; returns the code.
    Without ``code`` a fresh one (the shared ``served`` keeps every earlier test's
    participants: a code is registered once). ``choices``: a demographic field's label -> the
    option to pick in its dropdown (the others are left unasked)."""
    code = code or f"B{os.getpid()}x{next(_CODES)}"
    field(console, "New code").fill(code)
    for label, option in (choices or {}).items():
        box = console.get_by_role("combobox", name=label, exact=True)
        box.click()
        console.get_by_role("option", name=option, exact=True).click()
        assert wait_until(lambda box=box, option=option: box.input_value() == option,
                          PATIENCE), f"{label}: {option!r} was not chosen"
    press(console.get_by_role("button", name="Register new participant"))
    console.get_by_text(f"Participant: {code}").wait_for()
    return code


def shot(page, clip: dict | None = None, of=None) -> bytes:
    """A PNG of what ``page`` shows now (only ``clip``, a box in page pixels, or the box of the
    locator ``of``), by Chromium's own capture (DevTools ``Page.captureScreenshot``).

    Playwright's ``screenshot()`` gives the same pixels, but its first call on a page waits
    8-11 s on a software-rendered WebGL page (measured here: 0.4 s for this capture), longer
    than a short trial; a test could miss what it looks for."""
    import base64

    if of is not None:
        clip = of.bounding_box()
    params = {"format": "png"}
    if clip is not None:
        params["clip"] = {"x": clip["x"], "y": clip["y"], "width": clip["width"],
                          "height": clip["height"], "scale": 1}
    session = page.context.new_cdp_session(page)
    try:
        return base64.b64decode(session.send("Page.captureScreenshot", params)["data"])
    finally:
        session.detach()


def green_pixels(png: bytes) -> int:
    """How many pixels have the correct trajectory's green (drawn only during a trial)."""
    import io

    import numpy as np
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(((g > 130) & (r < 80) & (b < 120) & (g - r > 80)).sum())


def blue_centroid(png: bytes):
    """Centre (x, y) of the robot marker's blue pixels in a screenshot, or None."""
    import io

    import numpy as np
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    mask = (b > 150) & (r < 90) & (g < 140) & (b - r > 100)
    if mask.sum() < 20:
        return None
    ys, xs = np.nonzero(mask)
    return float(xs.mean()), float(ys.mean())


def wait_until(predicate, timeout: float, interval: float = 0.1) -> bool:
    """Whether ``predicate()`` became true within ``timeout`` s (app_helpers.wait_for)."""
    return _app_helpers().wait_for(predicate, timeout, interval)


def scene_point(page, x: float, y: float) -> tuple[float, float]:
    """Screen pixel of a point of the display's FE-RU plane (scene units), from the camera the
    display sets (app.participant.display: top-down, looking at (0, -0.08), 1.9 away, 50° field of
    view)."""
    import math

    box = page.locator("canvas").first.bounding_box()
    f = (box["height"] / 2) / math.tan(math.radians(25.0))
    return (box["x"] + box["width"] / 2 + f * x / 1.9,
            box["y"] + box["height"] / 2 - f * (y + 0.08) / 1.9)


def trials(served, code: str | None = None):
    """The stored trials in the order they started, of participant ``code`` only if given."""
    from study.store import Store

    with Store(served.data / "lqrl-study.sqlite") as store:
        rows = store.trials().sort_values("trial_id")
    if code is not None:
        rows = rows[rows["participant"] == code]
    return rows.reset_index(drop=True)


def trial_running(served) -> bool:
    """Whether the newest stored trial is still running (stored "incomplete")."""
    rows = trials(served)
    return len(rows) > 0 and rows["status"].iloc[-1] == "incomplete"


def make_ready(console) -> None:
    """Leave the robot's safe state if it is in it (an earlier test's e-stop or closed console,
    or a loaded 2-core machine stalling the loop past the supervisor's limit): re-enable, or
    restart the twin if that is refused. The console's live status decides (the Re-enable
    button is enabled exactly while the robot is safe)."""
    reenable = console.get_by_role("button", name="Re-enable the robot")
    restart = console.get_by_role("button", name="Restart the simulated robot")
    console.get_by_text("Loop:").first.wait_for()  # the live status has arrived
    # the status line and the buttons come in the same refresh: wait until they agree
    safe = console.get_by_text(re.compile("ROBOT IN SAFE STATE|FAULT — robot stopped"))
    assert wait_until(lambda: reenable.is_enabled() == (safe.count() > 0), PATIENCE), \
        "the console's buttons disagree with its status line"
    if not reenable.is_enabled():
        return
    reenable.click(force=True)
    # the loop answers within a tick: the robot leaves its safe state, or the status line says
    # why it cannot (a twin left in its safe state is soon pulled beyond its soft limits by
    # gravity); waiting out a refusal cost the next test 30 s
    refused = console.get_by_text("cannot re-enable")
    wait_until(lambda: not reenable.is_enabled() or refused.count() > 0, PATIENCE / 6)
    if not reenable.is_enabled():
        return
    for _ in range(3):  # a fresh twin can stall again while the machine is this busy
        press(restart)
        if wait_until(lambda: not reenable.is_enabled(), PATIENCE / 3):
            return
    raise AssertionError("the robot stays in its safe state")


def start_trial(console, served, start_label) -> None:
    """Take the robot out of a safe state, start the next trial and wait until it is stored."""
    before = len(trials(served))
    start = console.get_by_role("button", name=start_label)
    for _ in range(3):  # a click on a page still settling in software WebGL can be lost (once
        # in ~20 runs: no trial after 180 s); a second start while one runs is refused
        make_ready(console)  # each time: a stall may trip the supervisor, which refuses starts
        press(start)
        if wait_until(lambda: len(trials(served)) > before, PATIENCE / 3, 0.3):
            return
    said = console.locator("body").inner_text()[-600:]
    raise AssertionError(f"the trial did not start; the console's page ends with: {said!r}")


def live_trial(console, served, start_label: str, watch, attempts: int = 4):
    """On the "live" serve: start the next trial, call ``watch()`` while it runs — it returns
    True once it has seen what the test is about, False if the trial stopped first — then end
    the trial from the console ("Abort trial"), as the experimenter would. A trial the
    supervisor ended first (a loop stall under load) is run again. Returns the stored row."""
    abort = console.get_by_role("button", name="Abort trial")
    for _ in range(attempts):
        start_trial(console, served, start_label)
        seen = watch()
        if seen and trial_running(served):
            press(abort)
        assert wait_until(lambda: not trial_running(served), PATIENCE, 0.3), \
            "the trial did not end"
        if seen:
            return trials(served).iloc[-1]
    raise AssertionError(f"nothing seen in {attempts} trials")


def run_trial(console, served, start_label: str, attempts: int = 4):
    """On the "short" serve: start the next trial and wait for it to end; a trial the
    supervisor aborted (a loop stall under load) is redone. Returns the stored trial row of
    the complete attempt."""
    for _ in range(attempts):
        start_trial(console, served, start_label)
        assert wait_until(lambda: not trial_running(served), PATIENCE, 0.3), "the trial did not end"
        last = trials(served).iloc[-1]
        if last["status"] == "complete":
            return last
    raise AssertionError(f"no complete trial in {attempts} attempts")
