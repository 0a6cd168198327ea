"""The program's start-up and end, and Python's cyclic garbage collector.

Starting a command imports the scientific stack (numpy, scipy, pandas, numba and its cached
kernels, distributed): a million objects that live until the program ends. The collector,
left alone, walks them again and again while they are made, and once more when the interpreter
shuts down. So the ``lqrl-study`` program (``app.cli.main.entry``, not ``main`` called from
other code) holds the collector back while it starts (``hold``), and once a command's modules
are in (``release``: ``main`` calls it before the command runs, and a command that imports
more before its work calls ``importing``) sets those objects aside (``gc.freeze``): later
collections, and the last one at exit (``at_exit``), do not walk them. Nothing changes for
the objects a command makes while it works. Measured (docs/results/benchmarks.md):
``import study.simulated, distributed`` and exit, 2.4 → 1.9 s; a simulated study's exit
after its work, 1.3-1.6 s → 0.1 s.
"""

from __future__ import annotations

import contextlib
import gc
from collections.abc import Iterator

program = False  # set by ``hold``: this process is the ``lqrl-study`` program
_held = False  # the program's start-up holds the collector back (``hold`` to ``release``)


def hold() -> None:
    """The program starts: no collection until ``release``."""
    global _held, program
    program = _held = True
    gc.disable()


def release() -> None:
    """The start-up's imports are in: set what they made aside and collect again (nothing
    unless ``hold`` came first)."""
    global _held
    if _held:
        _held = False
        gc.freeze()
        gc.enable()


@contextlib.contextmanager
def importing() -> Iterator[None]:
    """A command's own imports before its work: held back like the start-up's, then set aside
    (in the program only: from other code, nothing changes)."""
    if not program:
        yield
        return
    hold()
    try:
        yield
    finally:
        release()


def at_exit() -> None:
    """The program ends: its interpreter's last collection leaves what is still alive alone."""
    gc.freeze()

