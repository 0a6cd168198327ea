"""Real-browser test infrastructure: Debian's Chromium driven by Playwright (DESIGN.md §4).

``playwright install`` cannot download browsers here, so Playwright launches /usr/bin/chromium.
Without it the browser tests skip — unless LQRL_REQUIRE_BROWSER=1 (CI), where they fail.
One browser per test module (a software-rendering browser takes most of 2 cores).
"""

from __future__ import annotations

import os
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


def pytest_collection_modifyitems(items):
    here = Path(__file__).parent
    for item in items:
        if Path(str(item.fspath)).parent == here:
            item.add_marker(pytest.mark.browser)


def _need_browser() -> None:
    if Path(CHROMIUM).exists():
        return
    if os.environ.get("LQRL_REQUIRE_BROWSER") == "1":
        pytest.fail(f"LQRL_REQUIRE_BROWSER=1 but {CHROMIUM} is missing (apt-get install chromium)")
    pytest.skip(f"{CHROMIUM} not installed")


@pytest.fixture(scope="module")
def browser():
    """A fresh headless Chromium (its own profile directory) for one test module."""
    _need_browser()
    from playwright.sync_api import sync_playwright

    profile = tempfile.mkdtemp(prefix="lqrl-chromium-")
    try:
        with sync_playwright() as pw:
            context = pw.chromium.launch_persistent_context(
                profile, executable_path=CHROMIUM, headless=True, args=FLAGS,
                viewport={"width": 1100, "height": 760},
            )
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
            pass
        if proc is not None and proc.poll() is not None:
            raise RuntimeError(f"serve exited early with code {proc.returncode}")
        if time.monotonic() > deadline:
            raise TimeoutError(f"{url} did not answer within {timeout} s")
        time.sleep(0.1)


class Served:
    """A running ``lqrl-study serve`` subprocess and where to reach it."""

    def __init__(self, data: Path, extra: list[str] | None = None):
        self.data = data
        self.console_port, self.participant_port = free_port(), free_port()
        self.console = f"http://127.0.0.1:{self.console_port}"
        self.participant = f"http://127.0.0.1:{self.participant_port}"
        self.log = open(data / "serve.log", "w+b")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "app.cli", "serve", "--data", str(data),
             "--console-port", str(self.console_port),
             "--participant-port", str(self.participant_port), *(extra or [])],
            cwd=ROOT, stdout=self.log, stderr=subprocess.STDOUT,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        try:
            wait_http(self.console, 60.0, self.proc)
            wait_http(self.participant, 10.0, self.proc)
        except Exception:
            self.stop()
            raise

    def output(self) -> str:
        self.log.flush()
        return (self.data / "serve.log").read_text(errors="replace")

    def stop(self, timeout: float = 15.0) -> int:
        """Ctrl-C, then wait; kill only if it does not stop in time."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()
        return self.proc.returncode


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """``lqrl-study serve`` on free ports with a fresh data folder; stopped afterwards."""
    s = Served(tmp_path_factory.mktemp("serve"))
    try:
        yield s
    finally:
        s.stop()
