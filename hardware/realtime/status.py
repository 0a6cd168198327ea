"""The status block that the 1 kHz loop (``hardware.realtime.loop``) and its parent
(``hardware.realtime.process.ControllerProcess``) share, as a named layout (docs/design.md §3).

``STATUS`` is a numpy structured dtype laid over the shared memory; every number is a float64
(one aligned 8-byte store: the other process never reads half of one). The loop writes the live
state every tick; the parent writes the heartbeat and the drag handle. The codes stored in it
are IntEnums: ``State`` (the controller's state), ``Life`` (the child's start-up and end) and
``Priority`` (the scheduling it got). ``TIMING`` names the columns of the per-tick timing ring.
"""

from __future__ import annotations

import enum
from types import SimpleNamespace

import numpy as np

N_JOINTS, N_PARAMS = 3, 7  # the OpenWrist and its twin, the wrist family
FAULT_BYTES = 512  # the fault text, UTF-8, NUL-terminated
TIMING_CAPACITY = 4096  # ticks of timing history (≈ 4 s at 1 kHz) for rate and lateness


class State(enum.IntEnum):
    """The controller's state, as ``ControllerProcess.status()["state"]`` names it."""

    IDLE = 0  # holding its pose, no trial
    RAMP = 1  # a trial's start-up ramp
    RUNNING = 2  # a trial
    DONE = 3  # a trial ended by its duration (back to rest or holding)
    SAFE = 4  # the supervisor's safe state, until re-enabled
    FAULT = 5  # the robot reports a fault, or the loop is gone

    @property
    def label(self) -> str:
        return self.name.lower()


class Life(enum.IntEnum):
    """Where the child process is in its life."""

    BOOTING = 0  # spawned, not ticking yet (it reads no command)
    TICKING = 1  # the loop runs
    FAILED = -1  # it could not start (the fault says why)
    ENDED = -2  # the loop ran and is over


class Priority(enum.IntEnum):
    """The scheduling the loop got (``hardware.realtime.loop.realtime_priority``)."""

    NORMAL = 0
    NICE = 1
    FIFO = 2

    @property
    def label(self) -> str:
        return ("normal", "raised (nice)", "real-time (SCHED_FIFO)")[self]


_VEC = ("f8", (N_JOINTS,))
STATUS = np.dtype([
    # written by the loop
    ("loop_beat", "f8"),  # monotonic time of the last tick (s)
    ("ticks", "f8"),  # ticks since the start
    ("missed", "f8"),  # deadlines missed (late ticks and skipped periods)
    ("state", "f8"),  # a State
    ("trial_running", "f8"),  # 1 while a trial runs
    ("t", "f8"),  # the controller's time (s)
    ("origin", "f8"),  # monotonic time of the running (or last) trial's t = 0 (s)
    ("q", *_VEC), ("qd", *_VEC), ("u_h", *_VEC),  # the last tick's sample
    ("dt", "f8"),  # the last tick's measured dt (s)
    ("trial_seq", "f8"),  # trials started
    ("life", "f8"),  # a Life
    ("priority", "f8"),  # a Priority
    ("stalls", "f8"), ("stall_max", "f8"),  # gaps over the physical stall limit; longest (s)
    ("released", "f8"),  # 1 once the child has closed (disabled) the robot
    ("fault_seq", "f8"),  # bumped with every new fault text
    # written by the parent
    ("parent_hb", "f8"),  # the app's heartbeat (monotonic s)
    ("handle_seq", "f8"), ("handle_valid", "f8"), ("handle", *_VEC),  # the drag handle (rad)
    ("fault", "u1", (FAULT_BYTES,)),
])
TIMING = np.dtype([("at", "f8"), ("late", "f8")])  # a tick's start since the loop's (s), lateness


class Status:
    """The status block over a shared-memory buffer (zeroed when ``create``).

    ``rec`` is the whole record; ``f`` has a view per field — a 1-element array for a number
    (``status.f.ticks[0] = k``), the vector itself for q, q̇, u_h and the handle — so the loop
    writes with no field look-up. ``snapshot()`` is a consistent-enough copy for the parent.
    """

    def __init__(self, buf, create: bool = False):
        self.rec = np.ndarray((1,), dtype=STATUS, buffer=buf)
        if create:
            self.rec[0] = np.zeros((), STATUS)
        self.f = SimpleNamespace(**{
            name: self.rec[name][0] if STATUS[name].shape else self.rec[name]
            for name in STATUS.names})

    def snapshot(self) -> np.void:
        return self.rec[0].copy()

    def set_fault(self, message: str | None) -> None:
        data = np.frombuffer((message or "").encode("utf-8")[: FAULT_BYTES - 1], np.uint8)
        self.f.fault[: len(data)] = data
        self.f.fault[len(data)] = 0
        self.f.fault_seq[0] += 1

    def fault(self) -> str | None:
        return fault_text(self.f.fault)

    def release(self) -> None:
        """Drop the views (before the shared memory is closed)."""
        self.rec = self.f = None


def fault_text(raw: np.ndarray) -> str | None:
    data = bytes(raw)
    return data[: data.index(0) if 0 in data else len(data)].decode("utf-8", "replace") or None
