"""Who may reach the two viser servers, and what their pages may send (docs/design.md §3).

viser checks no ``Origin`` and has no authentication, so any web page open in the
experimenter's browser could otherwise drive the console over a websocket to 127.0.0.1.
Each server gets an ``Access`` policy, checked in the websockets server's ``process_request``
hook for every HTTP request and websocket upgrade, before viser sends anything:

- ``Host`` must name this server (DNS rebinding): the console only as 127.0.0.1 or localhost;
  the participant display as an IP address, localhost, this machine's name or the
  ``--participant-host`` given.
- ``Origin``, when present, must be the server's own (``http://`` + the ``Host`` it was reached
  by). Browsers always send it on websockets; a non-browser client sends none and is judged by
  the rest (on the console: by the token; a lab script needs no ``Origin``).
- The console needs the per-run secret of ``serve`` (``secrets.token_urlsafe``, compared with
  ``hmac.compare_digest``): ``?token=`` in the URL, or the cookie set from it (HttpOnly,
  SameSite=Strict, Path=/; named for the port, since cookies ignore ports). The viser client
  drops the page's query string when it opens its websocket, so the cookie carries the token
  there. The participant display needs no token: participants open it by its plain address.

A refused request gets HTTP 403 with a short text and one log line. On an accepted websocket,
every message the page sends is checked before viser decodes it (``message_problem``): a
message viser's client sends (the participant page: only camera, the drag handle and GUI
values), its fields of the declared types and lengths, every number finite. Anything else
is dropped with one log line, and an error in handling a well-formed message is one log line
too, never a traceback in the experimenter's terminal.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hmac
import http
import http.cookies
import ipaddress
import json
import math
import os
import secrets
import socket
import threading
import time
from collections.abc import Callable
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

import msgspec

from app.web import viser_adapter
from lqrl.errors import InputError
from study.output_files import CreatedFile

TOKEN_PARAM = "token"
LOOPBACK_NAMES = frozenset({"127.0.0.1", "localhost"})
#: the messages viser's client sends (its other message types go from server to client only)
CLIENT_MESSAGES = viser_adapter.message_types(
    "ViewerCameraMessage", "TransformControlsUpdateMessage", "TransformControlsDragStartMessage",
    "TransformControlsDragEndMessage", "SceneNodeDragMessage", "SceneNodeClickMessage",
    "ScenePointerMessage", "GuiUpdateMessage", "GuiFormSubmitMessage", "GuiFormDirtyMessage",
    "GuiButtonHoldMessage", "GetRenderResponseMessage", "FileTransferStartUpload",
    "FileTransferPart", "ShareUrlRequest", "ShareUrlDisconnect", "CommandTriggerMessage",
    "LocalStorageGetItemResponseMessage")
#: what the participant page may send: its camera, the twin's drag handle, the questionnaire's
#: slider values and button (GuiUpdateMessage); nothing that asks the server to do more
PARTICIPANT_MESSAGES = viser_adapter.message_types(
    "ViewerCameraMessage", "TransformControlsUpdateMessage",
    "TransformControlsDragStartMessage", "TransformControlsDragEndMessage", "GuiUpdateMessage")
REPEAT_QUIET_S = 30.0  # the same log line again within this is not printed (a page retrying)
QUIET_LINES = 1000  # distinct lines remembered for that; older ones are forgotten first


def new_token() -> str:
    """A fresh per-run secret for the console (256 random bits, URL-safe)."""
    return secrets.token_urlsafe(32)


class QuietLog:
    """One line per event, but not the same line again within ``REPEAT_QUIET_S`` (a refused
    page reconnects every few seconds; a bad page can send junk at 60 Hz)."""

    def __init__(self, write: Callable[[str], None]):
        self._write = write
        self._last: dict[str, float] = {}
        self._lock = threading.Lock()

    def __call__(self, line: str) -> None:
        now = time.monotonic()
        with self._lock:
            if now - self._last.get(line, -math.inf) < REPEAT_QUIET_S:
                return
            self._last[line] = now
            if len(self._last) > QUIET_LINES:  # a page sending ever new junk
                self._last = {k: t for k, t in self._last.items() if now - t < REPEAT_QUIET_S}
        self._write(line)


@dataclasses.dataclass
class Access:
    """The access policy of one viser server (see the module docstring)."""

    label: str  # names the server in log lines: "console", "participant display"
    port: int
    log: Callable[[str], None]
    token: str | None = None  # the console's secret; None: no secret needed
    names: frozenset[str] = LOOPBACK_NAMES  # host names the Host header may carry
    any_address: bool = False  # also any IP address literal (a display on the network)
    accepted: frozenset[type] = CLIENT_MESSAGES  # the message types its page may send
    installed: bool = dataclasses.field(default=False, init=False)

    @property
    def cookie(self) -> str:
        return f"lqrl-console-{self.port}"

    # -- requests ----------------------------------------------------------------------------
    def refusal(self, request) -> str | None:
        """Why ``request`` (a websockets ``Request``) is refused, or None if it may pass."""
        hosts, origins = (request.headers.get_all(h) for h in ("Host", "Origin"))
        if len(hosts) > 1 or len(origins) > 1:
            return "more than one Host or Origin header"
        host = hosts[0] if hosts else ""
        if not self._host_ok(host):
            return f"Host {host!r} is not this server's address"
        origin = origins[0] if origins else None
        if origin is not None and origin != f"http://{host}":
            return f"Origin {origin!r} is not this server's own page"
        if self.token is not None and not self._has_token(request):
            return "no valid console token"
        return None

    def _host_ok(self, host: str) -> bool:
        name, sep, port = host.rpartition(":")
        if not sep or port != str(self.port):
            return False
        name = name.lower()
        if name in self.names:
            return True
        if not self.any_address:
            return False
        with contextlib.suppress(ValueError):
            ipaddress.ip_address(name.removeprefix("[").removesuffix("]"))
            return True
        return False

    def _has_token(self, request) -> bool:
        given = [*parse_qs(urlsplit(request.path).query).get(TOKEN_PARAM, [])]
        for header in request.headers.get_all("Cookie"):
            jar = http.cookies.SimpleCookie()
            with contextlib.suppress(http.cookies.CookieError):
                jar.load(header)
            if self.cookie in jar:
                given.append(jar[self.cookie].value)
        return any(hmac.compare_digest(g.encode(), self.token.encode()) for g in given)

    def wrap(self, inner):
        """The ``process_request`` hook: this policy, then viser's own (its static files)."""
        self.installed = True

        def process_request(connection, request):
            problem = self.refusal(request)
            peer = _peer(connection)
            if problem is not None:
                kind = "websocket" if _is_upgrade(request) else "request"
                self.log(f"{self.label}: refused a {kind} from {peer}: {problem}")
                return connection.respond(http.HTTPStatus.FORBIDDEN,
                                          f"Forbidden: {problem}.\n")
            if _is_upgrade(request):
                self._check_messages(connection, peer)
                return None
            response = inner(connection, request) if inner is not None else None
            if (response is not None and self.token is not None
                    and TOKEN_PARAM in parse_qs(urlsplit(request.path).query)):
                response.headers["Set-Cookie"] = (f"{self.cookie}={self.token}; HttpOnly; "
                                                  "SameSite=Strict; Path=/")
            return response

        return process_request

    # -- messages ----------------------------------------------------------------------------
    def _check_messages(self, connection, peer: str) -> None:
        """Drop every message of this connection that ``message_problem`` finds wrong."""

        def drop(raw) -> bool:
            problem = message_problem(raw, self.accepted)
            if problem is not None:
                self.log(f"{self.label}: dropped a message from {peer}: {problem}")
            return problem is not None

        viser_adapter.drop_incoming(connection, drop)

    def guard_handlers(self, server) -> None:
        """An error in handling a well-formed message (say a slider value that is not a
        number) is one log line, for the server's handlers and each client's."""

        def guard(handler):
            async def guarded(client_id, message):
                try:
                    await handler(client_id, message)
                except Exception as exc:  # viser would leave it to an unretrieved task
                    self.log(f"{self.label}: dropped a {type(message).__name__} from client "
                             f"{client_id}: {type(exc).__name__}: {exc}")
            return guarded

        viser_adapter.wrap_message_handlers(server, guard)


def _is_upgrade(request) -> bool:
    return request.headers.get("Upgrade", "").lower() == "websocket"


def _peer(connection) -> str:
    address = connection.remote_address
    return str(address[0]) if address else "?"


@contextlib.contextmanager
def serving(access: Access):
    """While a viser server starts inside this block, its websockets server takes
    ``access.wrap`` as ``process_request`` (``viser_adapter.process_request_hook``). Raises
    RuntimeError afterwards if the hook was not taken: never serve unprotected."""
    with viser_adapter.process_request_hook(access.wrap):
        yield
    if not access.installed:
        raise RuntimeError(f"the {access.label}'s access check was not installed (a viser "
                           "version that builds its server differently?); not serving")


# -- message checks ----------------------------------------------------------------------------
def message_problem(raw, accepted: frozenset[type]) -> str | None:
    """What is wrong with one message a page sent (None: a well-formed viser message that this
    server accepts: known type, fields of their declared types and lengths, numbers finite)."""
    if not isinstance(raw, bytes):
        return "a text frame, not a viser message"
    try:
        mapping = msgspec.msgpack.decode(raw)
    except msgspec.DecodeError:
        return "not a msgpack message"
    if not isinstance(mapping, dict) or not isinstance(mapping.get("type"), str):
        return "no message type"
    name = mapping["type"]
    cls = viser_adapter.message_class(name)
    if cls is None:
        return f"unknown message type {name[:60]!r}"
    if cls not in accepted:
        return f"{name} is not accepted from this page"
    fields = viser_adapter.message_fields(cls)
    extra = set(mapping) - set(fields) - {"type"}
    if extra:
        return f"{name} with unknown field {sorted(extra)[0][:60]!r}"
    for field, (hint, required) in fields.items():
        if field not in mapping:
            if required:
                return f"{name} without {field}"
            continue
        try:
            msgspec.convert(mapping[field], hint)
        except msgspec.ValidationError as exc:
            return f"{name}.{field}: {exc}"
    if not _finite(mapping):
        return f"{name} with a number that is not finite"
    if name == "GuiUpdateMessage" and set(mapping["updates"]) != {"value"}:
        return "GuiUpdateMessage may only set a value"
    return None


def _finite(value) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, dict):
        return all(_finite(v) for v in value.values())
    if isinstance(value, list | tuple):
        return all(_finite(v) for v in value)
    return True


# -- the token file ----------------------------------------------------------------------------
def reserve_token_file(path: Path, data: Path) -> CreatedFile:
    """The token file, reserved before anything starts (``study.output_files.CreatedFile``):
    InputError, one line, when anything is already at ``path`` or it lies in the data folder
    ``data`` (where the study file and the folder's lock live)."""
    option = "--console-token-file"
    where, folder = path.absolute().parent.resolve(), data.absolute().resolve()
    if where == folder or folder in where.parents:
        raise InputError(f"{option} {path}: is inside the data folder {data}; put it "
                         "elsewhere (e.g. /tmp or your home folder)")
    return CreatedFile.reserve(path, option)


def publish_token_file(file: CreatedFile, url: str, token: str) -> None:
    """Write {"url", "token", "pid"} (JSON, mode 0600) to the reserved token file."""
    text = json.dumps({"url": url, "token": token, "pid": os.getpid()}) + "\n"
    file.publish(text.encode())


def host_names(host: str) -> frozenset[str]:
    """The names a participant display bound to ``host`` may be reached by (besides any IP
    address): localhost, this machine's names and ``host`` itself."""
    return frozenset(n.lower() for n in
                     {*LOOPBACK_NAMES, socket.gethostname(), socket.getfqdn(), host} if n)


def console_access(port: int, token: str, log: Callable[[str], None]) -> Access:
    return Access("console", port, QuietLog(log), token=token)


def participant_access(host: str, port: int, log: Callable[[str], None]) -> Access:
    return Access("participant display", port, QuietLog(log), names=host_names(host),
                  any_address=True, accepted=PARTICIPANT_MESSAGES)
