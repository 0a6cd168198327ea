"""The status block that the 1 kHz loop (``hardware.realtime.loop``) and its parent
(``hardware.realtime.process.ControllerProcess``) share, as a named layout (docs/design.md §3).

``STATUS`` is a numpy structured dtype laid over the shared memory; every number is a float64
(one aligned 8-byte store: the other process never reads half of one). The loop writes the live
state every tick; the parent writes the heartbeat and the drag handle. The codes stored in it
are IntEnums: ``State`` (the controller's state), ``Life`` (the child's start-up and end),
``Priority`` (the scheduling it got) and ``FaultKind`` (whose the fault text is). ``TIMING``
names the columns of the per-tick timing ring. ``ControllerStatus`` is what the parent's
``status()`` makes of a snapshot: one typed record, read by the app at 20-60 Hz (never by the
tick).
"""

from __future__ import annotations

import dataclasses
import enum
from types import SimpleNamespace

import numpy as np

N_JOINTS, N_PARAMS = 3, 7  # the OpenWrist and its twin, the wrist family
FAULT_BYTES = 512  # the fault text, UTF-8, NUL-terminated
TIMING_CAPACITY = 4096  # ticks of timing history (≈ 4 s at 1 kHz) for rate and lateness


class State(enum.IntEnum):
    """The controller's state (``ControllerStatus.state``); it prints as its word (``label``:
    "idle", "ramp", "running", "done", "safe", "fault"), the word every message and stored
    event shows."""

    IDLE = 0  # holding its pose, no trial
    RAMP = 1  # a trial's start-up ramp
    RUNNING = 2  # a trial
    DONE = 3  # a trial ended by its duration (back to rest or holding)
    SAFE = 4  # the supervisor's safe state, until re-enabled
    FAULT = 5  # the robot reports a fault, or the loop is gone

    @property
    def label(self) -> str:
        return self.name.lower()

    def __str__(self) -> str:
        return self.label

    def __format__(self, spec: str) -> str:
        return format(self.label, spec)


#: the states in which the robot is stopped until re-enabled (or the loop is gone)
HALTED = frozenset({State.SAFE, State.FAULT})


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


class FaultKind(enum.IntEnum):
    """Whose the fault text is, so that the parent raises the error that means it
    (``lqrl.errors``): a fault of the controller or the machine, of the robot, or a mistake in
    what the caller asked for."""

    CONTROLLER = 0  # ControllerFault
    ROBOT = 1  # RobotFault
    INPUT = 2  # InputError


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
    ("fault_kind", "f8"),  # a FaultKind: whose the fault text is
    ("compiled", "f8"),  # 1 while the controller ticks compiled (``compiled_tick``), 0 in Python
    # written by the parent
    ("parent_hb", "f8"),  # the app's heartbeat (monotonic s)
    ("handle_seq", "f8"), ("handle_valid", "f8"), ("handle", *_VEC),  # the drag handle (rad)
    ("fault", "u1", (FAULT_BYTES,)),
])
#: a tick's start since the loop's (s), its lateness (s) and its work: from its start until its
#: sample is out (s; the tick and the loop's inputs around it)
TIMING = np.dtype([("at", "f8"), ("late", "f8"), ("busy", "f8")])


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

    def set_fault(self, message: str | None, kind: FaultKind = FaultKind.CONTROLLER) -> None:
        data = np.frombuffer((message or "").encode("utf-8")[: FAULT_BYTES - 1], np.uint8)
        self.f.fault[: len(data)] = data
        self.f.fault[len(data)] = 0
        self.f.fault_kind[0] = kind
        self.f.fault_seq[0] += 1

    def fault(self) -> str | None:
        return fault_text(self.f.fault)

    def release(self) -> None:
        """Drop the views (before the shared memory is closed)."""
        self.rec = self.f = None


def fault_text(raw: np.ndarray) -> str | None:
    data = bytes(raw)
    return data[: data.index(0) if 0 in data else len(data)].decode("utf-8", "replace") or None


@dataclasses.dataclass(frozen=True, slots=True, eq=False)  # not compared: it holds arrays
class ControllerStatus:
    """The controller's status as a runner reports it (``ControllerProcess.status()``, the
    in-process runner's, the app's tee): read by the app and the session manager a few tens of
    times a second, never inside the tick.

    A field that a runner does not measure is None (the in-process runner has no loop timing,
    no live pose). The names are the keys the console, the benchmarks and the stored trial
    statistics use.
    """

    state: State = State.IDLE  #: the controller's state (``HALTED``: safe or fault)
    alive: bool = True  #: the loop runs (False: its process is gone, or not started)
    trial_running: bool = False  #: a trial runs (its ramp included)
    fault: str | None = None  #: why the robot is halted, when it is (one line)
    t: float = 0.0  #: the controller's time (s): the trial's t while one runs
    origin: float | None = None  #: monotonic time (s) of the running (or last) trial's t = 0
    rate_hz: float | None = None  #: ticks per second over the last ≈ 4 s
    late_p50_us: float | None = None  #: median lateness of a tick's start (µs)
    late_p99_us: float | None = None  #: 99th percentile of that lateness (µs)
    late_max_us: float | None = None  #: the largest lateness (µs)
    missed: int | None = None  #: deadlines missed since the loop started (late ticks, skips)
    busy_p50_us: float | None = None  #: median of a tick's work, its start to its sample out (µs)
    busy_p99_us: float | None = None  #: 99th percentile of that work (µs)
    #: whether the controller's tick is the compiled one (``hardware.control.compiled_tick``) or
    #: the Python tick of record; None where no loop reports it
    compiled: bool | None = None
    q: np.ndarray | None = None  #: (n,) the last tick's joint angles (rad)
    qd: np.ndarray | None = None  #: (n,) the last tick's joint velocities (rad/s)
    u_h: np.ndarray | None = None  #: (n,) the last tick's human torque estimate (N·m)
    ticks: int | None = None  #: ticks since the loop started
    dt: float | None = None  #: the last tick's measured period (s)
    trials_started: int | None = None  #: trials the loop has started
    lost: int | None = None  #: samples overwritten in the ring before a drain took them
    priority: Priority | None = None  #: the scheduling the loop got
    stalls: int | None = None  #: gaps between ticks over the robot's stall limit
    stall_max_ms: float | None = None  #: the longest such gap (ms)

    @property
    def halted(self) -> bool:
        """The robot is stopped until re-enabled: its safe state, or a fault."""
        return self.state in HALTED

    @property
    def moving(self) -> bool:
        """A trial is under way: ramping or running."""
        return self.state in (State.RAMP, State.RUNNING)

    def timing(self) -> dict:
        """The loop's timing as a trial's statistics store it (the keys that were measured)."""
        return {key: getattr(self, key) for key in TIMING_KEYS if getattr(self, key) is not None}


#: the loop timing a finished trial stores (``ControllerStatus.timing``)
TIMING_KEYS = ("rate_hz", "late_p50_us", "late_p99_us", "late_max_us", "missed")
