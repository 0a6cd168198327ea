"""How lqrl-study starts its child processes (the 1 kHz controllers, the local Dask workers):
out of the terminal's Ctrl-C (``sigint_blocked``) and forked from one fork server
(``fork_context``).

Ctrl-C goes to the whole foreground process group. The children must leave it to the parent,
which stops them in order; so they are started with SIGINT blocked in the starting thread, a
mask that every thread and process started from it inherits, across fork and exec (Python
leaves a signal that is blocked at its start alone). One trap, handled here: the first process
that needs multiprocessing's resource tracker starts it, and ``resource_tracker.ensure_running``
*unblocks* SIGINT in its caller's thread on the way out (CPython 3.11-3.13), silently undoing
the block for everything started after it. So the tracker is started before the block.

A spawned child is a fresh interpreter that pays its imports (numba, numpy, scipy, the
kernels' cache: 1.5-2 CPU-s) each time. Where the platform has one (Linux, macOS), children
are forked instead from multiprocessing's fork server: one clean process of this process's,
started with the first child (inside the SIGINT block, so it and its forks have SIGINT
blocked), that imports the modules every user asked it to preload, once. A fork of it starts
in milliseconds and, like a spawned child, holds nothing of its parent's (no threads, no
sockets, none of its memory). The fork server is process-wide, so the preload list is too:
each user adds its modules (``fork_context``), and the server imports those added before it
started; a child imports anything else it needs itself.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import signal
from collections.abc import Iterable, Iterator
from multiprocessing import forkserver, resource_tracker

#: the modules the fork server imports when it starts: every user's, in the order added
_PRELOAD: list[str] = []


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


def has_fork_server() -> bool:
    """Whether this platform has multiprocessing's fork server (Linux, macOS; not Windows)."""
    return "forkserver" in mp.get_all_start_methods()


def fork_context(preload: Iterable[str]):
    """The multiprocessing context children are started with: the fork server, with
    ``preload`` added to the modules it imports when it starts (if it has not yet); spawn
    where there is no fork server."""
    if not has_fork_server():
        return mp.get_context("spawn")
    for name in preload:
        if name not in _PRELOAD:
            _PRELOAD.append(name)
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(list(_PRELOAD))  # read once, when the fork server starts
    return ctx


def start_fork_server(preload: Iterable[str]) -> None:
    """Start the fork server now, with ``preload`` added (``fork_context``) and SIGINT blocked as
    for every child, so that its imports run beside this process's own work instead of before
    its first child; a no-op where there is no fork server or it runs already. (One whose
    starter ends meanwhile finishes its imports, then ends too.)"""
    if not has_fork_server():
        return
    fork_context(preload)
    with sigint_blocked():
        forkserver.ensure_running()
