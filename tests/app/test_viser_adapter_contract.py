"""The contract of app/web/viser_adapter.py: each internal of viser (and of websockets inside
viser's server) that it relies on, checked on the installed versions with a real server and
a raw page. A failure names the adapter: an upgrade changed what it relies on."""

import asyncio
import contextlib
import inspect
import io
import threading
import warnings

import msgspec
import pytest
import viser
import websockets
from app_helpers import CAMERA, PATIENCE, become_client, decode, free_port, raw_page, send, wait_for
from websockets.exceptions import ConnectionClosed

from app.web import viser_adapter
from app.web.access import CLIENT_MESSAGES, PARTICIPANT_MESSAGES


def relied(condition, what: str) -> None:
    assert condition, (f"app/web/viser_adapter.py relies on {what}; viser {viser.__version__} / "
                       f"websockets {websockets.__version__} changed it: update the adapter "
                       "(and its docstring, and pyproject.toml's range)")


class Served:
    """A viser server started under the adapter's hooks, recording what they see."""

    def __init__(self, drop=lambda raw: False):
        self.port = free_port()
        self.hooked: list = []  # viser's own process_request, as the hook got it
        self.upgrades = 0
        self.handled: list[str] = []  # message types through the wrapped handlers
        self.lock = threading.Lock()

        def wrap(inner):
            self.hooked.append(inner)

            def process_request(connection, request):
                if request.headers.get("Upgrade", "").lower() == "websocket":
                    self.upgrades += 1
                    viser_adapter.drop_incoming(connection, drop)
                    return None
                return inner(connection, request) if inner is not None else None

            return process_request

        with contextlib.redirect_stdout(io.StringIO()), viser_adapter.process_request_hook(wrap):
            self.server = viser.ViserServer(host="127.0.0.1", port=self.port, verbose=False)

        def record(handler):
            async def recorded(client_id, message):
                with self.lock:
                    self.handled.append(type(message).__name__)
                await handler(client_id, message)
            return recorded

        viser_adapter.wrap_message_handlers(self.server, record)
        self.clients: list = []
        self.server.on_client_connect(self.clients.append)
        self.loop = viser_adapter.event_loop(self.server)
        self.stopped = False

    def stop(self) -> None:
        if not self.stopped:
            self.stopped = True
            self.server.stop()

    def on_loop(self, fn):
        async def run():
            return fn()
        return asyncio.run_coroutine_threadsafe(run(), self.loop).result(timeout=30)

    def page(self):
        ws = raw_page(self.port, origin=None)
        become_client(ws)
        relied(wait_for(lambda: len(self.clients) == 1, PATIENCE),
               "server.on_client_connect after the page's camera message")
        return ws


@pytest.fixture
def served():
    s = Served()
    try:
        yield s
    finally:
        s.stop()


def test_message_classes_by_name_and_their_fields():
    for name in ("GuiUpdateMessage", "RunJavascriptMessage", "ShareUrlRequest",
                 "ShareUrlDisconnect"):
        (cls,) = viser_adapter.message_types(name)
        relied(viser_adapter.message_class(name) is cls,
               f"_messages.Message._subclass_from_type_string() mapping {name!r} to its class")
    relied(viser_adapter.message_class("NoSuchMessage") is None,
           "_subclass_from_type_string() not knowing an unknown name")
    for cls in CLIENT_MESSAGES | PARTICIPANT_MESSAGES:
        relied(viser_adapter.message_class(cls.__name__) is cls,
               f"viser._messages.{cls.__name__}, a message a client sends")
    (gui_update,) = viser_adapter.message_types("GuiUpdateMessage")
    fields = viser_adapter.message_fields(gui_update)
    relied(set(fields) == {"uuid", "updates"} and all(req for _, req in fields.values()),
           "GuiUpdateMessage a dataclass of the fields uuid and updates, both required")
    (run_js,) = viser_adapter.message_types("RunJavascriptMessage")
    relied(run_js(source="1;").source == "1;" and set(viser_adapter.message_fields(run_js))
           == {"source"}, "RunJavascriptMessage(source=...)")


def test_the_hook_takes_the_servers_own_process_request_and_sees_each_upgrade(served):
    relied(len(served.hooked) == 1 and callable(served.hooked[0]),
           "ViserServer() calling websockets.asyncio.server.serve(process_request=...) by "
           "module attribute, once, while it starts")
    with served.page():
        relied(served.upgrades == 1, "the process_request hook seeing the websocket upgrade")


def test_a_handle_id_presses_it_and_handlers_are_wrapped(served):
    pressed = threading.Event()
    button = served.server.gui.add_button("press")
    button.on_click(lambda _e: pressed.set())
    element = viser_adapter.element_id(button)
    relied(isinstance(element, str) and element, "a GUI handle's _impl.uuid, a str")
    with served.page() as ws:
        send(ws, {"type": "GuiUpdateMessage", "uuid": element, "updates": {"value": True}})
        relied(pressed.wait(30), "_impl.uuid being the id viser's messages address it by")
        relied(wait_for(lambda: served.handled.count("GuiUpdateMessage") == 2, PATIENCE),
               "_handle_incoming_message (an async method) on the websocket server and on "
               "each client connection, both called for a page's message")
    relied(inspect.iscoroutinefunction(type(served.server._websock_server)
                                       ._handle_incoming_message),
           "WebsockServer._handle_incoming_message being async")


def test_drop_incoming_keeps_a_message_from_viser():
    s = Served(drop=lambda raw: msgspec.msgpack.decode(raw).get("type") == "GuiUpdateMessage")
    try:
        pressed = threading.Event()
        button = s.server.gui.add_button("press")
        button.on_click(lambda _e: pressed.set())
        with s.page() as ws:
            send(ws, {"type": "GuiUpdateMessage", "uuid": viser_adapter.element_id(button),
                      "updates": {"value": True}})
            send(ws, CAMERA)
            relied(wait_for(lambda: s.handled.count("ViewerCameraMessage") >= 4, PATIENCE),
                   "viser's consumer reading each message with connection.recv()")
            relied(not pressed.is_set() and "GuiUpdateMessage" not in s.handled,
                   "connection.recv() replaced on the connection being what viser reads")
    finally:
        s.stop()


def test_run_javascript_sends_the_script_to_that_page(served):
    with served.page() as ws:
        (client,) = served.clients
        viser_adapter.run_javascript(client, "window.contract = 1;")

        def got() -> bool:
            try:
                frame = ws.recv(timeout=0.2)
            except TimeoutError:
                return False
            return {"type": "RunJavascriptMessage", "source": "window.contract = 1;"} in [
                {k: m.get(k) for k in ("type", "source")} for m in decode(frame)]

        relied(wait_for(got, PATIENCE),
               "ClientHandle._websock_connection.queue_message sending to that page")


def test_buffers_cursors_events_and_closing_a_page(served):
    class Marked(asyncio.Event):
        def __init__(self, loop):
            super().__init__()
            self.loop = loop

    viser_adapter.use_event_class(served.server, Marked)
    with served.page() as ws:
        (client,) = served.clients
        buffers = served.on_loop(lambda: list(viser_adapter.page_buffers(served.server)))
        relied([kind for _, kind, _ in buffers] == ["own", "broadcast"]
               and all(cid == client.client_id for cid, _, _ in buffers),
               "_client_state_from_id (client id → state.message_buffer) and _broadcast_buffer")
        for _, kind, buffer in buffers:
            relied(isinstance(buffer.message_event, Marked)
                   and buffer.message_event.loop is served.loop,
                   f"the {kind} buffer's replaceable message_event and its event_loop "
                   "(the page's from on_client_connect's _state.message_buffer, before its "
                   "sender starts)")
        _, _, broadcast = buffers[1]
        relied(wait_for(lambda: served.on_loop(
            lambda: viser_adapter.taken(broadcast, client.client_id)) is not None, 30),
            "generator_cursors holding the page's sender's cursor")
        before = viser_adapter.queued(broadcast)
        relied(isinstance(before, int) and before >= served.on_loop(
            lambda: viser_adapter.taken(broadcast, client.client_id)),
            "message_counter: the next message's id, past every cursor")
        served.server.gui.add_markdown("one more")
        relied(viser_adapter.queued(broadcast) > before, "message_counter counting a message")

        def woken() -> bool:
            viser_adapter.wake_sender(broadcast)
            return broadcast.message_event.is_set()

        relied(served.on_loop(woken), "message_event: the event the buffer's senders wait on")
        served.on_loop(lambda: viser_adapter.close_page(served.server, client.client_id))

        def closed() -> bool:
            try:
                ws.recv(timeout=0.2)
            except TimeoutError:
                return False
            except ConnectionClosed:
                return True
            return False

        relied(wait_for(closed, PATIENCE), "_live_connections (client id → its websocket)")
    served.stop()
    relied(viser_adapter.taken(broadcast, client.client_id) is None,
           "a stopped server's buffers done")


def test_drop_handlers_removes_the_share_tunnel_handlers(served):
    share = viser_adapter.message_types("ShareUrlRequest", "ShareUrlDisconnect")
    handlers = served.server._websock_server._incoming_handlers
    relied(share <= set(handlers), "the server's handlers of the share-tunnel messages")
    viser_adapter.drop_handlers(served.server, "ShareUrlRequest", "ShareUrlDisconnect")
    relied(not share & set(handlers), "WebsockServer.unregister_handler(message class)")


def test_writes_after_a_page_left_are_dropped_quietly_only_in_the_scope(served):
    left = threading.Event()
    served.server.on_client_disconnect(lambda _client: left.set())
    with served.page():
        (client,) = served.clients
        note = client.gui.add_markdown("before")
    relied(left.wait(PATIENCE), "server.on_client_disconnect when a page closes")
    with warnings.catch_warnings(record=True) as inside:
        warnings.simplefilter("always")
        with viser_adapter.writes_after_leaving(client):
            note.content = "after, in the scope"
    relied(not inside, "get_message_buffer().sanctioned_dead_writes() silencing its warning: "
           f"{[str(w.message) for w in inside]}")
    with warnings.catch_warnings(record=True) as outside:
        warnings.simplefilter("always")
        note.content = "after, outside it"
    relied(any("closed connection" in str(w.message) for w in outside),
           "viser warning of a write to a closed page outside the scope (what the scope is for)")
