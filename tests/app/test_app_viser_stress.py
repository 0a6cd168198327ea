"""GUI updates from the app's own threads reach the page (issue 23, item 1: the console froze).

viser 1.1.1 sets its message buffer's ``asyncio.Event`` from whatever thread queues a message
(app.web.servers explains the lost wake-up). The first test makes that thread queue its update in
the exact instant the page's sender goes to sleep — today's viser then never sends it; the
second is the stress test: threads updating a console's handles at the console's and the
display's rates while real websocket clients read everything, on a server bound as serve binds
it, for up to ``STRESS_S`` seconds. Both go through ``app.web.servers.bind``.

The suite stresses for 10 s (the first test catches the lost wake-up on every run, by
construction); for the long stress, minutes on a loaded machine, set ``LQRL_STRESS_S``:
``LQRL_STRESS_S=300 python -m pytest tests/app/test_app_viser_stress.py``.
"""

from __future__ import annotations

import os
import random
import sys
import threading
import time

import pytest
from app_helpers import PATIENCE, become_client, decode, free_port, raw_page

from app.web.access import console_access
from app.web.servers import STALE_S, bind

STRESS_S = float(os.environ.get("LQRL_STRESS_S", "10"))
#: an update not on the page this long after it was queued is lost (the lost wake-up is
#: forever); the app's own watchdog notices at STALE_S, which the stress test also checks
LOST_S = 8.0


class Page:
    """A page's websocket to the console server, read in a thread: the newest ``content``
    each GUI element got, and when."""

    def __init__(self, port: int, token: str):
        self.ws = raw_page(port, origin=None, query=f"?token={token}")
        become_client(self.ws)
        self.content: dict[str, str] = {}
        self.at: dict[str, float] = {}
        self.frames = 0
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        try:
            while not self._stop.is_set():
                try:
                    frame = self.ws.recv(timeout=0.5)
                except TimeoutError:
                    continue
                self.frames += 1
                now = time.monotonic()
                for m in decode(frame):
                    content = m.get("updates", {}).get("content") if m.get(
                        "type") == "GuiUpdateMessage" else m.get("props", {}).get("content")
                    uuid = m.get("uuid") or m.get("props", {}).get("uuid")
                    if uuid is not None and content is not None:
                        self.content[uuid], self.at[uuid] = content, now
        except BaseException as exc:  # noqa: BLE001 - reported by the test that reads it
            if not self._stop.is_set():
                self.error = exc

    def wait_for(self, uuid: str, content: str, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.content.get(uuid) == content:
                return True
            time.sleep(0.02)
        return self.content.get(uuid) == content

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.ws.close()


@pytest.fixture
def console_server():
    """A server bound as serve binds the console (its access policy, the token), and the
    GUI handles made for each page that connects (client id → handles)."""
    port = free_port()
    lines: list[str] = []
    access = console_access(port, "t0ken", lines.append)
    server = bind("127.0.0.1", port, "--console-port", label="test console", access=access)
    handles: dict[int, list] = {}
    made = threading.Condition()

    def connect(client):
        hs = [client.gui.add_html(f"{client.client_id}/{k}: 0") for k in range(4)]
        with made:
            handles[client.client_id] = hs
            made.notify_all()

    server.on_client_connect(connect)
    server.test_handles, server.test_made, server.test_lines = handles, made, lines
    server.test_port = port
    try:
        yield server
    finally:
        server.stop()


def _pages(server, n: int) -> list[Page]:
    pages = [Page(server.test_port, "t0ken") for _ in range(n)]
    with server.test_made:
        assert server.test_made.wait_for(lambda: len(server.test_handles) >= n, timeout=60)
    return pages


def test_an_update_from_a_thread_as_the_pages_sender_goes_to_sleep_is_sent(console_server):
    server = console_server
    (page,) = _pages(server, 1)
    try:
        ((client_id, handles),) = server.test_handles.items()
        html = handles[0]
        assert page.wait_for(html._impl.uuid, f"{client_id}/0: 0", PATIENCE)
        buffer = server._websock_server._client_state_from_id[client_id].message_buffer
        loop = buffer.event_loop
        original = loop.create_future
        fired = threading.Event()

        def create_future():
            # asyncio.Event.wait() calls this after it found the flag clear and before it adds
            # its waiter: a thread queues an update right then, as a busy machine can make it
            caller = sys._getframe(1)
            if (not fired.is_set() and caller.f_code.co_name == "wait"
                    and caller.f_locals.get("self") is buffer.message_event):
                fired.set()
                pusher = threading.Thread(target=setattr, args=(html, "content", "after"))
                pusher.start()
                pusher.join(10)
            return original()

        loop.create_future = create_future
        # wake the sender (it may have gone to sleep before the patch, with nothing more to
        # send): it sends this, then goes to sleep again — through the patched path
        html.content = "poke"
        assert fired.wait(30), "the page's sender never went to sleep"
        assert page.wait_for(html._impl.uuid, "after", PATIENCE), \
            "an update queued as the sender went to sleep was never sent"
        assert server.send_watch.late == 0, \
            f"the update was sent only once the watchdog woke the sender: {server.test_lines}"
    finally:
        page.close()


@pytest.mark.slow
def test_threads_updating_the_console_at_its_rates_never_leave_a_page_stale(console_server):
    """Several threads update each page's handles — at the display's 60 Hz and the console's
    8 Hz, with jitter, so that updates also land as the senders go to sleep — while real
    clients read; the interpreter switches threads as often as it can (a loaded machine). Every
    update reaches its page within LOST_S, and the app's watchdog never had to wake a sender."""
    server = console_server
    pages = _pages(server, 8)
    before = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    stop = threading.Event()
    pushed: dict[str, tuple[str, float]] = {}  # uuid → newest content and when
    lock = threading.Lock()

    def push(handle, low: float, high: float) -> None:
        n = 0
        while not stop.is_set():
            n += 1
            text = f"{handle._impl.uuid}: {n}"
            with lock:
                pushed[handle._impl.uuid] = (text, time.monotonic())
            handle.content = text
            stop.wait(random.uniform(low, high))

    # the display's 60 Hz, two of viser's 1/60 s send windows (when an idle sender goes to
    # sleep: updates at this rate keep landing then), the console's 8 Hz, and slower
    rates = [(1 / 70, 1 / 50), (0.033, 0.036), (0.11, 0.14), (0.3, 0.6)]
    threads = [threading.Thread(target=push, args=(h, *rates[k]), daemon=True)
               for hs in server.test_handles.values() for k, h in enumerate(hs)]
    where = {h._impl.uuid: page for page, hs in zip(pages, server.test_handles.values(),
                                                   strict=True) for h in hs}
    for t in threads:
        t.start()
    stale = None
    try:
        t_end = time.monotonic() + STRESS_S
        while time.monotonic() < t_end and stale is None:
            time.sleep(0.25)
            now = time.monotonic()
            with lock:
                newest = dict(pushed)
            for uuid, (text, at) in newest.items():
                page = where[uuid]
                assert page.error is None, f"a page's websocket failed: {page.error!r}"
                if now - at > LOST_S and page.content.get(uuid) != text:
                    stale = (f"{uuid}: {text!r} queued {now - at:.1f} s ago, the page has "
                             f"{page.content.get(uuid)!r}")
    finally:
        stop.set()
        sys.setswitchinterval(before)
        for t in threads:
            t.join(5)
        for page in pages:
            page.close()
    assert stale is None, stale
    assert server.send_watch.late == 0, server.test_lines
    assert STALE_S < LOST_S


def test_a_page_whose_sender_is_stuck_is_reported_and_gets_its_updates(console_server):
    """Whatever leaves a sender asleep with messages waiting (here: its event put in the state
    the lost wake-up leaves, flag set and the waiter not woken), the watchdog says so in one
    log line within a few seconds and the page then gets what was queued."""
    import asyncio

    server = console_server
    (page,) = _pages(server, 1)
    try:
        ((client_id, handles),) = server.test_handles.items()
        html = handles[0]
        assert page.wait_for(html._impl.uuid, f"{client_id}/0: 0", PATIENCE)
        buffer = server._websock_server._client_state_from_id[client_id].message_buffer

        async def jam() -> bool:
            event = buffer.message_event
            if not event._waiters:  # the sender is not asleep yet
                return False
            event._value = True  # set, nobody woken
            return True

        deadline = time.monotonic() + 30
        while not asyncio.run_coroutine_threadsafe(jam(), buffer.event_loop).result(10):
            assert time.monotonic() < deadline, "the page's sender never went to sleep"
            time.sleep(0.01)
        html.content = "after the jam"
        assert page.wait_for(html._impl.uuid, "after the jam", STALE_S + 10)
        assert server.send_watch.late == 1
        assert any(f"page {client_id} got nothing for" in line and "waking its sender" in line
                   for line in server.test_lines), server.test_lines
    finally:
        page.close()
