"""Every use of viser's internals — and of websockets', which this app reaches only inside
viser's server — in one place; the rest of the app calls the small functions here.

viser has no public API for what the app needs: an Origin and token check before its server
answers, dropping a page's junk before viser decodes it, a handler's error as one log line,
no share tunnel, GUI updates from any thread (issue 23: its buffer's ``asyncio.Event`` set
from another thread loses wake-ups), watching that what is queued for a page is sent, a
script and a style on one page. Tested with viser 1.1.1 and websockets 16.1.1
(pyproject.toml: ``viser>=1.1,<1.2``, ``websockets>=16.1,<17``); each internal below has a
contract test (tests/app/test_viser_adapter_contract.py) that names this module when an
upgrade changes it.

What it relies on, and what breaks if that changes:

- ``viser._messages`` (a private module): the message classes by name (``message_types``),
  ``Message._subclass_from_type_string()`` (a type name → its class: ``message_class``),
  each message a dataclass whose init fields are what the client sends (``message_fields``),
  ``RunJavascriptMessage(source=...)``. Changed: the page's messages are no longer checked
  (access refuses to start: a name is missing), or the console's script does not run (no
  Escape key for the e-stop, no stale-page bar).
- a GUI handle's ``_impl.uuid`` (a str, the id of its element on the page;
  ``element_id``). Changed: the e-stop is neither large nor pressed by Escape.
- ``ClientHandle._websock_connection.queue_message`` (``run_javascript``) and
  ``.get_message_buffer().sanctioned_dead_writes()`` (``writes_after_leaving``). Changed:
  a console tab closed during a status update prints viser's warning in serve's terminal.
- ``ViserServer._websock_server`` (the ``WebsockServer``): its ``_background_event_loop``
  (``event_loop``), ``_broadcast_buffer``, ``_client_state_from_id`` (client id → state with
  its ``message_buffer``), ``_live_connections`` (client id → websockets connection),
  ``_handle_incoming_message`` (an async method, on the server and on each client
  connection), ``unregister_handler`` and ``on_client_connect`` (called on the server's
  loop with the ``WebsockClientConnection``, whose ``_state.message_buffer`` exists before
  its senders start). Changed: no thread safety (the console can freeze again), no send
  watch, handler errors as tracebacks, or the share tunnel back.
- ``AsyncMessageBuffer``'s ``message_event`` (an ``asyncio.Event`` its sender waits on,
  replaceable), ``event_loop``, ``message_counter`` (the next message's id),
  ``generator_cursors`` (client id → the last id that page's sender took) and ``done``.
- websockets: viser builds its server with ``websockets.asyncio.server.serve(...,
  process_request=...)``, looked up at call time, inside ``ViserServer()``
  (``process_request_hook`` swaps it meanwhile); viser's consumer reads each message with
  ``connection.recv()`` (``drop_incoming`` replaces it on the connection). Changed: access
  refuses to start ("the access check was not installed"), or junk reaches viser's decoder.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import functools
import threading
import typing
from collections.abc import Awaitable, Callable, Iterator

import viser
from viser import _messages

Handler = Callable[[int, object], Awaitable[None]]


# -- messages ------------------------------------------------------------------------------------
def message_types(*names: str) -> frozenset[type]:
    """viser's message classes of these names (AttributeError if one is gone)."""
    return frozenset(getattr(_messages, name) for name in names)


def message_class(name: str) -> type | None:
    """The message class viser decodes a message of type ``name`` into (None: none)."""
    return _messages.Message._subclass_from_type_string().get(name)


@functools.cache
def message_fields(cls: type) -> dict[str, tuple[object, bool]]:
    """{field: (type, required)} of the fields a client may send in a message of ``cls``."""
    hints = typing.get_type_hints(cls)
    return {f.name: (hints[f.name], f.default is dataclasses.MISSING
                     and f.default_factory is dataclasses.MISSING)
            for f in dataclasses.fields(cls) if f.init}


# -- one page ------------------------------------------------------------------------------------
def element_id(handle) -> str:
    """The id of a GUI handle's element on the page (for a style or a script)."""
    return handle._impl.uuid


def run_javascript(client: viser.ClientHandle, source: str) -> None:
    """Run ``source`` once on this client's page."""
    client._websock_connection.queue_message(_messages.RunJavascriptMessage(source=source))


def writes_after_leaving(client: viser.ClientHandle):
    """A scope for updates to ``client``'s controls that may come just after its page left (a
    periodic update racing the tab's close): viser drops them, as it drops any write to a
    closed page, without warning of a write to a closed connection (which is no fault here)."""
    return client._websock_connection.get_message_buffer().sanctioned_dead_writes()


# -- the server's handlers -----------------------------------------------------------------------
def drop_handlers(server: viser.ViserServer, *names: str) -> None:
    """Remove the server's handlers of these message types (already gone: nothing)."""
    ws = server._websock_server
    for cls in message_types(*names):
        with contextlib.suppress(AssertionError, KeyError, ValueError):
            ws.unregister_handler(cls)


def wrap_message_handlers(server: viser.ViserServer,
                          wrap: Callable[[Handler], Handler]) -> None:
    """Every message a page sends is handled through ``wrap(handler)``: the server's own
    handler and each client connection's, as it connects."""
    ws = server._websock_server
    ws._handle_incoming_message = wrap(ws._handle_incoming_message)

    def on_connect(connection) -> None:
        connection._handle_incoming_message = wrap(connection._handle_incoming_message)

    ws.on_client_connect(on_connect)


# -- the websocket server, before viser answers ------------------------------------------------
_HOOKING = threading.Lock()


@contextlib.contextmanager
def process_request_hook(wrap: Callable[[object], object]):
    """While a viser server starts inside this block, its websockets server takes
    ``wrap(viser's own process_request)`` as its ``process_request`` (viser builds that server
    inside its own thread and offers no parameter for it). One block at a time."""
    import websockets.asyncio.server as ws_server

    with _HOOKING:
        original = ws_server.serve

        def serve(*args, process_request=None, **kwargs):
            return original(*args, process_request=wrap(process_request), **kwargs)

        ws_server.serve = serve
        try:
            yield
        finally:
            ws_server.serve = original


def drop_incoming(connection, drop: Callable[[object], bool]) -> None:
    """A message the page sends on this websockets connection is never seen by viser when
    ``drop(raw)`` is true (``raw``: the frame, bytes or str)."""
    receive = connection.recv

    async def recv(*args, **kwargs):
        while True:
            raw = await receive(*args, **kwargs)
            if not drop(raw):
                return raw

    connection.recv = recv


# -- message buffers and their senders -----------------------------------------------------------
def event_loop(server: viser.ViserServer) -> asyncio.AbstractEventLoop:
    """The loop viser's websocket server runs on (its own thread)."""
    return server._websock_server._background_event_loop


def use_event_class(server: viser.ViserServer, cls: type[asyncio.Event]) -> None:
    """Every message buffer of ``server`` (its broadcast buffer now, each page's as it
    connects, before its sender starts) waits on ``cls(its loop)`` instead of viser's plain
    ``asyncio.Event``. Swapped on the loop's thread: a sender waiting on the old event is
    woken and waits on the new one."""
    ws = server._websock_server

    def swap(buffer) -> None:
        old = buffer.message_event
        if isinstance(old, cls):
            return
        new = cls(buffer.event_loop)
        if old.is_set():
            new.set()
        buffer.message_event = new
        old.set()

    async def broadcast() -> None:
        swap(ws._broadcast_buffer)

    asyncio.run_coroutine_threadsafe(broadcast(), ws._background_event_loop).result(timeout=30)
    ws.on_client_connect(lambda connection: swap(connection._state.message_buffer))


def page_buffers(server: viser.ViserServer) -> Iterator[tuple[int, str, object]]:
    """(client id, "own" or "broadcast", buffer) for each connected page's two buffers. On
    the server's loop."""
    ws = server._websock_server
    broadcast = ws._broadcast_buffer
    for client_id, state in list(ws._client_state_from_id.items()):
        yield client_id, "own", state.message_buffer
        yield client_id, "broadcast", broadcast


def taken(buffer, client_id: int) -> int | None:
    """The id of the last message of ``buffer`` the page's sender took (None: it is not
    sending, or the buffer is done)."""
    if buffer.done:
        return None
    return buffer.generator_cursors.get(client_id)


def queued(buffer) -> int:
    """The id of the last message queued in ``buffer``."""
    return buffer.message_counter - 1


def wake_sender(buffer) -> None:
    """Clear and set the event the buffer's senders wait on. On the server's loop."""
    event = buffer.message_event
    event.clear()
    event.set()


def close_page(server: viser.ViserServer, client_id: int) -> None:
    """Close this page's websocket (it reconnects by itself). On the server's loop."""
    ws = server._websock_server
    connection = ws._live_connections.get(client_id)
    if connection is not None:
        ws._background_event_loop.create_task(connection.close())
