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
- safety: ``hardware.safety.Supervisor`` with the monotonic clock (stalled tick > 10 ms, lost
  heartbeat > 250 ms once the app has sent one, e-stop); the safe state holds until
  ``reenable()``. ``stop()`` always leaves the robot safe (disabled; on the OpenWrist the
  Q8-USB watchdog also cuts the amplifiers if the process dies).
"""

from __future__ import annotations

import gc
import math
import multiprocessing as mp
import os
import threading
import time
import traceback
import weakref
from dataclasses import dataclass, field

import numpy as np

from hardware import owparams
from hardware.ring import Ring
from hardware.robot import RobotState
from hardware.samples import LATE, from_rows, row_slices, row_width
from hardware.trial import TrialSpec, build_family, build_strategy
from lqrl.errors import InputError

STATES = ("idle", "ramp", "running", "done", "safe", "fault")
N_JOINTS, N_PARAMS = 3, 7  # the OpenWrist and its twin, the wrist family

# the status block: float64 slots, then the fault text
(LOOP_BEAT, TICKS, MISSED, STATE, TRIAL_RUNNING, T, Q, QD, U_H) = (0, 1, 2, 3, 4, 5, 6, 9, 12)
(FAULT_SEQ, PARENT_HB, HANDLE_SEQ, HANDLE_VALID, HANDLE, STARTED, DT, TRIAL_SEQ, PRIORITY) = (
    15, 16, 17, 18, 19, 22, 23, 24, 25)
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
        parent = os.getppid()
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
                if missed:
                    row[self.i_flags] = int(row[self.i_flags]) | LATE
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
                if os.getppid() != parent:  # the app is gone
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


class ControllerProcess:
    """The 1 kHz controller of ``serve`` in its own process (see the module docstring).

    robot: "twin" or "openwrist"; participant: "spring" (the browser drag, twin only),
    "realistic" (a simulated person, twin only) or "none" (a real person). robot_options go
    to the robot (e.g. the OpenWrist's ``offsets`` from an earlier calibration: without them
    it calibrates at start), safety_options to ``hardware.safety.Supervisor``; end: "rest"
    (back to ``rest`` after a trial) or "hold"; priority: ask for real-time scheduling.
    """

    def __init__(self, robot: str = "twin", *, participant: str = "spring", seed: int = 0,
                 period: float = 1e-3, spin: float = 3e-4, end: str = "rest",
                 rest=(0.0, 0.0, 0.0), ring_seconds: float = 10.0,
                 robot_options: dict | None = None, priority: bool = True,
                 safety_options: dict | None = None):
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
        self._lock = threading.Lock()
        self._proc = None
        self._conn = None
        self._status = None
        self._ring = None
        self._stats = None
        self._shm = None
        self._finalizer = None

    # -- life ------------------------------------------------------------------------------
    def start(self, timeout: float = 60.0) -> None:
        """Spawn the loop and wait until it ticks (InputError with its reason if it cannot).

        The first start after an install may compile the numba kernels in the child (a few
        seconds, more on a loaded machine): the timeout leaves room for that."""
        from multiprocessing import shared_memory

        if self._proc is not None:
            return
        ctx = mp.get_context("spawn")
        self._shm = shared_memory.SharedMemory(create=True, size=8 * _SLOTS + _FAULT_BYTES)
        self._status = _Status(self._shm)
        self._status.v[:] = 0.0
        self._status.text[:] = 0
        self._ring = Ring.create(row_width(N_JOINTS, N_PARAMS), self._capacity)
        self._stats = _StatsRing.create(self._shm.name + "_t")
        reader, writer = ctx.Pipe(duplex=False)
        self._conn = writer
        self._proc = ctx.Process(
            target=_child_main, name="lqrl-controller",
            args=(self.cfg, reader, self._shm.name, self._ring.name, self._capacity), daemon=True)
        self._proc.start()
        reader.close()  # the child's end
        self._finalizer = weakref.finalize(self, _cleanup, self._proc, self._conn,
                                           [self._ring, self._stats], self._status, self._shm)
        deadline = time.monotonic() + timeout
        while (self._status.v[STARTED] == 0 or (self._status.v[STARTED] == 1.0
                                                 and self._status.v[TICKS] < 1)) \
                and time.monotonic() < deadline:
            if not self._proc.is_alive():
                break
            time.sleep(0.005)
        if self._status.v[STARTED] != 1.0:
            reason = self._status.fault() or "the controller process did not start in time"
            self.stop()
            raise InputError(reason)

    def stop(self) -> None:
        """End the loop; the robot is left disabled (safe). Safe to call more than once."""
        if self._finalizer is not None:
            self._finalizer()
        self._proc = self._ring = self._stats = self._status = None

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()

    # -- commands --------------------------------------------------------------------------
    def _send(self, *msg) -> None:
        if self._proc is None:
            raise InputError("the controller is not running: start() it first")
        with self._lock:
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

    def heartbeat(self) -> None:
        if self._status is not None:
            self._status.v[PARENT_HB] = time.monotonic()

    def set_handle(self, q) -> None:
        """The drag handle (rad, one angle per joint), or None when the participant lets go."""
        if self._status is None:
            return
        v = self._status.v
        if q is None:
            v[HANDLE_VALID] = 0.0
        else:
            q = np.asarray(q, dtype=float)
            if q.shape != (N_JOINTS,) or not np.all(np.isfinite(q)):
                raise InputError(f"handle must be {N_JOINTS} finite angles in rad, got {q!r}")
            v[HANDLE:HANDLE + 3] = q
            v[HANDLE_VALID] = 1.0
        v[HANDLE_SEQ] += 1

    # -- outputs ---------------------------------------------------------------------------
    def drain(self) -> np.ndarray:
        """The trial samples written since the last drain (``sample_dtype(3, 7)``)."""
        if self._ring is None:
            return from_rows(np.empty((0, row_width(N_JOINTS, N_PARAMS))), N_JOINTS, N_PARAMS)
        with self._lock:
            rows = self._ring.drain()
        return from_rows(rows, N_JOINTS, N_PARAMS)

    @property
    def lost(self) -> int:
        """Samples the reader was too slow to take (overwritten in the ring)."""
        return 0 if self._ring is None else self._ring.lost

    def status(self) -> dict:
        """rate_hz, late_p50_us, late_p99_us, late_max_us, missed, state, fault, trial_running,
        t, alive — and the live q, qd, u_h, the tick count, the last measured dt, the samples
        ``lost`` (overwritten before a drain took them) and the scheduling ``priority``."""
        if self._status is None:
            return {"state": "idle", "alive": False, "trial_running": False, "fault": None,
                    "rate_hz": 0.0, "late_p50_us": 0.0, "late_p99_us": 0.0,
                    "late_max_us": 0.0, "missed": 0, "t": 0.0}
        v = self._status.v
        timing = self._stats.latest(_STATS_CAPACITY)
        if len(timing) >= 2 and timing[-1, 0] > timing[0, 0]:
            rate = (len(timing) - 1) / (timing[-1, 0] - timing[0, 0])
            late = timing[:, 1] * 1e6
            p50, p99 = np.percentile(late, [50, 99])
            lmax = float(late.max())
        else:
            rate = p50 = p99 = lmax = 0.0
        beat = v[LOOP_BEAT]
        alive = bool(self._proc is not None and self._proc.is_alive()
                     and v[STARTED] == 1.0 and time.monotonic() - beat < 0.5)
        # the trial flag before the state: the loop ends a trial by writing the state first
        trial_running = bool(v[TRIAL_RUNNING]) and alive
        state = STATES[int(v[STATE])]
        if not alive and v[STARTED] != 0:
            state = "fault"
        fault = self._status.fault()
        if not alive and self._proc is not None and fault is None:
            fault = "the controller process is not running"
        return {
            "rate_hz": float(rate), "late_p50_us": float(p50), "late_p99_us": float(p99),
            "late_max_us": lmax, "missed": int(v[MISSED]), "state": state,
            "fault": fault if state in ("safe", "fault") else None,
            "trial_running": trial_running, "t": float(v[T]),
            "alive": alive, "q": v[Q:Q + 3].copy(), "qd": v[QD:QD + 3].copy(),
            "u_h": v[U_H:U_H + 3].copy(), "ticks": int(v[TICKS]), "dt": float(v[DT]),
            "trials_started": int(v[TRIAL_SEQ]), "lost": self.lost,
            "priority": ("normal", "raised (nice)", "real-time (SCHED_FIFO)")[int(v[PRIORITY])],
        }


class _StatsRing(Ring):
    @classmethod
    def create(cls, name: str) -> Ring:
        from multiprocessing import shared_memory

        shm = shared_memory.SharedMemory(name=name, create=True,
                                         size=8 * (8 + 2 * _STATS_CAPACITY))
        ring = cls(shm, 2, _STATS_CAPACITY, owner=True)
        ring._header[:] = 0.0
        ring._read = 0
        return ring


def _cleanup(proc, conn, rings, status, shm) -> None:
    """Stop the child (it disables the robot on its way out), then free the shared memory."""
    try:
        conn.send(("stop",))
    except (BrokenPipeError, OSError):
        pass
    proc.join(3.0)
    if proc.is_alive():  # it does not answer: end it (the OpenWrist's watchdog cuts the amps)
        proc.terminate()
        proc.join(2.0)
    if proc.is_alive():
        proc.kill()
        proc.join(1.0)
    conn.close()
    for ring in rings:
        ring.close()
    status.v = status.text = None
    shm.close()
    try:
        shm.unlink()
    except FileNotFoundError:
        pass
