"""The controller tick (``hardware.control.controller.Controller.tick``, the reference of record),
compiled: one tick of the OpenWrist twin, its current sense and the u_h estimator, the
supervisor's checks, the strategy's kernel, the simulated person's push and the sample record
as one numba function (``step``) over named flat state, and a whole unpaced trial as a loop
of it (``run_ticks``) that Python enters once (docs/design.md §3: one tick for everyone).

Every piece is the kernel the Python tick itself calls, in the same order with the same
inputs: ``hardware._compiled.advance``/``read`` (the twin), ``reading_fault``/``clamp``
(``hardware.safety.checks``), ``estimate`` (``hardware.control.estimator``), ``realistic_torque``
(``person.models.realistic_push``), ``lqrl._compiled.strategy_step`` (each strategy's
own kernel, named by the strategy object's ``kernel_state``) and
``hardware.control.samples.record``.
So a trial is the same bit for bit as the Python tick's (tests/hardware/
test_hw_compiled_tick.py: every strategy × task, and with an e-stop, a stall's trip, a NaN
reading and a joint driven into its soft limit).

What stays in Python, around the loop: the random draws (the twin's current-sense noise is
drawn for the whole trial at once, the same stream as one draw per read; the person's
standard normals are refilled by the participant itself when the loop returns for them),
turning a supervisor's trip into its one-line cause, and everything a trial does not repeat.
``Controller.run`` uses it when ``compiled_for`` accepts the controller (``TICK`` is
"compiled", the default; environment ``LQRL_TICK=python`` selects the Python tick), else it
ticks in Python.
"""

from __future__ import annotations

import math
import os

import numba
import numpy as np
from numba import njit, types

from hardware import _compiled as hk
from hardware.control.estimator import HumanTorqueEstimator
from hardware.control.samples import CEDED, RAMP, SAFE, SATURATED, record
from hardware.robots import owparams as ow
from hardware.robots.robot import Reading, RobotState
from hardware.robots.twin import OpenWristTwin
from hardware.safety.checks import Problem
from lqrl._compiled import STEP_STATE, strategy_step
from lqrl.layouts import CEDES, flat_layout, named
from person import kernel as pk
from person.models import RealisticParticipant

#: "compiled": ``Controller.run`` runs ``run_ticks`` where ``compiled_for`` allows; "python":
#: always the reference tick (also whenever numba's JIT is disabled)
TICK = os.environ.get("LQRL_TICK", "compiled")

#: The loop's own state, one flat float64 array: the controller's constants (ramp, the squared
#: interaction threshold, dt), the twin's clock and integration settings, the supervisor's
#: (safe, the previous reading, the last check's problem, the first trip of this run and what
#: its message needs), the person's effort and contact integrals, the desired state ξ the person
#: saw, whether tick ``k`` has been sensed (the loop resumes at the person), the first tick's
#: read-as-it-is, the read counter and the fault injected for tests (a NaN q at tick ``nan_at``).
LOOP = np.dtype([
    ("ramp", "f8"), ("push", "f8"), ("dt", "f8"),
    ("robot_t", "f8"), ("nominal_dt", "f8"), ("i2t_tc", "f8"), ("substeps", "f8"),
    ("current", "f8"), ("enabled", "f8"),
    ("safe", "f8"), ("has_prev", "f8"), ("prev_t", "f8"), ("prev_q", "f8", (3,)),
    ("problem", "f8"), ("jump_floor", "f8"),
    ("tripped", "f8"), ("trip_t", "f8"), ("trip_problem", "f8"), ("trip_joint", "f8"),
    ("trip_step", "f8"), ("trip_elapsed", "f8"), ("trip_q", "f8"), ("trip_qd", "f8"),
    ("estimate", "f8"), ("person", "f8"), ("person_dt", "f8"), ("effort", "f8"),
    ("contact", "f8"),
    ("xi", "f8", (6,)), ("sensed", "f8"), ("fresh", "f8"), ("nan_at", "f8"),
    ("tau_h", "f8", (3,)), ("x", "f8", (6,)),
])
L = flat_layout(LOOP, "LoopLayout")
_R = flat_layout(hk.TWIN_READING)
_W = flat_layout(hk.TWIN_VARS)

#: what ``run_ticks`` returns besides the tick it reached: done, or why it stopped before it
DONE, NEEDS_DRAWS, NEEDS_ROOM, REFUSED = 0, int(pk.Need.DRAWS), int(pk.Need.ROOM), 3


_F, _I, _V, _M, _IV = (types.float64, types.int64, types.float64[::1], types.float64[:, ::1],
                       types.int64[::1])
#: ``step``'s arguments after k: the loop, the rows, ξ*, the twin (w, p, reading, noise, kt/η),
#: the supervisor (bounds, tau_max, damping, its two outputs), the estimator (b, a, z, deadband,
#: filtered), the person (seen, counters, clock, traits, gains, lag, draws), the strategy
#: (kind, K, θ, clocks, its state, μ, its dt, θ0, its scratch), and the tick's own scratch (6 × 3)
_ARGS = (_V, _M, _M, _V, _V, _V, _M, _V, _M, _V, _V, _IV, _V, _V, _V, _M, _V, _V, _M, _IV, _V,
         _V, _M, _M, _M, _I, _M, _V, _V, *STEP_STATE, _F, _F, _V, _V, _M)


def _kernel(signature):
    return njit(signature, cache=True, boundscheck=True)


@_kernel(types.void(_V, _F, _I, _I, _V, _V, _F))
def _trip(s, t, problem, joint, x, prev_q, elapsed):
    """``Supervisor.trip``: the first trip of the run keeps what its message needs."""
    if s[L.safe] == 0.0:
        s[L.safe] = 1.0
        s[L.tripped] = 1.0
        s[L.trip_t], s[L.trip_problem], s[L.trip_joint] = t, problem, joint
        if joint >= 0:
            s[L.trip_q], s[L.trip_qd] = x[joint], x[3 + joint]
            if problem == Problem.JUMP:
                s[L.trip_step], s[L.trip_elapsed] = abs(x[joint] - prev_q[joint]), elapsed


@_kernel(types.void(_V, _V, _V, _V))
def _safe_torque(x, damping, tau_max, out):
    """``Supervisor.safe_torque`` for "damp": clip(−b q̇, ±tau_max), a non-finite q̇ as 0."""
    for j in range(3):
        v = x[3 + j] if math.isfinite(x[3 + j]) else 0.0
        u = -damping[j] * v
        u = -tau_max[j] if u < -tau_max[j] else u
        out[j] = tau_max[j] if u > tau_max[j] else u


@_kernel(_I(_I, *_ARGS))
def step(k, s, rows, xi_star, w, p, buf, noise, tpa, bounds, tau_max, damping, joint, clamped,
         eb, ea, ez, width, filtered, seen, pstate, pclock, pp, gains, lag, draws,
         kind, K, theta, clocks, params, rule, share, buffer, H, mu, step_dt, theta0, work,
         scratch):
    """Tick ``k`` of ``Controller.tick`` at t = k·dt into ``rows[k]``: returns ``DONE``, or
    what it needs first (the person's draws or room: tick k is then sensed and resumes at the
    person) or ``REFUSED`` (the strategy refused its inputs)."""
    dt = s[L.dt]
    t = k * dt
    x = s[L.x:L.x + 6]
    tau_h = s[L.tau_h:L.tau_h + 3]
    prev_q = s[L.prev_q:L.prev_q + 3]
    if s[L.sensed] == 0.0:
        # the robot moves over dt, then is read (the first tick reads it as it is)
        if s[L.fresh] != 0.0:
            s[L.fresh] = 0.0
        else:
            hk.advance(w, p, buf, dt, s[L.nominal_dt], int(s[L.substeps]), s[L.i2t_tc])
            s[L.robot_t] += dt
        for j in range(6):
            x[j] = buf[_R.x + j]
        for j in range(3):
            if s[L.current] != 0.0:  # current sense: kt·i/η with the amplifier's noise, less g
                amps = w[_W.tau_m + j] / tpa[j] + noise[k, j]
                tau_h[j] = amps * tpa[j] - buf[_R.g + j]
            else:
                tau_h[j] = buf[_R.tau_h + j]
        if k == s[L.nan_at]:
            x[0] = math.nan
        # the supervisor's reading checks (its clock's checks are off in an unpaced run)
        has_prev = s[L.has_prev] != 0.0
        elapsed = max(t - s[L.prev_t], 0.0) if has_prev else 0.0
        problem = hk.reading_fault(x, tau_h, prev_q if has_prev else prev_q[:0], elapsed,
                                   bounds, s[L.jump_floor], joint)
        s[L.problem] = problem
        if problem != Problem.NONE:
            _trip(s, t, problem, joint[0], x, prev_q, elapsed)
        if problem != Problem.Q_NOT_FINITE:
            s[L.prev_t], s[L.has_prev] = t, 1.0
            for j in range(3):
                prev_q[j] = x[j]
        s[L.sensed] = 1.0
    ok = s[L.safe] == 0.0
    ramping = t < s[L.ramp]
    xi = s[L.xi:L.xi + 6]
    pushed, u_h, gravity, tau, u_r, zeros = (scratch[0], scratch[1], scratch[2], scratch[3],
                                             scratch[4], scratch[5])
    pushed[:] = 0.0
    if s[L.person] != 0.0:
        if ok and not ramping:
            need = pk.realistic_torque(t, x, xi_star[k], seen, pstate, pclock, pp, gains, lag,
                                       draws, pushed)
            if need != pk.Need.DONE:
                return need
            size = 0.0
            for j in range(3):
                size += pushed[j] * pushed[j]
            s[L.effort] += math.sqrt(size) * s[L.person_dt]
            s[L.contact] += s[L.person_dt] * pstate[pk.COUNTER.holding]
        for j in range(3):
            w[_W.ext + j] = pushed[j]
    u_h[:] = 0.0
    if ok:
        if s[L.estimate] != 0.0:
            hk.estimate(eb, ea, ez, tau_h, width, filtered, u_h)
        else:
            u_h[:] = tau_h
    flags = 0
    push = math.inf
    gravity[:] = 0.0
    if ok:
        for j in range(3):
            gravity[j] = buf[_R.g + j]
        if ramping:
            zeros[:] = 0.0
            got = strategy_step(kind, t, x, zeros, dt, K, theta, clocks, params, rule,
                                share, buffer, H, mu, step_dt, theta0, work, xi, u_r)
            for j in range(3):
                u_r[j] = u_r[j] * (t / s[L.ramp])
            flags |= RAMP
        else:
            got = strategy_step(kind, t, x, u_h, dt, K, theta, clocks, params, rule, share,
                                buffer, H, mu, step_dt, theta0, work, xi, u_r)
            push = s[L.push]
            if got > 0 and got & CEDES:
                flags |= CEDED
        if got < 0:
            return REFUSED
        for j in range(3):
            tau[j] = u_r[j] + gravity[j]
        problem = hk.clamp(tau, tau_max, clamped)
        if problem == Problem.TORQUE_NOT_FINITE:
            _trip(s, t, problem, -1, x, prev_q, 0.0)
            tau[:] = 0.0
        elif problem == Problem.CLAMPED:
            tau[:] = clamped
            flags |= SATURATED
        if s[L.safe] != 0.0:  # the clamp tripped it this tick
            _safe_torque(x, damping, tau_max, tau)
            gravity[:] = 0.0
    else:
        _safe_torque(x, damping, tau_max, tau)
    if s[L.safe] != 0.0:
        flags |= SAFE
    for j in range(3):
        w[_W.cmd + j] = tau[j] if s[L.enabled] != 0.0 else 0.0
    record(rows[k], t, x, u_h, tau, gravity, xi, xi_star[k], theta, flags, push)
    s[L.sensed] = 0.0
    return DONE


@_kernel(types.UniTuple(_I, 2)(_I, _I, *_ARGS))
def run_ticks(k0, k1, s, rows, xi_star, w, p, buf, noise, tpa, bounds, tau_max, damping, joint,
              clamped, eb, ea, ez, width, filtered, seen, pstate, pclock, pp, gains, lag, draws,
              kind, K, theta, clocks, params, rule, share, buffer, H, mu, step_dt, theta0,
              work, scratch):
    """Ticks k0 … k1 − 1 (``step``); returns (the tick reached, ``DONE`` or why it stopped
    there: tick k then resumes where it stopped)."""
    for k in range(k0, k1):
        got = step(k, s, rows, xi_star, w, p, buf, noise, tpa, bounds, tau_max, damping, joint,
                   clamped, eb, ea, ez, width, filtered, seen, pstate, pclock, pp, gains, lag,
                   draws, kind, K, theta, clocks, params, rule, share, buffer, H, mu, step_dt,
                   theta0, work, scratch)
        if got != DONE:
            return k, got
    return k1, DONE


def compiled_for(controller) -> bool:
    """Whether ``CompiledTrial`` runs exactly what ``controller.tick`` would: the OpenWrist twin
    (no reading fault hook), no person or the realistic one, no estimator or the current-sense
    one, a supervisor without a clock (an unpaced run) that is not recovering from a limit, and a
    strategy with a kernel (``Strategy.kernel_state``)."""
    c = controller
    sup, person, est = c.supervisor, c.participant, c.estimator
    return (TICK == "compiled" and not numba.config.DISABLE_JIT
            and type(c.robot) is OpenWristTwin and c.robot.reading_fault is None
            and c.robot.safe_action == "damp"
            and (person is None or type(person) is RealisticParticipant)
            and (est is None or (type(est) is HumanTorqueEstimator and est.n == 3))
            and sup is not None and sup.clock is None and not sup.recovering
            and sup.action == "damp" and c.strategy.kernel_state() is not None)


_NO_PERSON = (np.zeros((1, 2)), np.zeros(4, np.int64), np.zeros(1), np.zeros(pk.TRAIT.size),
              np.zeros((3, 3)), np.zeros((2, 3)), np.zeros((0, 3)))
_NO_ESTIMATE = (np.zeros(3), np.zeros(3), np.zeros((3, 2)), np.zeros(3), np.zeros(3))


class CompiledTrial:
    """One unpaced trial of ``controller`` (``compiled_for`` it) over ``steps`` ticks, run by
    ``run_ticks``: ``run(k)`` ticks on to tick k, ``rows`` holds the samples (flat rows).

    Before each run it takes the objects' state (so a test or a caller may trip the supervisor
    between runs), after it hands it back: the supervisor (safe, fault, history, the previous
    reading), the twin (its clock and last reading), the strategy (``load_kernel_state``), the
    person (effort, contact; their arrays move in place) and the controller (ξ and the last
    reading)."""

    def __init__(self, controller, steps: int):
        c = self.c = controller
        self.k, self.steps = 0, int(steps)
        self.rows = np.zeros((self.steps, c.width))
        self.xi_star = np.ascontiguousarray(
            c.correct.sample(c.theta_star, np.arange(self.steps) * c.dt))
        robot = c.robot
        if robot.sensor == "current":  # the stream of one draw of 3 per read, all at once
            self.noise = robot.rng.normal(0.0, robot.current_noise, (self.steps, 3))
        else:
            self.noise = np.zeros((0, 3))
        self.tpa = np.broadcast_to(np.asarray(ow.TORQUE_PER_AMP, dtype=float), (3,)).copy()
        self.s = np.zeros(L.size)
        self.state = named(self.s, LOOP)
        self.state["nan_at"] = -1.0
        self.state["fresh"] = 1.0 if c.fresh else 0.0
        sup = c.supervisor
        self.bounds = np.array([sup._lo, sup._hi, sup.qd_max, sup._jump_rate])  # BOUND_ROWS
        self.work, self.scratch = np.empty(c.m), np.zeros((6, 3))
        self.K = np.ascontiguousarray(c.strategy.gain, dtype=float)

    # -- the objects' state in and out ----------------------------------------------------
    def _load(self) -> None:
        c, st = self.c, self.state
        robot, sup, est, person = c.robot, c.supervisor, c.estimator, c.participant
        st["ramp"], st["push"], st["dt"] = c.ramp, c._push, c.dt
        st["robot_t"], st["nominal_dt"] = robot.t, robot.dt
        st["i2t_tc"], st["substeps"] = robot.i2t_time_constant, robot.substeps
        st["current"] = robot.sensor == "current"
        st["enabled"] = robot.state is RobotState.ENABLED
        if robot._reading is None:  # as ``read`` does: the reading of the state as it is
            robot._reading = np.empty(_R.size)
            hk.read(robot._w, robot._p, robot._reading)
        self.buf = robot._reading
        st["safe"] = sup.safe
        st["has_prev"] = sup._prev_q is not None
        if sup._prev_q is not None:
            st["prev_t"], st["prev_q"] = sup._prev_t, sup._prev_q
        st["jump_floor"], st["tripped"] = sup._jump_floor, 0.0
        st["xi"] = c.xi
        if est is not None:
            st["estimate"] = 1.0
            self.est = (est.b, est.a, est._z, est.deadband, est.filtered)
        else:
            st["estimate"], self.est = 0.0, _NO_ESTIMATE
        if person is not None:
            st["person"], st["person_dt"] = 1.0, person.dt
            st["effort"], st["contact"] = person._effort, person._contact
            self.person = (person._seen, person._state, person._clock, person._p,
                           person._gains, person._lag, person._draws)
        else:
            st["person"], self.person = 0.0, _NO_PERSON
        self.ks = c.strategy.kernel_state()

    def _store(self) -> None:
        c, st = self.c, self.state
        robot, sup, person = c.robot, c.supervisor, c.participant
        robot.t = float(st["robot_t"])
        robot._reading = self.buf
        c.fresh = bool(st["fresh"])
        sup._problem = Problem(int(st["problem"]))
        if st["has_prev"]:
            sup._prev_t, sup._prev_q = float(st["prev_t"]), st["prev_q"].copy()
        if st["tripped"]:
            j = int(st["trip_joint"])
            cause = sup.describe(Problem(int(st["trip_problem"])), j, st["trip_q"],
                                 st["trip_qd"], st["trip_step"], st["trip_elapsed"])
            sup.trip(cause, float(st["trip_t"]))
        if person is not None:
            person._effort, person._contact = float(st["effort"]), float(st["contact"])
        c.strategy.load_kernel_state(self.ks)
        c.xi = st["xi"].copy()
        if self.k > 0:  # (``row`` stays: a run's ticks write their own rows, not it)
            x = st["x"].copy()
            c.reading = Reading.of_state(robot.t, x, st["tau_h"].copy())
            robot._read_q, robot._read_g = c.reading.q, self.buf[_R.g:_R.g + 3].copy()

    # -- running ---------------------------------------------------------------------------
    def run(self, until: int | None = None) -> np.ndarray:
        """Tick on to ``until`` (default: the trial's end); returns ``rows``."""
        until = self.steps if until is None else min(int(until), self.steps)
        self._load()
        try:
            while self.k < until:
                ks = self.ks
                self.k, got = run_ticks(
                    self.k, until, self.s, self.rows, self.xi_star, self.c.robot._w,
                    self.c.robot._p, self.buf, self.noise, self.tpa, self.bounds,
                    self.c.supervisor.tau_max, self.c.supervisor.damping,
                    self.c.supervisor._joint, self.c.supervisor._clamped, *self.est, *self.person,
                    ks.kind, self.K, ks.theta,
                    ks.clocks, ks.params, ks.rule, ks.share, ks.buffer, ks.H, ks.mu, ks.step_dt,
                    ks.theta0, self.work, self.scratch)
                if got == NEEDS_DRAWS:
                    self.c.participant._refill()
                elif got == NEEDS_ROOM:
                    self.c.participant._grow_delay_line()
                elif got == REFUSED:
                    self.c.strategy._reject(self.state["x"].copy(), np.zeros(3))
                if got in (NEEDS_DRAWS, NEEDS_ROOM):
                    p = self.c.participant
                    self.person = (p._seen, p._state, p._clock, p._p, p._gains, p._lag,
                                   p._draws)
        finally:
            self._store()
        return self.rows

    def inject_nan_reading(self, k: int) -> None:
        """Fault injection for tests: tick k reads q[0] as NaN (``reading_fault``'s effect)."""
        self.state["nan_at"] = float(k)
