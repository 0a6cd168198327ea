"""``lqrl-study serve`` (``app.cli.main.main``) held in one phase of its start-up until Ctrl-C
comes, so
that a test presses Ctrl-C in that phase on every machine, however fast or slow:

    python serve_held.py loading|controller serve --data D --console-port C ...

- ``loading``: the command's module (app.cli.serve, and the scientific stack under it) starts
  to load, prints "held: loading" and waits there until the SIGINT has arrived;
- ``controller``: the controller process has been spawned and serve has not yet seen it tick;
  prints "held: controller starting" and waits there until the SIGINT has arrived.

Nothing else changes: the SIGINT goes to whatever handler serve has installed at that moment,
and serve then goes on exactly as it would have.
"""

from __future__ import annotations

import importlib.abc
import signal
import sys
import threading

HOLD_LIMIT = 300.0  # s: a Ctrl-C that never comes leaves the hold (the test then fails)


def hold(phase: str) -> None:
    """Print "held: PHASE" and wait until a SIGINT has reached serve's own handler."""
    arrived = threading.Event()
    handler = signal.getsignal(signal.SIGINT)

    def noting(signum, frame):
        arrived.set()
        if callable(handler):
            handler(signum, frame)

    signal.signal(signal.SIGINT, noting)
    print(f"held: {phase}", flush=True)
    try:
        arrived.wait(HOLD_LIMIT)  # a signal interrupts the wait: the handler runs at once
    finally:
        signal.signal(signal.SIGINT, handler)


class _HoldAtLoad(importlib.abc.MetaPathFinder):
    """Holds the first import of ``app.cli.serve`` (then finds nothing: the usual finders
    load it)."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname == "app.cli.serve":
            sys.meta_path.remove(self)
            hold("loading")
        return None


def _hold_after_spawn() -> None:
    from hardware.realtime import process as realtime
    spawn = realtime._spawn

    def spawn_then_hold(proc) -> None:
        spawn(proc)
        hold("controller starting")

    realtime._spawn = spawn_then_hold


if __name__ == "__main__":  # not when the controller's spawn imports this file
    phase, argv = sys.argv[1], sys.argv[2:]
    if phase == "loading":
        sys.meta_path.insert(0, _HoldAtLoad())
    elif phase == "controller":
        _hold_after_spawn()
    else:
        sys.exit(f"serve_held.py: unknown phase {phase!r}")
    from app.cli.main import main

    sys.exit(main(argv))
