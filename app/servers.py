"""Binding the two viser servers safely (DESIGN.md §3: explicit host, checked port, no tunnel,
access checked).

viser binds 0.0.0.0 unless told otherwise, silently moves to the next port when one is taken
(and hangs when the host cannot be bound at all), lets any client request a public share
tunnel, and lets any page connect. ``bind`` checks the address first, fails with one line if it
is not free, starts the server under its access policy (app.access), verifies the port viser
actually took and removes the tunnel.
"""

from __future__ import annotations

import contextlib
import io
import socket

import viser

from app.access import Access, serving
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
    from viser import _messages

    ws = server._websock_server
    for msg in (_messages.ShareUrlRequest, _messages.ShareUrlDisconnect):
        with contextlib.suppress(AssertionError, KeyError, ValueError):
            ws.unregister_handler(msg)
    server.request_share_url = lambda *a, **k: None  # type: ignore[method-assign]


def bind(host: str, port: int, flag: str, *, label: str, access: Access) -> viser.ViserServer:
    """A viser server on exactly (host, port) that only ``access`` lets in, share tunnel off;
    InputError if not possible."""
    check_free(host, port, flag)
    # redirected: viser's own banner (serve prints its own addresses)
    with contextlib.redirect_stdout(io.StringIO()), serving(access):
        server = viser.ViserServer(host=host, port=port, label=label, verbose=False)
    access.guard_handlers(server._websock_server)
    if server.get_port() != port:  # taken between the check and the bind: viser moved
        server.stop()
        raise InputError(f"port {port} on {host} was taken while starting; choose another "
                         f"port with {flag}")
    lock_share_tunnel(server)
    server.gui.configure_theme(show_share_button=False, show_logo=False, control_width="large")
    server.gui.main_panel.dock_right()
    return server
