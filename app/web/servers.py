"""Binding the two viser servers safely (docs/design.md §3: explicit host, checked port, no tunnel,
access checked).

viser binds 0.0.0.0 unless told otherwise, silently moves to the next port when one is taken
(and hangs when the host cannot be bound at all), lets any client request a public share
tunnel, and lets any page connect. ``bind`` checks the address first, fails with one line if it
is not free, starts the server under its access policy (app.web.access), verifies the port viser
actually took and removes the tunnel.

It also makes GUI updates from this app's own threads safe (``LoopEvent``) and watches that
what is queued for a page reaches it (``SendWatch``). viser 1.1.1's message buffer, on every
message queued from any thread, sets its ``asyncio.Event`` directly and then once more through
``loop.call_soon_threadsafe``. An ``asyncio.Event`` is not thread-safe: when the direct ``set``
runs in the instant between the sender's ``Event.wait()`` finding the flag clear and adding its
waiter, the flag is set with nobody woken, the threadsafe ``set`` is then a no-op, and that
page's sender sleeps forever while messages pile up — the console froze silently (issue 23:
6,167 messages queued, 4,225 sent, the event set while the sender waited). What this takes of
viser's internals (its buffers, their events and cursors, its connections) goes through
``app.web.viser_adapter``.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import io
import socket
import time
from collections.abc import Callable

import viser

from app.web import viser_adapter
from app.web.access import Access, serving
from lqrl.errors import InputError


def check_free(host: str, port: int, flag: str) -> None:
    """InputError unless (host, port) can be bound now (the same options as viser's server)."""
    if not 1 <= port <= 65535:
        raise InputError(f"{flag} must be a port number 1..65535, got {port}")
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror:
        raise InputError(f"cannot use host {host!r}: not an address of this machine") from None
    family, _, _, _, address = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(address)
        except PermissionError:
            raise InputError(f"not allowed to listen on {host}:{port}; choose a port above "
                             f"1023 with {flag}") from None
        except OSError as exc:
            if exc.errno == 98 or "in use" in str(exc).lower():
                raise InputError(f"port {port} on {host} is already in use (another lqrl-study "
                                 f"serve?); stop it or choose another port with {flag}") from None
            raise InputError(f"cannot listen on {host}:{port} ({exc.strerror}); check "
                             f"{flag} and the host") from None


def lock_share_tunnel(server: viser.ViserServer) -> None:
    """Hide the share button and refuse share-tunnel requests from any client.

    Hiding the button is not enough: any client can send the request message, so its handler
    is removed and ``request_share_url`` made a no-op.
    """
    viser_adapter.drop_handlers(server, "ShareUrlRequest", "ShareUrlDisconnect")
    server.request_share_url = lambda *a, **k: None  # type: ignore[method-assign]


class LoopEvent(asyncio.Event):
    """An ``asyncio.Event`` whose ``set()`` may be called from any thread: from outside its
    loop's thread it is handed to the loop (``call_soon_threadsafe``), never run there, so a
    waiter is never missed. (A loop already closed has nobody left to wake.)"""

    def __init__(self, loop: asyncio.AbstractEventLoop):
        super().__init__()
        self._owner = loop

    def set(self) -> None:
        try:
            running = asyncio.get_running_loop()
        except RuntimeError:
            running = None
        if running is self._owner:
            super().set()
            return
        with contextlib.suppress(RuntimeError):
            self._owner.call_soon_threadsafe(functools.partial(asyncio.Event.set, self))


def make_thread_safe(server: viser.ViserServer) -> None:
    """Every message buffer of ``server`` (its broadcast buffer now, each page's as it connects)
    gets a ``LoopEvent``: GUI and scene updates may then come from any of the app's threads."""
    viser_adapter.use_event_class(server, LoopEvent)


#: what is queued for a page and not taken for this long is late: the page shows stale state
STALE_S = 2.0
#: a page that takes nothing this long after its sender was woken is disconnected (its page
#: reconnects by itself and gets the current state)
DROP_S = 10.0


class SendWatch:
    """Watches, on the server's own loop, that what is queued for each page is sent.

    Twice a second, for each connected page and each of its two buffers (its own and the
    broadcast), the messages queued but not taken by its sender: when some have waited
    ``STALE_S``, one line in the log and the sender is woken (the lost wake-up above leaves it
    asleep with its event set: cleared and set again, on the loop, it runs); when the page has
    still taken nothing ``DROP_S`` later, one line and its websocket is closed, so its page
    reconnects. ``late`` counts the pages found late, ``dropped`` those closed.
    """

    PERIOD_S = 0.5

    def __init__(self, server: viser.ViserServer, label: str, log: Callable[[str], None]):
        self._server = server
        self._loop = viser_adapter.event_loop(server)
        self.label = label
        self.log = log
        self.late = self.dropped = 0
        self._since: dict[tuple[int, str], tuple[int, float]] = {}  # (client, buffer): cursor, t
        self._woken: dict[tuple[int, str], float] = {}
        self._handle = None
        self._stopped = False
        self._loop.call_soon_threadsafe(self._schedule)

    def stop(self) -> None:
        self._stopped = True
        with contextlib.suppress(RuntimeError):
            self._loop.call_soon_threadsafe(self._cancel)

    def _cancel(self) -> None:
        if self._handle is not None:
            self._handle.cancel()

    def _schedule(self) -> None:
        if not self._stopped:
            self._handle = self._loop.call_later(self.PERIOD_S, self._check)

    def _check(self) -> None:
        now = time.monotonic()
        seen = set()
        for client_id, kind, buffer in viser_adapter.page_buffers(self._server):
            key = (client_id, kind)
            cursor = viser_adapter.taken(buffer, client_id)
            if cursor is None:
                continue
            seen.add(key)
            last = viser_adapter.queued(buffer)
            pending = last > cursor
            last_cursor, since = self._since.get(key, (cursor, now))
            if cursor != last_cursor or not pending:
                since = now
                if key in self._woken:
                    del self._woken[key]
                    self.log(f"{self.label}: page {client_id} is receiving again")
            self._since[key] = (cursor, since)
            if not pending or now - since < STALE_S:
                continue
            if key not in self._woken:
                self._woken[key] = now
                self.late += 1
                self.log(f"{self.label}: page {client_id} got nothing for {now - since:.1f} s "
                         f"with {last - cursor} updates waiting; waking its sender")
                viser_adapter.wake_sender(buffer)
            elif now - self._woken[key] > DROP_S:
                del self._woken[key]
                self.dropped += 1
                self.log(f"{self.label}: page {client_id} still takes nothing; closing its "
                         "connection (the page reconnects and gets the current state)")
                viser_adapter.close_page(self._server, client_id)
        for key in set(self._since) - seen:
            self._since.pop(key, None)
            self._woken.pop(key, None)
        self._schedule()


def bind(host: str, port: int, flag: str, *, label: str, access: Access) -> viser.ViserServer:
    """A viser server on exactly (host, port) that only ``access`` lets in, share tunnel off;
    InputError if not possible."""
    check_free(host, port, flag)
    # redirected: viser's own banner (serve prints its own addresses)
    with contextlib.redirect_stdout(io.StringIO()), serving(access):
        server = viser.ViserServer(host=host, port=port, label=label, verbose=False)
    access.guard_handlers(server)
    if server.get_port() != port:  # taken between the check and the bind: viser moved
        server.stop()
        raise InputError(f"port {port} on {host} was taken while starting; choose another "
                         f"port with {flag}")
    lock_share_tunnel(server)
    make_thread_safe(server)
    server.send_watch = SendWatch(server, access.label, access.log)  # type: ignore[attr-defined]
    server.gui.configure_theme(show_share_button=False, show_logo=False, control_width="large")
    server.gui.main_panel.dock_right()
    # the pages draw flat plots (lines, dots, labels seen from above): lit by an ambient light
    # and a key light on the camera's side, with no shadows and no image-based lighting (the
    # dots show their legend's flat colours). viser's default HDRI
    # environment map is prefiltered on the page's GPU after each load; in a software-rendered
    # browser (a lab PC without a GPU, CI) that blocked the page's main thread for ~7.5 s, every
    # click and update waiting behind it (measured: 0.01 s page round trips without it)
    server.scene.configure_environment_map(hdri=None)
    server.scene.configure_default_lights(enabled=False)
    server.scene.add_light_ambient("/lights/ambient", intensity=1.2)
    server.scene.add_light_directional("/lights/key", intensity=2.0, position=(0.0, 0.0, 3.0))
    return server
