"""Children that never see the terminal's Ctrl-C: ``sigint_blocked()``.

A Ctrl-C goes to the whole foreground process group. lqrl-study's child processes (the 1 kHz
controller, the local Dask workers) must leave it to the parent, which stops them in order; so
they are started with SIGINT blocked in the starting thread, a mask that every thread and
process started from it inherits, across fork and exec (Python leaves a signal that is blocked
at its start alone). One trap, handled here: the first process that needs multiprocessing's
resource tracker starts it, and ``resource_tracker.ensure_running`` *unblocks* SIGINT in its
caller's thread on the way out (CPython 3.11-3.13), silently undoing the block for everything
started after it. So the tracker is started before the block.
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator
from multiprocessing import resource_tracker


@contextlib.contextmanager
def sigint_blocked() -> Iterator[None]:
    """Block SIGINT in this thread for the block's duration (any thread may call it); a
    Ctrl-C that comes meanwhile is delivered, to this process only, once it ends."""
    resource_tracker.ensure_running()
    before = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)
