"""The parent side of the 1 kHz controller of ``serve`` (docs/design.md §3): ``ControllerProcess``,
the API the app and the session manager use. It starts the child that runs the loop (forked
from a fork server, ``_context``)
(``hardware.realtime.loop``) and talks to it through shared memory — the sample ring
(``hardware.realtime.ring``)
that ``drain()`` empties, the status block (``hardware.realtime.status``) and a ring of per-tick
timing from which ``status()`` computes rate and lateness, none of which ever makes the loop
wait — and a pipe of commands (start, abort, estop, reenable, stop).

Safety: ``hardware.safety.supervisor.Supervisor`` in the child, with the monotonic clock (a stalled
tick
beyond the robot's ``stall_limit``, lost heartbeat > 250 ms once the app has sent one, e-stop);
the safe state holds until ``reenable()``. ``stop()`` always leaves the robot safe (disabled;
on the OpenWrist the Q8-USB watchdog also cuts the amplifiers if the process dies).

The parent owns the child's life. The child ignores the terminal's SIGINT from its first
instruction — it is started with SIGINT blocked (a blocked mask survives fork and exec, and
Python leaves a blocked signal alone: the fork server is started by the first controller's
start, inside that block, so it and every child forked from it have SIGINT blocked) and then
sets it to SIG_IGN — so Ctrl-C reaches only the
parent, which stops the child with a "stop" command; the child also stops when its parent is
gone. The shared memory is owned by one object (``_Shared``) whose lock every access in the
parent holds: it is unmapped only once no thread is inside, and a thread that comes later finds
it closed.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import threading
import time
import weakref

import numpy as np

from hardware.control.samples import from_rows, row_width
from hardware.control.trial import TrialSpec, build_family, build_strategy
from hardware.realtime.children import fork_context, sigint_blocked
from hardware.realtime.loop import LoopConfig, child_main
from hardware.realtime.ring import Ring
from hardware.realtime.status import (
    HALTED,
    N_JOINTS,
    N_PARAMS,
    STATUS,
    TIMING,
    TIMING_CAPACITY,
    ControllerStatus,
    FaultKind,
    Life,
    Priority,
    State,
    Status,
    fault_text,
)
from hardware.robots import owparams
from lqrl.errors import ControllerFault, InputError, RobotFault

#: the error a child's start-up fault raises in the parent, by whose it is
_RAISES = {FaultKind.CONTROLLER: ControllerFault, FaultKind.ROBOT: RobotFault,
           FaultKind.INPUT: InputError}


class _Shared:
    """The parent's shared memory — status block, sample ring, timing ring — and the one lock
    around every access to it.

    ``with shared as mem:`` holds the lock; ``mem`` is the object, or None once it is closed.
    ``close()`` takes the same lock, so it unmaps only when no thread is inside, and every
    later access finds it closed: no reader can outlive the mapping (a read of an unmapped
    block is a segmentation fault, not an exception).
    """

    def __init__(self, width: int, capacity: int):
        from multiprocessing import shared_memory

        self._lock = threading.Lock()
        self.open = False
        self.ring = self.timing = None
        self.shm = shared_memory.SharedMemory(create=True, size=STATUS.itemsize)
        self.status = Status(self.shm.buf, create=True)
        try:
            self.ring = Ring.create(width, capacity)
            self.timing = Ring.create(len(TIMING.names), TIMING_CAPACITY)
        except BaseException:
            self._unmap()
            raise
        self.open = True

    def __enter__(self):
        self._lock.acquire()
        return self if self.open else None

    def __exit__(self, *exc) -> None:
        self._lock.release()

    def close(self) -> None:
        with self._lock:
            if self.open:
                self.open = False
                self._unmap()

    def _unmap(self) -> None:
        for ring in (self.ring, self.timing):
            if ring is not None:
                ring.close()
        self.status.release()
        self.shm.close()
        try:
            self.shm.unlink()
        except FileNotFoundError:
            pass  # already removed (the child's exit, or an earlier close)


#: what the fork server imports once, before it forks the first controller: the loop and what
#: it builds for the twin (its robot, supervisor, people, controller and strategies' kernels)
PRELOAD = ["hardware.realtime.loop", "hardware.robots.factory", "hardware.safety.supervisor",
           "person.models", "hardware.control.controller", "hardware.control.motion"]


def _context():
    """The way the child is started: forked from the process's fork server, which imports
    ``PRELOAD`` once, where the platform has one, else spawned
    (``hardware.realtime.children.fork_context``): a recorder's restart or a test's next
    controller then starts in milliseconds, without the 1.5 s of imports of a spawned one."""
    return fork_context(PRELOAD)


class _Fd:
    """One of this process's file descriptors, given to the child as its own when it starts
    (``multiprocessing.reduction.DupFd``, which both ways of starting it carry)."""

    def __init__(self, fd: int):
        self.fd = fd

    def __reduce__(self):
        return _Fd._received, (mp.reduction.DupFd(self.fd),)

    @staticmethod
    def _received(dup) -> int:
        return dup.detach()


def _spawn(proc) -> None:
    """Start the child with SIGINT blocked (``hardware.realtime.children``) for the moment of the
    fork: the child (and the fork server, which the first start launches) inherits the blocked
    mask across fork and exec, so a Ctrl-C while it is still bootstrapping (before any of its
    code runs) cannot interrupt it either. Works from any thread (the recorder restarts
    controllers), unlike ``signal.signal``."""
    with sigint_blocked():
        proc.start()


class ControllerProcess:
    """The 1 kHz controller of ``serve`` in its own process (see the module docstring).

    robot: "twin" or "openwrist"; participant: "spring" (the browser drag, twin only),
    "realistic" (a simulated person, twin only) or "none" (a real person). robot_options go
    to the robot (e.g. the OpenWrist's ``offsets`` from an earlier calibration: without them
    it calibrates at start), safety_options to ``hardware.safety.supervisor.Supervisor``; end:
    "rest"
    (back to ``rest`` after a trial) or "hold"; priority: ask for real-time scheduling;
    cancel: a ``threading.Event`` (serve's stop) that makes a ``start()`` in progress give up.

    A ``study.session.Runner``, paced: its loop keeps real time and measures its own timing.
    """

    paced = True

    def __init__(self, robot: str = "twin", *, participant: str = "spring", seed: int = 0,
                 period: float = 1e-3, spin: float = 3e-4, end: str = "rest",
                 rest=(0.0, 0.0, 0.0), ring_seconds: float = 10.0,
                 robot_options: dict | None = None, priority: bool = True,
                 safety_options: dict | None = None, cancel: threading.Event | None = None):
        if robot not in ("twin", "openwrist"):
            raise InputError(f"unknown robot {robot!r}; choose 'twin' or 'openwrist'")
        if participant not in ("spring", "realistic", "none"):
            raise InputError(
                f"unknown participant {participant!r}; choose 'spring', 'realistic' or 'none'")
        if robot == "openwrist" and participant != "none":
            raise InputError("on the OpenWrist the participant is a person: use participant='none'")
        if end not in ("rest", "hold"):
            raise InputError(f"end must be 'rest' or 'hold', got {end!r}")
        if not 1e-4 <= period <= 0.1:
            raise InputError(f"period must be between 0.1 ms and 100 ms, got {period} s")
        self.cfg = LoopConfig(robot, participant, int(seed), float(period), float(spin), end,
                           tuple(float(v) for v in rest), dict(robot_options or {}),
                           bool(priority), dict(safety_options or {}))
        self.limits = owparams.LIMITS
        self.n_joints, self.n_params = N_JOINTS, N_PARAMS
        self._capacity = max(1000, int(ring_seconds / period))
        self._cancel = cancel
        self._send_lock = threading.Lock()
        self._proc = None
        self._conn = None
        self._mem: _Shared | None = None
        self._finalizer = None
        #: after ``stop()``: whether the child confirmed that it released (disabled) the robot
        self.released: bool | None = None

    # -- life ------------------------------------------------------------------------------
    def start(self, timeout: float = 60.0) -> None:
        """Start the loop's process and wait until it ticks. Its standard output and error are
        this process's as they are now (as a spawned child's would be, also when it is forked
        from a fork server started earlier). If it cannot, the child's reason is raised as
        whose it is: ``RobotFault`` (the robot or its card), ``InputError`` (a bad option) or
        ``ControllerFault`` (the process crashed, or did not start in time).

        The first start after an install may compile the numba kernels in the child (a few
        seconds, more on a loaded machine): the timeout leaves room for that. A set ``cancel``
        event ends the wait at once (the child is stopped, ControllerFault)."""
        if self._proc is not None:
            return
        if self._cancel is not None and self._cancel.is_set():
            raise ControllerFault("the controller was not started: serve is stopping")
        ctx = _context()
        mem = self._mem = _Shared(row_width(N_JOINTS, N_PARAMS), self._capacity)
        reader, writer = ctx.Pipe(duplex=False)
        self._conn = writer
        self._proc = ctx.Process(
            target=child_main, name="lqrl-controller",
            args=(self.cfg, reader, mem.shm.name, mem.ring.name, self._capacity,
                  mem.timing.name, _Fd(1), _Fd(2)), daemon=True)
        self._finalizer = weakref.finalize(self, _cleanup, self._proc, self._conn,
                                           self._send_lock, mem)
        _spawn(self._proc)
        reader.close()  # the child's end
        deadline = time.monotonic() + timeout
        reason, error = None, ControllerFault
        while reason is None:
            with mem as m:
                life, ticks = (m.status.f.life[0], m.status.f.ticks[0]) if m else (Life.FAILED, 0)
                fault = m.status.fault() if m else None
                kind = FaultKind(int(m.status.f.fault_kind[0])) if m else FaultKind.CONTROLLER
            if life == Life.TICKING and ticks >= 1:
                break
            if self._cancel is not None and self._cancel.is_set():
                reason = "the controller's start was cancelled: serve is stopping"
            elif life < 0 or not self._proc.is_alive() or time.monotonic() > deadline:
                reason = fault or "the controller process did not start in time"
                error = _RAISES[kind] if fault else ControllerFault
            else:
                time.sleep(0.005)
        if reason is not None:
            self.stop()
            raise error(reason)

    def stop(self) -> None:
        """End the loop; the robot is left disabled (safe). Safe to call more than once, from
        any thread, while other threads still read: they find the process stopped."""
        with self._send_lock:  # no command is sent from now on
            self._proc = None
        if self._finalizer is not None and self._finalizer.alive:
            self.released = self._finalizer()

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()

    # -- commands --------------------------------------------------------------------------
    def _send(self, *msg) -> None:
        with self._send_lock:
            if self._proc is None:
                raise ControllerFault("the controller is not running: start() it first")
            try:
                self._conn.send(msg)
            except (BrokenPipeError, OSError):
                raise ControllerFault("the controller process has stopped") from None

    def start_trial(self, spec: TrialSpec) -> None:
        """Start a trial (its strategy is built here: bad specs fail in the caller)."""
        family = build_family(spec)
        if family.n_joints != N_JOINTS or family.n_params != N_PARAMS:
            raise InputError(f"the {self.cfg.robot} runs 3-joint, 7-parameter trajectories; "
                             f"family {spec.family!r} has {family.n_joints} and "
                             f"{family.n_params}")
        if abs(spec.dt - self.cfg.period) > 1e-12:
            raise InputError(f"trial dt {spec.dt} s differs from the loop's period "
                             f"{self.cfg.period} s")
        strategy = build_strategy(spec)
        state = self.status().state
        if state in HALTED:
            raise InputError(f"the robot is in its {state} state: re-enable it first")
        self._send("start", spec, strategy)

    def abort_trial(self) -> None:
        self._send("abort")

    def estop(self) -> None:
        self._send("estop")

    def reenable(self) -> None:
        self._send("reenable")

    def _memory(self):
        """``with self._memory() as mem`` — the shared memory under its lock, None if closed."""
        return self._mem if self._mem is not None else contextlib.nullcontext()

    def heartbeat(self) -> None:
        with self._memory() as mem:
            if mem is not None:
                mem.status.f.parent_hb[0] = time.monotonic()

    def set_handle(self, q) -> None:
        """The drag handle (rad, one angle per joint; NaN for a joint not held), or None when the
        participant lets go."""
        if q is not None:
            q = np.asarray(q, dtype=float)
            if q.shape != (N_JOINTS,) or np.any(np.isinf(q)):
                raise InputError(f"handle must be {N_JOINTS} angles in rad (NaN: not held), "
                                 f"got {q!r}")
        with self._memory() as mem:
            if mem is None:
                return
            f = mem.status.f
            if q is None:
                f.handle_valid[0] = 0.0
            else:
                f.handle[:] = q
                f.handle_valid[0] = 1.0
            f.handle_seq[0] += 1

    # -- outputs ---------------------------------------------------------------------------
    def drain(self) -> np.ndarray:
        """The trial samples written since the last drain (``sample_dtype(3, 7)``)."""
        rows = None
        with self._memory() as mem:
            if mem is not None:
                rows = mem.ring.drain()
        if rows is None:
            rows = np.empty((0, row_width(N_JOINTS, N_PARAMS)))
        return from_rows(rows, N_JOINTS, N_PARAMS)

    @property
    def lost(self) -> int:
        """Samples the reader was too slow to take (overwritten in the ring)."""
        return 0 if self._mem is None else self._mem.ring.lost

    @property
    def pid(self) -> int | None:
        """The controller process's id once started (None before)."""
        return None if self._proc is None else self._proc.pid

    def status(self) -> ControllerStatus:
        """The loop's state, timing and live pose (``ControllerStatus``, every field measured;
        before ``start()`` and after ``stop()``: idle and not alive). ``origin`` is the
        monotonic time of the running (or last) trial's t = 0, so a sample's tick is origin + t
        (it moves on at a STALLED sample when a simulated robot's time paused); ``stalls`` are
        the gaps over the robot's stall limit (10 ms)."""
        with self._memory() as mem:
            if mem is not None:
                v = mem.status.snapshot()
                timing = mem.timing.latest(TIMING_CAPACITY)
        if mem is None:
            return ControllerStatus(alive=False, rate_hz=0.0, late_p50_us=0.0, late_p99_us=0.0,
                                    late_max_us=0.0, missed=0)
        timing = np.ascontiguousarray(timing).view(TIMING)[:, 0]
        if len(timing) >= 2 and timing["at"][-1] > timing["at"][0]:
            rate = (len(timing) - 1) / (timing["at"][-1] - timing["at"][0])
            late = timing["late"] * 1e6
            p50, p99 = np.percentile(late, [50, 99])
            lmax = float(late.max())
            busy50, busy99 = np.percentile(timing["busy"] * 1e6, [50, 99])
        else:
            rate = p50 = p99 = lmax = busy50 = busy99 = 0.0
        proc = self._proc
        alive = bool(proc is not None and proc.is_alive() and v["life"] == Life.TICKING
                     and time.monotonic() - v["loop_beat"] < 0.5)
        trial_running = bool(v["trial_running"]) and alive
        state = State(int(v["state"]))
        if not alive and v["life"] != Life.BOOTING:
            state = State.FAULT
        fault = fault_text(v["fault"])
        if not alive and proc is not None and fault is None:
            fault = "the controller process is not running"
        return ControllerStatus(
            state=state, alive=alive, trial_running=trial_running,
            fault=fault if state in HALTED else None, t=float(v["t"]),
            origin=float(v["origin"]), rate_hz=float(rate), late_p50_us=float(p50),
            late_p99_us=float(p99), late_max_us=lmax, missed=int(v["missed"]),
            busy_p50_us=float(busy50), busy_p99_us=float(busy99),
            compiled=bool(v["compiled"]), q=v["q"],
            qd=v["qd"], u_h=v["u_h"], ticks=int(v["ticks"]), dt=float(v["dt"]),
            trials_started=int(v["trial_seq"]), lost=self.lost,
            priority=Priority(int(v["priority"])), stalls=int(v["stalls"]),
            stall_max_ms=1e3 * float(v["stall_max"]))


def _cleanup(proc, conn, send_lock, mem: _Shared) -> bool:
    """Stop the child (it disables the robot on its way out), then free the shared memory once
    no thread reads it. Returns whether the child confirmed it released the robot."""
    with send_lock:
        try:
            conn.send(("stop",))
        except (BrokenPipeError, OSError):
            pass  # the pipe is closed: the child is gone or going; the join below settles it
    with mem as m:
        booting = m is not None and m.status.f.life[0] == Life.BOOTING  # it reads no command
    if proc.pid is not None:  # it was started
        if not booting:
            proc.join(3.0)
        if proc.is_alive():  # still starting, or it does not answer: end it (on the OpenWrist,
            proc.terminate()  # once opened, the Q8-USB watchdog cuts the amplifiers)
            proc.join(2.0)
        if proc.is_alive():
            proc.kill()
            proc.join(1.0)
    with send_lock:
        conn.close()
    with mem as m:
        released = m is not None and m.status.f.released[0] == 1.0
    mem.close()
    return released
