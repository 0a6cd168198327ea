"""Only the experimenter's own console page reaches the console, only its own pages reach the
participant display, and a page's junk messages are dropped with one log line (app.web.access).

Raw websocket clients stand in for pages: a foreign page (foreign ``Origin``), a page of the
right origin without the per-run token, a DNS-rebinding page (foreign ``Host``), and the
legitimate page, which must get GUI messages and be able to press buttons (else the refusals
would prove nothing)."""

import argparse
import json
import math
import signal
import stat
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import msgspec
import msgspec.inspect
import pytest
from app_helpers import (
    PATIENCE,
    ThreadProcess,
    become_client,
    free_port,
    raw_page,
    send,
    short_protocol,
    wait_for,
)
from websockets.exceptions import InvalidStatus

from app.cli.serve import Served
from app.web.access import CLIENT_MESSAGES, console_access, participant_access
from app.web.servers import bind
from app.web.viser_adapter import message_fields

ROOT = Path(__file__).resolve().parents[2]
TOKEN = "a-test-token"



class _Console:
    """A console-policy server with one button; ``pressed`` counts its clicks."""

    def __init__(self):
        self.port = free_port()
        self.logs: list[str] = []
        self.server = bind("127.0.0.1", self.port, "--console-port", label="c",
                           access=console_access(self.port, TOKEN, self.logs.append))
        self.pressed = 0
        self.button = self.server.gui.add_button("EMERGENCY STOP")
        self.button.on_click(lambda _e: self._press())
        self.origin = f"http://127.0.0.1:{self.port}"

    def _press(self):
        self.pressed += 1

    def press(self, ws) -> None:
        send(ws, {"type": "GuiUpdateMessage", "uuid": self.button._impl.uuid,
                  "updates": {"value": True}})


@pytest.fixture
def console():
    c = _Console()
    yield c
    c.server.stop()


def _refused(connect) -> str:
    with pytest.raises(InvalidStatus) as info:
        connect()
    assert info.value.response.status_code == 403
    return bytes(info.value.response.body).decode()


def test_a_foreign_origin_is_refused_before_any_gui_message_even_with_the_token(console):
    body = _refused(lambda: raw_page(console.port, origin="http://evil.example",
                                     query=f"?token={TOKEN}"))
    assert "Origin" in body
    assert console.logs == ["console: refused a websocket from 127.0.0.1: Origin "
                            "'http://evil.example' is not this server's own page"]
    assert console.server.get_clients() == {}


def test_the_right_origin_without_the_token_is_refused(console):
    assert "token" in _refused(lambda: raw_page(console.port, origin=console.origin))
    assert "token" in _refused(lambda: raw_page(console.port, origin=console.origin,
                                                query="?token=guess"))
    assert "token" in _refused(lambda: raw_page(console.port, origin=console.origin,
                                                cookie=f"lqrl-console-{console.port}=guess"))
    assert len(console.logs) == 1  # the same refusal again is not logged again
    assert console.server.get_clients() == {} and console.pressed == 0


def test_a_rebound_host_name_is_refused_even_with_the_token(console):
    # DNS rebinding: evil.example now resolves to 127.0.0.1, so its page is "same-origin"
    evil = f"evil.example:{console.port}"
    assert "Host" in _refused(lambda: raw_page(console.port, origin=f"http://{evil}",
                                               host="evil.example", query=f"?token={TOKEN}"))


def test_a_second_origin_header_is_refused(console):
    # websockets' Headers.get raises on a repeated header: checked, not an error
    assert "more than one" in _refused(lambda: raw_page(
        console.port, origin=console.origin, query=f"?token={TOKEN}",
        headers={"Origin": "http://evil.example"}))


@pytest.mark.parametrize("how", ["query", "cookie", "lab script, no Origin", "localhost"])
def test_the_console_page_with_its_token_gets_gui_messages_and_can_press(console, how):
    kw = {"query": {"origin": console.origin, "query": f"?token={TOKEN}"},
          "cookie": {"origin": console.origin, "cookie": f"lqrl-console-{console.port}={TOKEN}"},
          "lab script, no Origin": {"origin": None, "query": f"?token={TOKEN}"},
          "localhost": {"origin": f"http://localhost:{console.port}", "host": "localhost",
                        "query": f"?token={TOKEN}"}}[how]
    with raw_page(console.port, **kw) as ws:
        become_client(ws)
        console.press(ws)
        assert wait_for(lambda: console.pressed == 1, PATIENCE)
    assert console.logs == []


def test_the_console_drops_what_only_a_server_sends_and_checks_every_client_message(console):
    with raw_page(console.port, origin=console.origin, query=f"?token={TOKEN}") as ws:
        become_client(ws)
        send(ws, {"type": "RunJavascriptMessage", "source": "alert(1)"})
        console.press(ws)
        assert wait_for(lambda: console.pressed == 1, PATIENCE)
    assert console.logs == ["console: dropped a message from 127.0.0.1: RunJavascriptMessage is "
                            "not accepted from this page"]
    for cls in CLIENT_MESSAGES:  # every type a page may send has fields that can be checked
        for hint, _ in message_fields(cls).values():
            assert _checkable(msgspec.inspect.type_info(hint)), (cls, hint)


def _checkable(info) -> bool:
    """msgspec validates this type itself (no custom type it would pass through unchecked)."""
    if isinstance(info, msgspec.inspect.CustomType):
        return False
    inner = [getattr(info, a) for a in ("item_type", "key_type", "value_type")
             if hasattr(info, a)]
    inner += [*getattr(info, "item_types", ()), *getattr(info, "types", ())]
    return all(_checkable(i) for i in inner)


def _get(url: str, cookie: str | None = None):
    request = urllib.request.Request(url, headers={"Cookie": cookie} if cookie else {})
    try:
        with urllib.request.urlopen(request, timeout=10) as r:
            return r.status, r.headers, r.read()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.headers, exc.read()


def test_the_console_page_itself_needs_the_token_and_sets_a_strict_cookie(console):
    status, _, body = _get(console.origin + "/")
    assert status == 403 and b"token" in body
    status, headers, body = _get(f"{console.origin}/?token={TOKEN}")
    assert status == 200 and b"<html" in body.lower()
    cookie = headers["Set-Cookie"]
    assert cookie.startswith(f"lqrl-console-{console.port}={TOKEN};")
    assert {"HttpOnly", "SameSite=Strict", "Path=/"} <= {p.strip() for p in cookie.split(";")}
    assert _get(console.origin + "/", cookie=cookie.split(";")[0])[0] == 200
    assert _get(console.origin + "/", cookie=f"lqrl-console-{console.port}=guess")[0] == 403


# -- the participant display --------------------------------------------------------------------
class _Display:
    """A participant-policy server with a drag handle and a slider, recording what reaches them."""

    def __init__(self):
        self.port = free_port()
        self.logs: list[str] = []
        self.server = bind("127.0.0.1", self.port, "--participant-port", label="p",
                           access=participant_access("127.0.0.1", self.port, self.logs.append))
        self.moves: list[tuple] = []
        self.handle = self.server.scene.add_transform_controls("/handle")
        self.handle.on_update(lambda _e: self.moves.append(tuple(self.handle.position)))
        self.slider = self.server.gui.add_slider("Item 1", min=1, max=7, step=1,
                                                 initial_value=4)
        self.origin = f"http://127.0.0.1:{self.port}"

    def drag(self, position) -> dict:
        return {"type": "TransformControlsUpdateMessage", "name": "/handle",
                "wxyz": [1.0, 0.0, 0.0, 0.0], "position": position}


@pytest.fixture
def display():
    d = _Display()
    yield d
    d.server.stop()


def test_the_display_needs_no_token_but_refuses_foreign_origins_and_hosts(display):
    assert "Origin" in _refused(lambda: raw_page(display.port, origin="http://evil.example"))
    evil = f"http://evil.example:{display.port}"
    assert "Host" in _refused(lambda: raw_page(display.port, origin=evil, host="evil.example"))
    assert len(display.logs) == 2 and all(ln.startswith("participant display: refused")
                                          for ln in display.logs)
    assert _get(display.origin + "/")[0] == 200  # the plain address serve prints
    with raw_page(display.port, origin=display.origin) as ws:
        become_client(ws)
        send(ws, display.drag([0.1, 0.2, 0.0]))
        assert wait_for(lambda: display.moves == [(0.1, 0.2, 0.0)], PATIENCE)


def test_junk_from_the_participant_page_is_dropped_with_one_line_and_never_reaches_a_handler(
        display):
    junk = [
        (display.drag([math.nan, 0.0, 0.0]), "not finite"),
        (display.drag([0.1, 0.2]), "length 3"),
        (display.drag(["0.1", 0.2, 0.0]), "Expected `float`"),
        ({"type": "NoSuchMessage"}, "unknown message type 'NoSuchMessage'"),
        ({"type": "ShareUrlRequest"}, "not accepted"),  # messages a console would send
        ({"type": "GuiButtonHoldMessage", "uuid": "x", "frequency": 10.0}, "not accepted"),
        ({"type": "GuiUpdateMessage", "uuid": display.slider._impl.uuid,
          "updates": {"max": 100}}, "may only set a value"),
        ({"type": "GuiUpdateMessage", "uuid": display.slider._impl.uuid,
          "updates": {"value": math.inf}}, "not finite"),
        ({"no": "type"}, "no message type"),
    ]
    with raw_page(display.port, origin=display.origin) as ws:
        become_client(ws)
        for message, _ in junk:
            send(ws, message)
        ws.send(b"\xc1 not msgpack")
        ws.send("a text frame")
        send(ws, display.drag([0.3, 0.1, 0.0]))  # the connection survives the junk
        assert wait_for(lambda: display.moves == [(0.3, 0.1, 0.0)], PATIENCE), display.logs
    assert len(display.logs) == len(junk) + 2
    for line, (_, why) in zip(display.logs, junk, strict=False):
        assert line.startswith("participant display: dropped a message from 127.0.0.1: ")
        assert why in line, line
    assert "not a msgpack message" in display.logs[-2] and "text frame" in display.logs[-1]
    assert display.slider.value == 4 and display.slider.max == 7


def test_an_error_handling_a_well_formed_message_is_one_log_line(display):
    with raw_page(display.port, origin=display.origin) as ws:
        become_client(ws)
        send(ws, {"type": "GuiUpdateMessage", "uuid": display.slider._impl.uuid,
                  "updates": {"value": "seven"}})  # viser casts it with int(): ValueError
        assert wait_for(lambda: display.logs, PATIENCE)
        send(ws, display.drag([0.2, 0.2, 0.0]))
        assert wait_for(lambda: display.moves == [(0.2, 0.2, 0.0)], PATIENCE)
    assert display.logs == ["participant display: dropped a GuiUpdateMessage from client 0: "
                            "ValueError: invalid literal for int() with base 10: 'seven'"]


# -- a real serve ---------------------------------------------------------------------------------
def test_a_foreign_page_cannot_register_a_participant_or_press_the_estop_of_serve(tmp_path):
    args = argparse.Namespace(
        robot="twin", data=str(tmp_path), protocol=str(short_protocol(tmp_path)),
        console_port=free_port(), participant_port=free_port(), participant_host="127.0.0.1")
    made: list[ThreadProcess] = []

    def make():
        made.append(ThreadProcess())
        return made[-1]

    served = Served(args, make)
    try:
        port, origin = args.console_port, f"http://127.0.0.1:{args.console_port}"
        assert served.urls[0] == f"{origin}/?token={served.token}"
        for page in ({"origin": "http://evil.example", "query": f"?token={served.token}"},
                     {"origin": origin}):
            _refused(lambda p=page: raw_page(port, **p))
        # the participant display's server has no console controls to reach at all
        _refused(lambda: raw_page(args.participant_port, origin="http://evil.example"))
        time.sleep(0.5)
        assert not served.console.connected and served.console.h == {}
        assert "estop" not in made[0].calls and served.app.desk.session.participant_id is None
        # the console's own page (the printed URL) has every control: e-stop pressed
        with raw_page(port, origin=origin, query=f"?token={served.token}") as ws:
            become_client(ws)
            assert wait_for(lambda: "estop" in served.console.h, PATIENCE)
            send(ws, {"type": "GuiUpdateMessage", "uuid": served.console.h["estop"]._impl.uuid,
                      "updates": {"value": True}})
            assert wait_for(lambda: "estop" in made[-1].calls, PATIENCE)
    finally:
        served.close()


def test_serve_prints_the_console_url_with_its_token_and_writes_the_token_file(tmp_path):
    cport, pport = free_port(), free_port()
    token_file = tmp_path / "console.json"
    proc = subprocess.Popen([sys.executable, "-m", "app.cli.main", "serve", "--data",
                             str(tmp_path / "d"), "--console-port", str(cport),
                             "--participant-port", str(pport), "--console-token-file",
                             str(token_file)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []

    def read():
        for line in proc.stdout:
            lines.append(line)

    threading.Thread(target=read, daemon=True).start()
    try:
        assert wait_for(lambda: len(lines) >= 2 or proc.poll() is not None, 90)
        prefix = f"experimenter console: http://127.0.0.1:{cport}/?token="
        assert lines[0].startswith(prefix), lines
        url = lines[0].split(": ", 1)[1].strip()
        token = url.removeprefix(prefix.split(": ", 1)[1])
        assert len(token) >= 40
        assert lines[1].startswith(f"participant display:  http://127.0.0.1:{pport}")
        assert stat.S_IMODE(token_file.stat().st_mode) == 0o600
        assert json.loads(token_file.read_text()) == {"url": url, "token": token,
                                                      "pid": proc.pid}
        assert _get(url)[0] == 200
        assert _get(f"http://127.0.0.1:{cport}/")[0] == 403
    finally:
        proc.send_signal(signal.SIGINT)
        err = proc.communicate(timeout=30)[1]
    assert proc.returncode == 0, err
    assert not token_file.exists()
    assert not list(tmp_path.glob(".console.json*"))


def test_a_token_file_in_a_missing_folder_is_one_line_exit_2_and_nothing_started(tmp_path):
    r = subprocess.run([sys.executable, "-m", "app.cli.main", "serve",
                        "--data", str(tmp_path / "d"),
                        "--console-port", str(free_port()), "--participant-port", str(free_port()),
                        "--console-token-file", str(tmp_path / "nowhere" / "t.json")],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "--console-token-file" in r.stderr and "does not exist" in r.stderr
    assert r.stdout == "" and not (tmp_path / "d" / "lqrl-study.sqlite").exists()
