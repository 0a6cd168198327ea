"""The safety supervisor: below every strategy, every tick (docs/design.md §3).

Whatever a strategy asks, the supervisor
- clamps each joint's torque to ``tau_max`` (flagged SATURATED, not a fault), and
- drops to the safe state on any fault, within the tick that sees it:
    * a reading that is NaN or ±inf, or jumps further than the velocity limit allows,
    * a joint beyond its soft limit (``soft_margin`` inside the hard stops),
    * a joint faster than the velocity limit,
    * a stalled tick (no tick for more than ``stall`` s, on the supervisor's clock; by default
      the robot's ``stall_limit``: 10 ms for a physical robot, longer for the twin, whose
      time pauses over a stall in ``hardware.realtime.process``),
    * the app's heartbeat lost for more than ``heartbeat_timeout`` s (armed by the first one),
    * an e-stop (``estop()``).

The safe state depends on the robot (its ``safe_action``): "damp" — zero torque plus viscous
damping −b·q̇ (the twin and other simulations) — or "disable" — the amplifiers off at once
(the OpenWrist). It holds until ``reenable()``, which refuses while the cause persists. The
cause of every trip is kept (``fault``, ``history``).

A robot left beyond a soft limit (a limit trip, or gravity on an unpowered wrist) can still be
re-enabled while inside its hard stops: that joint's limit then sits where the joint is, less
``recover_tol``, and tightens as the joint comes back (never loosens), until it is inside the
normal soft limit again. So the robot can be brought back, but not pushed further out.

Its state is arrays the compiled tick (``hardware.control.compiled_tick``) moves in place as
this class's methods do: the scalars ``state`` (``SUPERVISION``), the previous reading's q
``prev_q``, the bounds in force ``bounds`` (``hardware._compiled.BOUND_ROWS``) and the normal
soft limits ``soft`` = [q_lo; q_hi]. A trip in compiled code sets ``safe`` and leaves its cause
to ``record_trip``: the cause's text, the history and a "disable" robot's amplifiers stay here.
"""

from __future__ import annotations

import math

import numpy as np

from hardware import _compiled as checks
from hardware.robots.robot import Reading, Robot
from hardware.safety.checks import Problem
from lqrl.errors import InputError
from lqrl.layouts import flat_layout

_NONE = np.empty(0)  # no human torque measured, no previous reading

#: the supervisor's scalars, one flat float64 array (``Supervisor.state``): safe, recovering,
#: the previous reading's time (``has_prev``: there is one), the previous tick's clock time
#: (``has_prev_now``), the last heartbeat (NaN until the first arms the check), whether the
#: clock checks run and their limits, what the last reading check found, the jump check's
#: floor, the recovery's tolerance, and whether the safe action is "disable"
SUPERVISION = np.dtype([
    ("safe", "f8"), ("recovering", "f8"), ("has_prev", "f8"), ("prev_t", "f8"),
    ("has_prev_now", "f8"), ("prev_now", "f8"), ("heartbeat", "f8"), ("clocked", "f8"),
    ("stall", "f8"), ("heartbeat_timeout", "f8"), ("problem", "f8"), ("jump_floor", "f8"),
    ("recover_tol", "f8"), ("disable", "f8"),
])
SV = flat_layout(SUPERVISION, "SupervisionLayout")
_LO, _HI = checks.BOUND.lo, checks.BOUND.hi


class Supervisor:
    """Safety for one robot. ``clock`` (e.g. ``time.monotonic``) enables the stalled-tick and
    heartbeat checks; without it (unpaced runs) they are off and trial time is used."""

    def __init__(
        self,
        robot: Robot,
        *,
        tau_max=None,
        soft_margin: float = math.radians(1.0),
        qd_max=None,
        stall: float | None = None,
        heartbeat_timeout: float = 0.250,
        damping=0.05,
        clock=None,
        recover_tol: float = math.radians(2.0),
    ):
        lim = robot.limits
        n = robot.n_joints
        self.robot = robot
        self.n = n
        self.tau_max = np.broadcast_to(
            np.asarray(lim.tau_max if tau_max is None else tau_max, dtype=float), (n,)).copy()
        if np.any(self.tau_max <= 0):
            raise InputError("safety: tau_max must be > 0 N·m for every joint")
        self.q_min = np.asarray(lim.q_min, dtype=float)
        self.q_max = np.asarray(lim.q_max, dtype=float)
        self.q_lo = self.q_min + soft_margin
        self.q_hi = self.q_max - soft_margin
        if np.any(self.q_lo >= self.q_hi):
            raise InputError("safety: soft_margin leaves no room between the joint limits")
        self.soft = np.array([self.q_lo, self.q_hi])
        self.qd_max = np.broadcast_to(
            np.asarray(lim.qd_max if qd_max is None else qd_max, dtype=float), (n,)).copy()
        self.damping = np.broadcast_to(np.asarray(damping, dtype=float), (n,)).copy()
        self.clock = clock
        self.action = robot.safe_action
        if self.action not in ("damp", "disable"):
            raise InputError(f"safety: unknown safe action {self.action!r}")
        self.state = np.zeros(SV.size)
        s = self.state
        s[SV.stall] = float(robot.stall_limit if stall is None else stall)
        s[SV.heartbeat_timeout] = float(heartbeat_timeout)
        s[SV.heartbeat] = math.nan
        s[SV.clocked] = clock is not None
        s[SV.recover_tol] = float(recover_tol)
        # the jump check: the most a joint can move per second, plus a few encoder counts
        s[SV.jump_floor] = 1e-3
        s[SV.disable] = self.action == "disable"
        #: the bounds in force (``BOUND_ROWS``): the soft limits (see recovery), q̇_max and the
        #: jump check's rate
        self.bounds = np.array([self.q_lo, self.q_hi, self.qd_max, 1.5 * self.qd_max])
        self.prev_q = np.zeros(n)
        self.fault: str | None = None
        self.history: list[tuple[float, str]] = []
        self._zeros = np.zeros(n)
        self._joint, self._clamped = np.zeros(1, np.int64), np.zeros(n)  # the checks' outputs
        self.restart()

    # -- the state, by name ----------------------------------------------------------------
    @property
    def safe(self) -> bool:
        """In the safe state (a trip holds until ``reenable``)."""
        return self.state[SV.safe] != 0.0

    @property
    def recovering(self) -> bool:
        """A joint re-enabled beyond its soft limit is coming back (its limit follows it)."""
        return self.state[SV.recovering] != 0.0

    @property
    def stall(self) -> float:
        return float(self.state[SV.stall])

    @property
    def recover_tol(self) -> float:
        return float(self.state[SV.recover_tol])

    @property
    def limits_in_force(self) -> tuple[np.ndarray, np.ndarray]:
        """The soft limits the checks apply now (lo, hi), copies."""
        return self.bounds[_LO].copy(), self.bounds[_HI].copy()

    @property
    def last_heartbeat(self) -> float | None:
        h = self.state[SV.heartbeat]
        return None if math.isnan(h) else float(h)

    # -- commands --------------------------------------------------------------------------
    def restart(self) -> None:
        """Forget the previous reading (a trial starts; its time begins at 0). Faults stay."""
        self.state[SV.has_prev] = self.state[SV.has_prev_now] = 0.0

    def trip(self, cause: str, t: float = math.nan) -> None:
        """Enter the safe state now and record why (a no-op for the cause if already safe)."""
        if not self.safe:
            self.state[SV.safe] = 1.0
            self.record_trip(cause, t)
        elif self.action == "disable":
            self.robot.disable()

    def record_trip(self, cause: str, t: float) -> None:
        """The safe state was entered at t (by ``trip``, or by a compiled tick, which sets
        ``safe`` itself): keep its cause and, where that is the safe action, disable."""
        self.fault = cause
        self.history.append((t, cause))
        if self.action == "disable":
            self.robot.disable()

    def estop(self, t: float = math.nan) -> None:
        self.trip("e-stop pressed", t)

    def heartbeat(self, now: float | None = None) -> None:
        """The app is alive (call >= 10 Hz). The first call arms the lost-heartbeat check."""
        self.state[SV.heartbeat] = self._now(now)

    def reenable(self, reading: Reading | None = None) -> None:
        """Leave the safe state. Refused (InputError) while a cause persists: a bad reading, a
        joint outside its soft limits or too fast, or the heartbeat still missing."""
        lo, hi = self.q_lo, self.q_hi
        if reading is not None:
            q = reading.q
            if np.all(np.isfinite(q)):
                if np.any(q < self.q_min) or np.any(q > self.q_max):
                    raise InputError("cannot re-enable: a joint reads beyond its hard stop; "
                                     "check the encoders (recalibrate)")
                lo = np.minimum(self.q_lo, q - self.recover_tol)
                hi = np.maximum(self.q_hi, q + self.recover_tol)
            self.bounds[_LO], self.bounds[_HI] = lo, hi
            problem = self._reading_problem(reading, check_jump=False)
            if problem:
                self.bounds[_LO], self.bounds[_HI] = self.q_lo, self.q_hi
                raise InputError(f"cannot re-enable: {problem}")
        if self._heartbeat_lost(self._now(None)):
            raise InputError("cannot re-enable: the app's heartbeat is missing")
        if self.action == "disable":
            self.robot.enable()  # refuses (InputError) while the amplifiers report a fault
        self.bounds[_LO], self.bounds[_HI] = lo, hi
        self.state[SV.recovering] = bool(np.any(lo < self.q_lo) or np.any(hi > self.q_hi))
        self.state[SV.safe] = 0.0
        self.fault = None
        self.restart()

    # -- every tick ------------------------------------------------------------------------
    def check(self, t: float, reading: Reading) -> bool:
        """True if the strategy may run this tick; trips (and returns False) on a fault."""
        s = self.state
        now = self._now(t)
        if self.clock is not None:
            gap = now - s[SV.prev_now]
            if s[SV.has_prev_now] and gap > s[SV.stall]:
                self.trip(self.describe(Problem.STALLED, -1, 0.0, 0.0, 0.0, gap), t)
            if self._heartbeat_lost(now):
                self.trip(self.describe(Problem.HEARTBEAT_LOST, -1, 0.0, 0.0, 0.0,
                                        now - s[SV.heartbeat]), t)
            s[SV.prev_now], s[SV.has_prev_now] = now, 1.0
        problem = self._reading_problem(reading, t=t)
        if problem:
            self.trip(problem, t)
        if s[SV.problem] != Problem.Q_NOT_FINITE:
            s[SV.prev_t], s[SV.has_prev] = t, 1.0
            self.prev_q[:] = reading.q
        return not self.safe

    def limit(self, t: float, reading: Reading, tau: np.ndarray) -> tuple[np.ndarray, bool]:
        """Clamp the torque per joint; returns (torque, whether any was clamped)."""
        problem = checks.clamp(tau, self.tau_max, self._clamped)  # hardware.safety.checks
        if not problem:
            return tau, False
        if problem == Problem.TORQUE_NOT_FINITE:
            self.trip(self.describe(problem, -1, 0.0, 0.0, 0.0, 0.0), t)
            return self._zeros.copy(), False
        return self._clamped.copy(), True

    def safe_torque(self, reading: Reading) -> np.ndarray:
        """Zero torque plus damping (what a tripped robot gets; zero when it is disabled)."""
        if self.action == "disable":
            return self._zeros.copy()
        qd = np.where(np.isfinite(reading.qd), reading.qd, 0.0)
        return np.clip(-self.damping * qd, -self.tau_max, self.tau_max)

    # -- helpers ---------------------------------------------------------------------------
    def _now(self, t) -> float:
        if self.clock is not None:
            return float(self.clock())
        return float(t) if t is not None else 0.0

    def _heartbeat_lost(self, now: float) -> bool:
        # NaN until the first heartbeat: the comparison is then False
        return self.clock is not None and now - self.state[SV.heartbeat] > \
            self.state[SV.heartbeat_timeout]

    def _reading_problem(self, r: Reading, t: float = 0.0, check_jump: bool = True):
        # the checks of hardware.safety.checks, compiled (hardware._compiled)
        s = self.state
        q, qd = r.q, r.qd
        if s[SV.recovering] and np.all(np.isfinite(q)):
            # the recovery limits follow the joint inwards, never outwards
            s[SV.recovering] = checks.follow_limits(self.bounds, self.soft, q, s[SV.recover_tol])
        tau_h = _NONE if r.tau_h is None else r.tau_h
        jump = check_jump and s[SV.has_prev]
        prev, elapsed = (self.prev_q, max(t - s[SV.prev_t], 0.0)) if jump else (_NONE, 0.0)
        problem = checks.reading_fault(r.x, tau_h, prev, elapsed, self.bounds,
                                       s[SV.jump_floor], self._joint)
        s[SV.problem] = problem
        if not problem:  # Problem.NONE (an enum member's lookup costs a tick's µs)
            return None
        j = int(self._joint[0])
        step = abs(q[j] - prev[j]) if problem == Problem.JUMP else 0.0
        return self.describe(problem, j, q[j] if j >= 0 else 0.0, qd[j] if j >= 0 else 0.0,
                             step, elapsed)

    @staticmethod
    def describe(problem: Problem, j: int, q_j: float, qd_j: float, step: float,
                 elapsed: float) -> str:
        """The one-line cause of a check's ``Problem`` at joint j (−1: none), from that joint's
        q and q̇, for a jump its step (rad) over ``elapsed`` (s), for a stall or a lost
        heartbeat the time without a tick or a heartbeat (``elapsed``, s)."""
        if problem in (Problem.Q_NOT_FINITE, Problem.QD_NOT_FINITE):
            return "reading is not finite (NaN or inf in q or q̇)"
        if problem == Problem.TAU_H_NOT_FINITE:
            return "human torque reading is not finite (NaN or inf)"
        if problem == Problem.TORQUE_NOT_FINITE:
            return "the strategy asked for a torque that is not finite"
        if problem == Problem.JUMP:
            return f"impossible jump in joint {j}: {step:.4f} rad in {1e3 * elapsed:.1f} ms"
        if problem == Problem.SOFT_LIMIT:
            return f"joint {j} beyond its soft limit ({math.degrees(q_j):.1f}°)"
        if problem == Problem.STALLED:
            return f"stalled tick: no tick for {1e3 * elapsed:.1f} ms"
        if problem == Problem.HEARTBEAT_LOST:
            return f"lost heartbeat: none for {elapsed:.2f} s"
        return f"joint {j} faster than the velocity limit ({math.degrees(abs(qd_j)):.0f}°/s)"
