"""The 1 kHz controller in its own process, for ``serve`` (DESIGN.md §3).

``ControllerProcess`` (the parent side, used by the app and the session manager) spawns a child
process that owns the robot and runs ``hardware.controller.Controller.tick`` at 1 kHz:

- timing: hybrid wait — sleep until ``spin`` s before the deadline, then spin; the tick gets the
  measured dt; a tick starting more than half a period late is LATE (a missed deadline) and
  counted, and when the loop falls a whole period behind it re-anchors instead of bursting;
- out: every trial tick's sample row goes into a shared-memory ring (``hardware.ring``) that
  ``drain()`` empties; the live pose, counters and state sit in a shared status block and the
  per-tick timing in a second ring, from which ``status()`` computes rate and lateness — none
  of these ever makes the loop wait;
- in: commands (start, abort, e-stop, re-enable, stop) through a pipe polled once per tick; the
  heartbeat and the drag handle are plain values in the status block;
- a trial's life: start-up ramp (``spec.ramp``), the task, then the end — back to rest along a
  minimum-jerk path (``end="rest"``) or hold where it is (``end="hold"``); ``abort_trial`` ends
  it at the next tick; any safety trip ends it too. Between trials the robot holds its pose.
- safety: ``hardware.safety.Supervisor`` with the monotonic clock (a stalled tick beyond the
  robot's ``stall_limit``, lost heartbeat > 250 ms once the app has sent one, e-stop); the safe
  state holds until ``reenable()``. ``stop()`` always leaves the robot safe (disabled; on the
  OpenWrist the Q8-USB watchdog also cuts the amplifiers if the process dies);
- stalls: a gap between ticks longer than a physical robot allows (``Robot.stall_limit``,
  10 ms) is counted (status ``stalls``, ``stall_max_ms``) and flags the next sample STALLED;
  on a simulated robot its time pauses over the gap — the twin and the trial clock advance one
  period, so the twin does not move while the loop does not run — and the supervisor trips only
  beyond the twin's own, longer limit; the OpenWrist trips at 10 ms.

The parent owns the child's life (DESIGN.md §3). The child ignores the terminal's SIGINT from
its first instruction — it is spawned with SIGINT blocked (a blocked mask survives fork and
exec, and Python leaves a blocked signal alone) and then sets it to SIG_IGN — so Ctrl-C reaches
only the parent, which stops the child with a "stop" command. The child also stops when its
parent is gone (checked once a second, against the parent's pid it was given). The shared
memory is owned by one object (``_Shared``) whose lock every access in the parent holds: it is
unmapped only once no thread is inside, and a thread that comes later finds it closed.
"""

from __future__ import annotations

import contextlib
import gc
import math
import multiprocessing as mp
import os
import signal
import threading
import time
import traceback
import weakref
from dataclasses import dataclass, field

import numpy as np

from hardware import owparams
from hardware.ring import Ring
from hardware.robot import Robot, RobotState
from hardware.samples import LATE, STALLED, from_rows, row_slices, row_width
from hardware.sim import SimulatedRobot
from hardware.trial import TrialSpec, build_family, build_strategy
from lqrl.errors import InputError

STATES = ("idle", "ramp", "running", "done", "safe", "fault")
N_JOINTS, N_PARAMS = 3, 7  # the OpenWrist and its twin, the wrist family

# the status block: float64 slots, then the fault text
(LOOP_BEAT, TICKS, MISSED, STATE, TRIAL_RUNNING, T, Q, QD, U_H) = (0, 1, 2, 3, 4, 5, 6, 9, 12)
(FAULT_SEQ, PARENT_HB, HANDLE_SEQ, HANDLE_VALID, HANDLE, STARTED, DT, TRIAL_SEQ, PRIORITY) = (
    15, 16, 17, 18, 19, 22, 23, 24, 25)
(STALLS, STALL_MAX, RELEASED) = (26, 27, 28)
_SLOTS = 32
_FAULT_BYTES = 512
_STATS_CAPACITY = 4096  # ticks of timing history (≈ 4 s at 1 kHz) for rate and lateness


@dataclass
class _Config:
    robot: str
    participant: str
    seed: int
    period: float
    spin: float
    end: str
    rest: tuple
    robot_options: dict = field(default_factory=dict)
    priority: bool = True
    safety_options: dict = field(default_factory=dict)
    parent: int = 0  # the parent's pid: the child stops when it is gone


def _make_robot(cfg: _Config):
    if cfg.robot == "twin":
        from hardware.twin import OpenWristTwin

        return OpenWristTwin(seed=cfg.seed, dt=cfg.period, **cfg.robot_options)
    if cfg.robot == "openwrist":
        from hardware.openwrist import OpenWrist

        robot = OpenWrist(**cfg.robot_options)
        robot.open()
        if not robot.calibrated:  # no offsets given: find them at the hard stops
            robot.calibrate()
        return robot
    raise InputError(f"unknown robot {cfg.robot!r}; choose 'twin' or 'openwrist'")


def _make_participant(cfg: _Config):
    from hardware.participants import RealisticParticipant, VirtualSpringParticipant

    if cfg.participant == "none":
        return None
    if cfg.participant == "spring":
        return VirtualSpringParticipant()
    if cfg.participant == "realistic":
        return RealisticParticipant(seed=cfg.seed, dt=cfg.period)
    raise InputError(
        f"unknown participant {cfg.participant!r}; choose 'spring', 'realistic' or 'none'")


class _Status:
    """The shared status block (both sides)."""

    def __init__(self, shm):
        self.shm = shm
        self.v = np.ndarray((_SLOTS,), dtype=np.float64, buffer=shm.buf)
        self.text = np.ndarray((_FAULT_BYTES,), dtype=np.uint8, buffer=shm.buf,
                               offset=8 * _SLOTS)

    def set_fault(self, message: str | None) -> None:
        data = (message or "").encode("utf-8")[: _FAULT_BYTES - 1]
        self.text[: len(data)] = np.frombuffer(data, dtype=np.uint8)
        self.text[len(data)] = 0
        self.v[FAULT_SEQ] += 1

    def fault(self) -> str | None:
        raw = bytes(self.text)
        text = raw[: raw.index(0)] if 0 in raw else raw
        return text.decode("utf-8", "replace") or None


# --------------------------------------------------------------------------------------------
# the child: the loop


class _Loop:
    def __init__(self, cfg: _Config, conn, status: _Status, ring: Ring, stats: Ring):
        from hardware.safety import Supervisor

        self.cfg, self.conn, self.status, self.ring, self.stats = cfg, conn, status, ring, stats
        self.period = cfg.period
        self.robot = _make_robot(cfg)
        self.participant = _make_participant(cfg)
        self.sup = Supervisor(self.robot, clock=time.monotonic, **cfg.safety_options)
        #: a simulated robot's time pauses over a stall (see the module docstring)
        self.simulated = isinstance(self.robot, SimulatedRobot)
        sl = row_slices(N_JOINTS, N_PARAMS)
        self.i_flags, self.i_late = sl["flags"].start, sl["late"].start
        self.s_q, self.s_qd, self.s_uh = sl["q"], sl["qd"], sl["u_h"]
        self.mode = "idle"  # idle | trial | done
        self.trial_end = math.inf
        self.hb_seen = 0.0
        self.handle_seq = -1.0
        self.stop = False
        gc.collect()
        gc.freeze()  # what exists now is never scanned again: short collections in the loop
        self.robot.enable()
        self.ctrl = None
        self.ctrl = self._hold(self._pose(), 0.0)
        self.t0 = time.monotonic()

    # -- controllers -----------------------------------------------------------------------
    def _pose(self) -> np.ndarray:
        q = self.robot.read().q
        return q if np.all(np.isfinite(q)) else np.zeros(N_JOINTS)

    def _hold(self, goal, duration):
        from hardware.controller import Controller
        from hardware.motion import GoTo

        start = self._pose()
        s = GoTo(start, goal, duration)
        c = Controller(self.robot, s, correct=s.family, theta_star=s._theta(goal),
                       participant=self.participant, supervisor=self.sup, dt=self.period)
        c.fresh = self.ctrl is None  # the world keeps moving across controllers
        return c

    def _end_trial(self, now: float, mode: str) -> None:
        if self.cfg.end == "rest":
            self.ctrl = self._hold(np.asarray(self.cfg.rest, dtype=float), 2.0)
        else:
            self.ctrl = self._hold(self._pose(), 0.0)
        self.ctrl_t0 = now
        self.mode = mode
        self.trial_end = math.inf
        # the state first: a reader never sees the trial over while the state says running
        self.status.v[STATE] = self._state(0.0)
        self.status.v[TRIAL_RUNNING] = 0.0

    def _state(self, t: float) -> int:
        """The status's state code (``STATES``) at trial time t."""
        if self.sup.safe:
            return 5 if self.robot.state is RobotState.FAULT else 4
        if self.mode == "trial":
            return 1 if t < self.ctrl.ramp else 2
        return 3 if self.mode == "done" else 0

    # -- commands --------------------------------------------------------------------------
    def _command(self, msg, now: float) -> None:
        from hardware.controller import Controller

        kind = msg[0]
        if kind == "start":
            _, spec, strategy = msg
            if self.sup.safe:
                self.status.set_fault(
                    f"{self.sup.fault} — the trial was not started: re-enable first")
                return
            self.ctrl = Controller(
                self.robot, strategy, correct=build_family(spec), theta_star=spec.theta_star,
                participant=self.participant, supervisor=self.sup, ramp=spec.ramp,
                interaction_threshold=spec.interaction_threshold, dt=self.period)
            self.ctrl.fresh = False
            self.ctrl_t0 = now
            self.trial_end = spec.duration
            self.mode = "trial"
            self.status.v[TRIAL_RUNNING] = 1.0
            self.status.v[TRIAL_SEQ] += 1
        elif kind == "abort":
            if self.mode == "trial":
                self._end_trial(now, "idle")
        elif kind == "estop":
            self.sup.estop(now - self.t0)
        elif kind == "reenable":
            try:
                self.sup.reenable(self.robot.read())
            except InputError as exc:
                self.status.set_fault(str(exc))
                return
            self.status.set_fault(None)
            # hold where it is, or bring a joint left beyond a soft limit back inside
            pose = self._pose()
            goal = np.clip(pose, self.sup.q_lo, self.sup.q_hi)
            self.ctrl = self._hold(goal, 2.0 if np.any(goal != pose) else 0.0)
            self.ctrl_t0 = now
            self.mode = "idle"
        elif kind == "stop":
            self.stop = True

    # -- the loop --------------------------------------------------------------------------
    def run(self) -> None:
        period, spin = self.period, self.cfg.spin
        v = self.status.v
        conn, ring, stats = self.conn, self.ring, self.stats
        mono, sleep = time.monotonic, time.sleep
        parent = self.cfg.parent
        stall_gap, pause = Robot.stall_limit, self.simulated
        next_t = mono() + period
        prev = next_t - period
        self.ctrl_t0 = next_t
        fault_shown = None
        k = 0
        stat = np.zeros(2)
        v[LOOP_BEAT] = mono()
        v[STARTED] = 1.0
        while not self.stop:
            # -- hybrid wait: sleep most of the period, spin the rest
            remaining = next_t - mono()
            if remaining > spin:
                sleep(remaining - spin)
            while mono() < next_t:
                pass
            start = mono()
            late = start - next_t
            dt = start - prev
            prev = start
            stalled = dt > stall_gap
            if stalled:
                v[STALLS] += 1
                v[STALL_MAX] = max(v[STALL_MAX], dt)
                if pause:  # the simulated world waits for the loop: one period passes
                    self.ctrl_t0 += dt - period
                    dt = period
            # -- inputs that never block (the heartbeat first: a re-enable may follow it)
            hb = v[PARENT_HB]
            if hb != self.hb_seen:
                self.hb_seen = hb
                self.sup.heartbeat(hb)
            while conn.poll():
                self._command(conn.recv(), start)
            if self.participant is not None and v[HANDLE_SEQ] != self.handle_seq:
                self.handle_seq = v[HANDLE_SEQ]
                handle = v[HANDLE:HANDLE + 3].copy() if v[HANDLE_VALID] else None
                if hasattr(self.participant, "set_handle"):
                    self.participant.set_handle(handle)
            # -- the trial's life
            t = start - self.ctrl_t0
            if self.mode == "trial" and t >= self.trial_end - 0.5 * period:
                self._end_trial(start, "done")
                t = 0.0
            row = self.ctrl.tick(t, dt)
            missed = late > 0.5 * period
            if self.mode == "trial":
                row[self.i_late] = late
                if missed or stalled:
                    row[self.i_flags] = (int(row[self.i_flags]) | (LATE if missed else 0)
                                         | (STALLED if stalled else 0))
                ring.push(row)
            robot_fault = self.robot.state is RobotState.FAULT
            if robot_fault and not self.sup.safe:  # e.g. an amplifier fault line
                self.sup.trip(getattr(self.robot, "fault", None) or "the robot reports a fault",
                              t)
            if self.sup.safe and self.mode == "trial":
                self._end_trial(start, "idle")
            # -- status
            if self.sup.safe:
                if self.sup.fault != fault_shown:
                    fault_shown = self.sup.fault
                    self.status.set_fault(fault_shown)
            else:
                fault_shown = None
            v[STATE] = self._state(t)
            v[T] = t
            v[Q:Q + 3] = row[self.s_q]
            v[QD:QD + 3] = row[self.s_qd]
            v[U_H:U_H + 3] = row[self.s_uh]
            v[DT] = dt
            stat[0] = start - self.t0
            stat[1] = late
            stats.push(stat)
            if missed:
                v[MISSED] += 1
            k += 1
            v[TICKS] = k
            v[LOOP_BEAT] = start
            # -- the next deadline; fell a whole period behind: re-anchor, never burst
            next_t += period
            now = mono()
            if now - next_t > period:
                skipped = int((now - next_t) / period)
                v[MISSED] += skipped
                next_t += skipped * period
            if k % 1000 == 0:
                if os.getppid() != parent:  # the app is gone (also if it died during start-up)
                    break
                gc.collect(0)


def realtime_priority() -> str:
    """Ask the OS to run this process ahead of ordinary ones: SCHED_FIFO at a low real-time
    priority if allowed, else the highest nice level allowed. Returns what it got."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
        return "SCHED_FIFO 10"
    except (AttributeError, PermissionError, OSError):
        pass
    for nice in (-20, -10, -5):
        try:
            os.setpriority(os.PRIO_PROCESS, 0, nice)
            return f"nice {nice}"
        except (AttributeError, PermissionError, OSError):
            continue
    return "normal"


def _child_main(cfg: _Config, conn, status_name: str, ring_name: str, ring_capacity: int):
    from multiprocessing import shared_memory

    # spawned with SIGINT blocked (``_spawn``); ignored too, so nothing can ever unblock it: the
    # terminal's Ctrl-C is the parent's to handle, and the parent stops this process
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    shm = shared_memory.SharedMemory(name=status_name)
    status = _Status(shm)
    ring = stats = loop = None
    try:
        ring = Ring.attach(ring_name, row_width(N_JOINTS, N_PARAMS), ring_capacity)
        stats = Ring.attach(status_name + "_t", 2, _STATS_CAPACITY)
        loop = _Loop(cfg, conn, status, ring, stats)
        if cfg.priority:
            status.v[PRIORITY] = {"SCHED_FIFO 10": 2.0, "normal": 0.0}.get(
                realtime_priority(), 1.0)
        loop.run()
    except BaseException as exc:  # the loop is over: say why, leave the robot safe
        message = str(exc) if isinstance(exc, InputError) else (
            f"controller crashed: {type(exc).__name__}: {exc}")
        status.set_fault(message)
        status.v[STATE] = 5
        if status.v[STARTED] == 0:
            status.v[STARTED] = -1.0
        if not isinstance(exc, InputError):
            traceback.print_exc()
    finally:
        if loop is not None:
            try:
                loop.robot.close()
                status.v[RELEASED] = 1.0  # the parent reports the robot safe on this
            except Exception:
                traceback.print_exc()
        status.v[TRIAL_RUNNING] = 0.0
        status.v[STARTED] = -2.0 if status.v[STARTED] == 1.0 else status.v[STARTED]
        for r in (ring, stats):
            if r is not None:
                r.close()
        status.v = status.text = None
        try:
            shm.close()
        except BufferError:  # a traceback still holds a view; the process ends anyway
            pass


# --------------------------------------------------------------------------------------------
# the parent: the API the app and the session manager use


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
        self.ring = self.stats = None
        self.shm = shared_memory.SharedMemory(create=True, size=8 * _SLOTS + _FAULT_BYTES)
        self.status = _Status(self.shm)
        try:
            self.status.v[:] = 0.0
            self.status.text[:] = 0
            self.ring = Ring.create(width, capacity)
            self.stats = Ring.create(2, _STATS_CAPACITY, name=self.shm.name + "_t")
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
        for ring in (self.ring, self.stats):
            if ring is not None:
                ring.close()
        self.status.v = self.status.text = None
        self.shm.close()
        try:
            self.shm.unlink()
        except FileNotFoundError:
            pass


def _spawn(proc) -> None:
    """Start the child with SIGINT blocked in this thread for the moment of the fork: the child
    inherits the blocked mask across exec, so a Ctrl-C while it is still bootstrapping (before
    any of its code runs) cannot interrupt it either. Works from any thread (the recorder
    restarts controllers), unlike ``signal.signal``."""
    before = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        proc.start()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


class ControllerProcess:
    """The 1 kHz controller of ``serve`` in its own process (see the module docstring).

    robot: "twin" or "openwrist"; participant: "spring" (the browser drag, twin only),
    "realistic" (a simulated person, twin only) or "none" (a real person). robot_options go
    to the robot (e.g. the OpenWrist's ``offsets`` from an earlier calibration: without them
    it calibrates at start), safety_options to ``hardware.safety.Supervisor``; end: "rest"
    (back to ``rest`` after a trial) or "hold"; priority: ask for real-time scheduling;
    cancel: a ``threading.Event`` (serve's stop) that makes a ``start()`` in progress give up.
    """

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
        self.cfg = _Config(robot, participant, int(seed), float(period), float(spin), end,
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
        """Spawn the loop and wait until it ticks (InputError with its reason if it cannot).

        The first start after an install may compile the numba kernels in the child (a few
        seconds, more on a loaded machine): the timeout leaves room for that. A set ``cancel``
        event ends the wait at once (the child is stopped, InputError)."""
        if self._proc is not None:
            return
        if self._cancel is not None and self._cancel.is_set():
            raise InputError("the controller was not started: serve is stopping")
        ctx = mp.get_context("spawn")
        mem = self._mem = _Shared(row_width(N_JOINTS, N_PARAMS), self._capacity)
        self.cfg.parent = os.getpid()
        reader, writer = ctx.Pipe(duplex=False)
        self._conn = writer
        self._proc = ctx.Process(
            target=_child_main, name="lqrl-controller",
            args=(self.cfg, reader, mem.shm.name, mem.ring.name, self._capacity), daemon=True)
        self._finalizer = weakref.finalize(self, _cleanup, self._proc, self._conn,
                                           self._send_lock, mem)
        _spawn(self._proc)
        reader.close()  # the child's end
        deadline = time.monotonic() + timeout
        reason = None
        while reason is None:
            with mem as m:
                started, ticks = (m.status.v[STARTED], m.status.v[TICKS]) if m else (-1, 0)
                fault = m.status.fault() if m else None
            if started == 1.0 and ticks >= 1:
                break
            if self._cancel is not None and self._cancel.is_set():
                reason = "the controller's start was cancelled: serve is stopping"
            elif started < 0 or not self._proc.is_alive() or time.monotonic() > deadline:
                reason = fault or "the controller process did not start in time"
            else:
                time.sleep(0.005)
        if reason is not None:
            self.stop()
            raise InputError(reason)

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
                raise InputError("the controller is not running: start() it first")
            try:
                self._conn.send(msg)
            except (BrokenPipeError, OSError):
                raise InputError("the controller process has stopped") from None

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
        state = self.status()["state"]
        if state in ("safe", "fault"):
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
                mem.status.v[PARENT_HB] = time.monotonic()

    def set_handle(self, q) -> None:
        """The drag handle (rad, one angle per joint), or None when the participant lets go."""
        if q is not None:
            q = np.asarray(q, dtype=float)
            if q.shape != (N_JOINTS,) or not np.all(np.isfinite(q)):
                raise InputError(f"handle must be {N_JOINTS} finite angles in rad, got {q!r}")
        with self._memory() as mem:
            if mem is None:
                return
            v = mem.status.v
            if q is None:
                v[HANDLE_VALID] = 0.0
            else:
                v[HANDLE:HANDLE + 3] = q
                v[HANDLE_VALID] = 1.0
            v[HANDLE_SEQ] += 1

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

    def status(self) -> dict:
        """rate_hz, late_p50_us, late_p99_us, late_max_us, missed, state, fault, trial_running,
        t, alive — and the live q, qd, u_h, the tick count, the last measured dt, the samples
        ``lost`` (overwritten before a drain took them), the scheduling ``priority`` and the
        loop's ``stalls`` (gaps over 10 ms) with the longest, ``stall_max_ms``."""
        with self._memory() as mem:
            if mem is not None:
                v = mem.status.v.copy()
                timing = mem.stats.latest(_STATS_CAPACITY)
                fault = mem.status.fault()
        if mem is None:
            return {"state": "idle", "alive": False, "trial_running": False, "fault": None,
                    "rate_hz": 0.0, "late_p50_us": 0.0, "late_p99_us": 0.0,
                    "late_max_us": 0.0, "missed": 0, "t": 0.0}
        if len(timing) >= 2 and timing[-1, 0] > timing[0, 0]:
            rate = (len(timing) - 1) / (timing[-1, 0] - timing[0, 0])
            late = timing[:, 1] * 1e6
            p50, p99 = np.percentile(late, [50, 99])
            lmax = float(late.max())
        else:
            rate = p50 = p99 = lmax = 0.0
        proc = self._proc
        alive = bool(proc is not None and proc.is_alive() and v[STARTED] == 1.0
                     and time.monotonic() - v[LOOP_BEAT] < 0.5)
        trial_running = bool(v[TRIAL_RUNNING]) and alive
        state = STATES[int(v[STATE])]
        if not alive and v[STARTED] != 0:
            state = "fault"
        if not alive and proc is not None and fault is None:
            fault = "the controller process is not running"
        return {
            "rate_hz": float(rate), "late_p50_us": float(p50), "late_p99_us": float(p99),
            "late_max_us": lmax, "missed": int(v[MISSED]), "state": state,
            "fault": fault if state in ("safe", "fault") else None,
            "trial_running": trial_running, "t": float(v[T]),
            "alive": alive, "q": v[Q:Q + 3], "qd": v[QD:QD + 3],
            "u_h": v[U_H:U_H + 3], "ticks": int(v[TICKS]), "dt": float(v[DT]),
            "trials_started": int(v[TRIAL_SEQ]), "lost": self.lost,
            "priority": ("normal", "raised (nice)", "real-time (SCHED_FIFO)")[int(v[PRIORITY])],
            "stalls": int(v[STALLS]), "stall_max_ms": 1e3 * float(v[STALL_MAX]),
        }


def _cleanup(proc, conn, send_lock, mem: _Shared) -> bool:
    """Stop the child (it disables the robot on its way out), then free the shared memory once
    no thread reads it. Returns whether the child confirmed it released the robot."""
    with send_lock:
        try:
            conn.send(("stop",))
        except (BrokenPipeError, OSError):
            pass
    with mem as m:
        booting = m is not None and m.status.v[STARTED] == 0  # it reads no command yet
    if proc.pid is not None:  # it was spawned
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
        released = m is not None and m.status.v[RELEASED] == 1.0
    mem.close()
    return released
