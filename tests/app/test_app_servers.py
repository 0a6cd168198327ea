"""The two viser servers bind exactly where asked, never move silently, and offer no tunnel."""

import socket

import pytest
from viser import _messages

from app.web.access import participant_access
from app.web.servers import bind, check_free
from lqrl.errors import InputError


def _listening():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen()
    return s


def test_a_taken_port_is_an_error_not_a_silent_move():
    with _listening() as s:
        port = s.getsockname()[1]
        with pytest.raises(InputError, match=f"port {port} .*in use.*--console-port"):
            bind("127.0.0.1", port, "--console-port", label="x",
                 access=participant_access("127.0.0.1", port, print))


def test_a_host_that_is_not_this_machine_is_an_error():
    with pytest.raises(InputError, match="host"):
        check_free("no-such-host.invalid", 8081, "--participant-host")
    with pytest.raises(InputError, match="1..65535"):
        check_free("127.0.0.1", 70000, "--participant-port")


def test_bound_server_is_on_the_asked_port_and_refuses_share_requests():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = bind("127.0.0.1", port, "--participant-port", label="p",
                  access=participant_access("127.0.0.1", port, print))
    try:
        assert server.get_port() == port
        assert server.get_host() == "127.0.0.1"
        handlers = server._websock_server._incoming_handlers
        assert _messages.ShareUrlRequest not in handlers
        assert server.request_share_url() is None
    finally:
        server.stop()
