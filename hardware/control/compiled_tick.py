"""The controller tick (``hardware.control.controller.Controller.python_tick``, the reference of
record), compiled: one tick of the robot's read (the OpenWrist twin moved and read in place, or a
reading the OpenWrist driver made in Python), the u_h estimator, the supervisor's checks (its
clock's too: a stalled tick, a lost heartbeat), the strategy's kernel, the simulated person's
push and the sample record, as one numba function (``step``) over named flat state
(docs/design.md §3: one tick for everyone).

- The live 1 kHz loop (``hardware.realtime.loop``) calls ``step`` once a tick through
  ``Controller.tick`` (``CompiledTick.tick``); the OpenWrist driver's I/O stays in Python around
  it (read before, write after).
- An unpaced run (simulations, simulated studies, ``bench``) runs a whole trial inside compiled
  code (``run_ticks``, a loop of the same ``step``) that Python enters once
  (``CompiledTick.run``).

Every piece is the kernel the Python tick itself calls, in the same order with the same
inputs: ``hardware._compiled.advance``/``read`` (the twin), ``reading_fault``/``follow_limits``/
``clamp`` (``hardware.safety.checks``), ``estimate`` (``hardware.control.estimator``),
``realistic_torque``/``spring_torque`` (``person.models``), ``lqrl._compiled.strategy_step``
(each strategy's own kernel, named by the strategy object's ``kernel_state``) and
``hardware.control.samples.record``. So a trial is the same bit for bit as the Python tick's
(tests/hardware/test_hw_compiled_tick.py: every strategy × task, live and unpaced, and with
faults injected).

What stays in Python, around ``step``: the random draws (the twin's current-sense noise is drawn
for many ticks at once, the same stream as one draw per read; the person's standard normals are
refilled by the participant itself when ``step`` returns for them), turning a supervisor's trip
into its one-line cause (``Supervisor.record_trip``), and everything a tick does not repeat. The
supervisor's state is its own arrays (``hardware.safety.supervisor.SUPERVISION``), moved in
place by both.

``Controller`` uses it where ``live_for`` (a tick) or ``compiled_for`` (a whole trial) accepts
the controller (``TICK`` is "compiled", the default; environment ``LQRL_TICK=python`` selects
the Python tick), else it ticks in Python.
"""

from __future__ import annotations

import inspect
import math
import os

import numba
import numpy as np
from numba import njit, types

from hardware import _compiled as hk
from hardware import numba_adapter
from hardware.control.estimator import HumanTorqueEstimator
from hardware.control.samples import CEDED, RAMP, SAFE, SATURATED, record
from hardware.robots import owparams as ow
from hardware.robots.openwrist import OpenWrist
from hardware.robots.robot import Reading, RobotState
from hardware.robots.twin import OpenWristTwin
from hardware.safety.checks import Problem
from hardware.safety.supervisor import SV
from lqrl._compiled import STEP_STATE, strategy_step
from lqrl.layouts import CEDES, flat_layout, named
from person import kernel as pk
from person.models import RealisticParticipant, VirtualSpringParticipant

#: "compiled": ``Controller`` runs ``step`` where ``live_for``/``compiled_for`` allow; "python":
#: always the reference tick (also whenever numba's JIT is disabled)
TICK = os.environ.get("LQRL_TICK", "compiled")

#: The tick's own state, one flat float64 array: the controller's constants (ramp, the squared
#: interaction threshold), the twin's clock and integration settings (``twin``: the twin moves
#: and is read inside ``step``; else the caller put the reading into the reading buffer), the
#: first trip of this tick (or run) and what its message needs, the person (0 none, 1 realistic,
#: 2 the spring to the handle) with the realistic one's effort and contact integrals, the desired
#: state ξ the person saw, whether this tick has been sensed (``step`` resumes at the person), the
#: first tick's read-as-it-is, the reads counted and the fault injected for tests (a NaN q at
#: read ``nan_at``), and the reading's human torque and state, and the torque written.
LOOP = np.dtype([
    ("ramp", "f8"), ("push", "f8"),
    ("robot_t", "f8"), ("nominal_dt", "f8"), ("i2t_tc", "f8"), ("substeps", "f8"),
    ("twin", "f8"), ("current", "f8"), ("enabled", "f8"),
    ("tripped", "f8"), ("trip_t", "f8"), ("trip_problem", "f8"), ("trip_joint", "f8"),
    ("trip_step", "f8"), ("trip_elapsed", "f8"), ("trip_q", "f8"), ("trip_qd", "f8"),
    ("estimate", "f8"), ("person", "f8"), ("person_dt", "f8"), ("effort", "f8"),
    ("contact", "f8"),
    ("xi", "f8", (6,)), ("sensed", "f8"), ("fresh", "f8"), ("reads", "f8"), ("nan_at", "f8"),
    ("tau_h", "f8", (3,)), ("x", "f8", (6,)), ("tau", "f8", (3,)),
])
L = flat_layout(LOOP, "LoopLayout")
_R = flat_layout(hk.TWIN_READING)
_W = flat_layout(hk.TWIN_VARS)
REALISTIC, SPRING = 1.0, 2.0  # the person's kinds (``LOOP.person``)

#: what ``step`` returns: done, or why it stopped before the tick's end (it then resumes there)
DONE, NEEDS_DRAWS, NEEDS_ROOM, REFUSED = 0, int(pk.Need.DRAWS), int(pk.Need.ROOM), 3


_F, _I, _V, _M, _IV = (types.float64, types.int64, types.float64[::1], types.float64[:, ::1],
                       types.int64[::1])
#: ``step``'s arguments after the tick's own (t, dt, the clock, the row, ξ*(t), the noise): the
#: loop, the twin (w, p, reading, kt/η), the supervisor (state, previous q, bounds, soft limits,
#: tau_max, damping, its two outputs), the estimator (b, a, z, deadband, filtered), the person
#: (seen, counters, clock, traits, gains, lag, draws; the spring), the strategy (kind, K, θ,
#: clocks, its state, μ, its dt, θ0, its scratch), and the tick's own scratch (5 × 3)
_ARGS = (_V, _V, _V, _V, _V, _V, _V, _M, _M, _V, _V, _IV, _V, _V, _V, _M, _V, _V, _M, _IV, _V,
         _V, _M, _M, _M, _M, _I, _M, _V, _V, *STEP_STATE, _F, _F, _V, _V, _M)


def _kernel(signature, trial=False):
    """A kernel of the tick; ``trial``: the loop of a whole unpaced trial, compiled without the
    GIL and without numba's reference counts (``hardware.numba_adapter``)."""
    options = {"nogil": True, **numba_adapter.WITHOUT_REFCOUNTS} if trial else {}
    return njit(signature, cache=True, boundscheck=True, **options)


@_kernel(types.void(_V, _V, _F, _I, _I, _V, _V, _F))
def _trip(s, sv, t, problem, joint, x, prev_q, elapsed):
    """``Supervisor.trip``: the first trip keeps what its message needs (the cause's text is
    ``Supervisor.record_trip``'s)."""
    if sv[SV.safe] == 0.0:
        sv[SV.safe] = 1.0
        s[L.tripped] = 1.0
        s[L.trip_t], s[L.trip_problem], s[L.trip_joint] = t, problem, joint
        s[L.trip_elapsed] = elapsed
        if joint >= 0:
            s[L.trip_q], s[L.trip_qd] = x[joint], x[3 + joint]
            if problem == Problem.JUMP:
                s[L.trip_step] = abs(x[joint] - prev_q[joint])


@_kernel(types.void(_V, _V, _V, _V, _V))
def _safe_torque(sv, x, damping, tau_max, out):
    """``Supervisor.safe_torque``: 0 where the safe action is "disable", else
    clip(−b q̇, ±tau_max), a non-finite q̇ as 0."""
    for j in range(3):
        if sv[SV.disable] != 0.0:
            out[j] = 0.0
            continue
        v = x[3 + j] if math.isfinite(x[3 + j]) else 0.0
        u = -damping[j] * v
        u = -tau_max[j] if u < -tau_max[j] else u
        out[j] = tau_max[j] if u > tau_max[j] else u


@_kernel(_I(_F, _F, _F, _V, _V, _V, *_ARGS))
def step(t, dt, now, row, xi_star, noise, s, w, p, buf, tpa, sv, prev_q, bounds, soft, tau_max,
         damping, joint, clamped, eb, ea, ez, width, filtered, seen, pstate, pclock, pp, gains,
         lag, draws, spring, kind, K, theta, clocks, params, rule, share, buffer, H, mu, step_dt,
         theta0, work, scratch):
    """``Controller.python_tick`` at trial time t, dt after the previous tick, at ``now`` on the
    supervisor's clock (unused without one), into ``row``; ξ*(t) and this read's current-sense
    noise given. Returns ``DONE``, or what it needs first (the person's draws or room: the tick
    is then sensed and resumes at the person) or ``REFUSED`` (the strategy refused its
    inputs)."""
    x = s[L.x:L.x + 6]
    tau_h = s[L.tau_h:L.tau_h + 3]
    if s[L.sensed] == 0.0:
        if s[L.twin] != 0.0:  # the robot moves over dt, then is read (the first tick: as it is)
            if s[L.fresh] != 0.0:
                s[L.fresh] = 0.0
            else:
                hk.advance(w, p, buf, dt, s[L.nominal_dt], int(s[L.substeps]), s[L.i2t_tc])
                s[L.robot_t] += dt
        for j in range(6):
            x[j] = buf[_R.x + j]
        for j in range(3):
            if s[L.current] != 0.0:  # current sense: kt·i/η with the amplifier's noise, less g
                amps = w[_W.tau_m + j] / tpa[j] + noise[j]
                tau_h[j] = amps * tpa[j] - buf[_R.g + j]
            else:
                tau_h[j] = buf[_R.tau_h + j]
        if s[L.reads] == s[L.nan_at]:
            x[0] = math.nan
        s[L.reads] += 1.0
        # the supervisor's check: its clock's (a paced loop), then the reading's
        if sv[SV.clocked] != 0.0:
            gap = now - sv[SV.prev_now]
            if sv[SV.has_prev_now] != 0.0 and gap > sv[SV.stall]:
                _trip(s, sv, t, Problem.STALLED, -1, x, prev_q, gap)
            if now - sv[SV.heartbeat] > sv[SV.heartbeat_timeout]:  # NaN until the first
                _trip(s, sv, t, Problem.HEARTBEAT_LOST, -1, x, prev_q, now - sv[SV.heartbeat])
            sv[SV.prev_now], sv[SV.has_prev_now] = now, 1.0
        if sv[SV.recovering] != 0.0 and math.isfinite(x[0]) and math.isfinite(x[1]) \
                and math.isfinite(x[2]):
            sv[SV.recovering] = hk.follow_limits(bounds, soft, x[:3], sv[SV.recover_tol])
        has_prev = sv[SV.has_prev] != 0.0
        elapsed = max(t - sv[SV.prev_t], 0.0) if has_prev else 0.0
        problem = hk.reading_fault(x, tau_h, prev_q if has_prev else prev_q[:0], elapsed,
                                   bounds, sv[SV.jump_floor], joint)
        sv[SV.problem] = problem
        if problem != Problem.NONE:
            _trip(s, sv, t, problem, joint[0], x, prev_q, elapsed)
        if problem != Problem.Q_NOT_FINITE:
            sv[SV.prev_t], sv[SV.has_prev] = t, 1.0
            for j in range(3):
                prev_q[j] = x[j]
        s[L.sensed] = 1.0
    ok = sv[SV.safe] == 0.0
    ramping = t < s[L.ramp]
    xi = s[L.xi:L.xi + 6]
    tau = s[L.tau:L.tau + 3]
    pushed, u_h, gravity, u_r, zeros = scratch[0], scratch[1], scratch[2], scratch[3], scratch[4]
    pushed[:] = 0.0
    if s[L.person] != 0.0:
        if ok and not ramping:
            if s[L.person] == SPRING:
                pk.spring_torque(spring, x, pushed)
            else:
                need = pk.realistic_torque(t, x, xi_star, seen, pstate, pclock, pp, gains, lag,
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
            _trip(s, sv, t, problem, -1, x, prev_q, 0.0)
            tau[:] = 0.0
        elif problem == Problem.CLAMPED:
            tau[:] = clamped
            flags |= SATURATED
        if sv[SV.safe] != 0.0:  # the clamp tripped it this tick
            _safe_torque(sv, x, damping, tau_max, tau)
            gravity[:] = 0.0
    else:
        _safe_torque(sv, x, damping, tau_max, tau)
    if sv[SV.safe] != 0.0:
        flags |= SAFE
    if s[L.twin] != 0.0:
        for j in range(3):
            w[_W.cmd + j] = tau[j] if s[L.enabled] != 0.0 else 0.0
    record(row, t, x, u_h, tau, gravity, xi, xi_star, theta, flags, push)
    s[L.sensed] = 0.0
    return DONE


#: without the GIL: a simulated study's participants run as threads of one process
#: (``study.engine.Engine(threads=True)``), each trial in here, side by side
@_kernel(types.UniTuple(_I, 2)(_I, _I, _F, _M, _M, _M, *_ARGS), trial=True)
def run_ticks(k0, k1, dt, rows, xi_star, noise, s, w, p, buf, tpa, sv, prev_q, bounds, soft,
              tau_max, damping, joint, clamped, eb, ea, ez, width, filtered, seen, pstate,
              pclock, pp, gains, lag, draws, spring, kind, K, theta, clocks, params, rule, share,
              buffer, H, mu, step_dt, theta0, work, scratch):
    """Ticks k0 … k1 − 1 of an unpaced run (``step`` at t = k·dt into ``rows[k]``, with
    ``xi_star[k]`` and, where the twin senses current, ``noise[k]``); returns (the tick
    reached, ``DONE`` or why it stopped there: tick k then resumes where it stopped)."""
    for k in range(k0, k1):
        noise_k = noise[k] if noise.shape[0] > k else noise[0]
        got = step(k * dt, dt, math.nan, rows[k], xi_star[k], noise_k, s, w, p, buf, tpa, sv,
                   prev_q, bounds, soft, tau_max, damping, joint, clamped, eb, ea, ez, width,
                   filtered, seen, pstate, pclock, pp, gains, lag, draws, spring, kind, K, theta,
                   clocks, params, rule, share, buffer, H, mu, step_dt, theta0, work, scratch)
        if got != DONE:
            return k, got
    return k1, DONE


def live_for(controller) -> bool:
    """Whether ``CompiledTick.tick`` runs exactly what ``controller.python_tick`` would: the
    OpenWrist twin (no reading fault hook; any person of ``make_participant``: none, the
    realistic one or the spring to the handle) or the OpenWrist itself (nobody simulated: a
    real person), no estimator or the current-sense one, a supervisor, and a strategy with a
    kernel (``Strategy.kernel_state``)."""
    c = controller
    sup, person, est, robot = c.supervisor, c.participant, c.estimator, c.robot
    if type(robot) is OpenWristTwin:
        sensed = robot.reading_fault is None and robot.safe_action == "damp"
        person_ok = person is None or type(person) in (RealisticParticipant,
                                                      VirtualSpringParticipant)
    else:
        sensed, person_ok = type(robot) is OpenWrist, person is None
    return (TICK == "compiled" and not numba.config.DISABLE_JIT and sensed and person_ok
            and (est is None or (type(est) is HumanTorqueEstimator and est.n == 3))
            and sup is not None and c.strategy.kernel_state() is not None)


def compiled_for(controller) -> bool:
    """Whether ``CompiledTick.run`` runs a whole trial of ``controller`` exactly as its ticks
    would: ``live_for`` it, on the twin, unpaced (a supervisor without a clock)."""
    c = controller
    return (live_for(c) and type(c.robot) is OpenWristTwin and c.supervisor.clock is None)


#: where each of ``step``'s arguments after the tick's own six sits in ``CompiledTick.args``
_AT = {name: i for i, name in enumerate(list(inspect.signature(step).parameters)[6:])}

#: placeholders where a controller has no person, no estimator or no current sense: ``step``
#: never writes them, so every instance (and thread) may share them
_NO_PERSON = (np.zeros((1, 2)), np.zeros(4, np.int64), np.zeros(1), np.zeros(pk.TRAIT.size),
              np.zeros((3, 3)), np.zeros((2, 3)), np.zeros((0, 3)), np.zeros((4, 3)))
_NO_ESTIMATE = (np.zeros(3), np.zeros(3), np.zeros((3, 2)), np.zeros(3), np.zeros(3))
_NO_NOISE = np.zeros((1, 3))


class CompiledTick:
    """The compiled tick of one controller (``live_for`` it): ``tick`` runs one tick (the live
    loop's, through ``Controller.tick``), ``run`` the ticks of a whole unpaced trial into
    ``rows`` (``compiled_for`` it; ``steps`` ticks long).

    It takes the objects' state at its first tick (so a caller may set up the controller, e.g.
    ``fresh``, after making it) and keeps it in its arrays; the supervisor's, the twin's, the
    estimator's and the person's arrays it moves in place, and hands back the rest — the
    strategy's θ and clock, ξ, the last reading, the person's effort and contact — with
    ``store`` (``run`` does at its end; ``Controller.sync`` for a live run)."""

    def __init__(self, controller, steps: int = 0):
        c = self.c = controller
        self.k, self.steps = 0, int(steps)
        self.loaded = False
        self.s = np.zeros(L.size)
        self.state = named(self.s, LOOP)
        self.state["nan_at"] = -1.0
        self.tpa = np.broadcast_to(np.asarray(ow.TORQUE_PER_AMP, dtype=float), (3,)).copy()
        self.work, self.scratch = np.empty(c.m), np.zeros((5, 3))
        self.twin = type(c.robot) is OpenWristTwin
        self.noise = _NO_NOISE

    # -- the objects' state in and out ----------------------------------------------------
    def load(self) -> None:
        """Take the objects' state (the first tick does, and ``run`` each time)."""
        c, st = self.c, self.state
        robot, sup, est, person = c.robot, c.supervisor, c.estimator, c.participant
        st["ramp"], st["push"] = c.ramp, c._push
        st["fresh"] = 1.0 if c.fresh else 0.0
        st["xi"] = c.xi
        st["tripped"] = 0.0
        if self.twin:
            st["twin"] = 1.0
            st["robot_t"], st["nominal_dt"] = robot.t, robot.dt
            st["i2t_tc"], st["substeps"] = robot.i2t_time_constant, robot.substeps
            st["current"] = robot.sensor == "current"
            st["enabled"] = robot.state is RobotState.ENABLED
            if robot._reading is None:  # as ``read`` does: the reading of the state as it is
                robot._reading = np.empty(_R.size)
                hk.read(robot._w, robot._p, robot._reading)
            self.buf, w, p = robot._reading, robot._w, robot._p
        else:  # the driver's reading goes into ``buf`` before each tick
            self.buf, w, p = np.zeros(_R.size), np.zeros(_W.size), np.zeros(1)
        est_args = (est.b, est.a, est._z, est.deadband, est.filtered) if est is not None \
            else _NO_ESTIMATE
        st["estimate"] = est is not None
        if type(person) is RealisticParticipant:
            st["person"], st["person_dt"] = REALISTIC, person.dt
            st["effort"], st["contact"] = person._effort, person._contact
            person_args = (person._seen, person._state, person._clock, person._p,
                           person._gains, person._lag, person._draws, _NO_PERSON[-1])
        elif type(person) is VirtualSpringParticipant:
            st["person"] = SPRING
            person_args = (*_NO_PERSON[:-1], person.spring)
        else:
            st["person"], person_args = 0.0, _NO_PERSON
        self.ks = ks = c.strategy.kernel_state()
        K = np.ascontiguousarray(c.strategy.gain, dtype=float)
        self.args = [self.s, w, p, self.buf, self.tpa, sup.state, sup.prev_q, sup.bounds,
                     sup.soft, sup.tau_max, sup.damping, sup._joint, sup._clamped, *est_args,
                     *person_args, ks.kind, K, ks.theta, ks.clocks, ks.params, ks.rule, ks.share,
                     ks.buffer, ks.H, ks.mu, ks.step_dt, ks.theta0, self.work, self.scratch]
        assert len(self.args) == len(_AT)
        self.loaded = True

    def _person_moved(self) -> None:
        """The realistic person's arrays after a refill or a grown delay line."""
        p = self.c.participant
        self.args[_AT["seen"]:_AT["draws"] + 1] = (p._seen, p._state, p._clock, p._p, p._gains,
                                                   p._lag, p._draws)

    def _tripped(self) -> None:
        """A trip in ``step``: its cause into the supervisor (``record_trip``)."""
        st, sup = self.state, self.c.supervisor
        st["tripped"] = 0.0
        j = int(st["trip_joint"])
        cause = sup.describe(Problem(int(st["trip_problem"])), j, st["trip_q"], st["trip_qd"],
                             st["trip_step"], st["trip_elapsed"])
        sup.record_trip(cause, float(st["trip_t"]))

    def _resolve(self, got: int) -> None:
        """Give ``step`` what it stopped for (``NEEDS_DRAWS``/``NEEDS_ROOM``/``REFUSED``)."""
        if got == NEEDS_DRAWS:
            self.c.participant._refill()
            self._person_moved()
        elif got == NEEDS_ROOM:
            self.c.participant._grow_delay_line()
            self._person_moved()
        elif got == REFUSED:
            self.c.strategy._reject(self.state["x"].copy(), np.zeros(3))

    def store(self) -> None:
        """Hand back what only these arrays hold: the strategy's θ and clock, ξ, the twin's
        clock, the last reading and the person's effort and contact."""
        if not self.loaded:
            return
        c, st = self.c, self.state
        robot, person = c.robot, c.participant
        c.fresh = bool(st["fresh"])
        if self.twin:
            robot.t = float(st["robot_t"])
            robot._reading = self.buf
        if type(person) is RealisticParticipant:
            person._effort, person._contact = float(st["effort"]), float(st["contact"])
        c.strategy.load_kernel_state(self.ks)
        c.xi = st["xi"].copy()
        if self.twin and st["reads"] > 0:  # (the driver's reading is the controller's already;
            # ``row`` stays: a run's ticks write their own rows, not it)
            c.reading = Reading.of_state(robot.t, st["x"].copy(), st["tau_h"].copy())
            robot._read_q, robot._read_g = c.reading.q, self.buf[_R.g:_R.g + 3].copy()

    # -- one tick (the live loop) ------------------------------------------------------------
    def tick(self, t: float, dt: float, row: np.ndarray, xi_star: np.ndarray) -> None:
        """Tick at trial time t, dt after the previous tick, into ``row``: on the twin inside
        ``step``; on the OpenWrist its driver reads before and writes after."""
        c = self.c
        if not self.loaded:
            self.load()
        args, robot, sup = self.args, c.robot, c.supervisor
        if self.twin:
            buf = robot._reading
            if buf is not self.buf:  # the twin was set or moved from outside
                if buf is None:  # (``set_state``): as ``read`` does, the state as it is
                    hk.read(robot._w, robot._p, self.buf)
                    robot._reading = self.buf
                else:
                    self.buf = args[_AT["buf"]] = buf
            s = self.s
            s[L.robot_t] = robot.t
            s[L.enabled] = robot.state is RobotState.ENABLED
            # one draw of 3 per read, as the twin's own ``read`` (the same stream)
            noise = robot.rng.normal(0.0, robot.current_noise, 3) if s[L.current] \
                else _NO_NOISE[0]
            person = c.participant
            if type(person) is VirtualSpringParticipant and person.spring is not \
                    args[_AT["spring"]]:
                args[_AT["spring"]] = person.spring  # the handle moved
        else:
            r = c.reading = robot.read()
            buf = self.buf
            buf[_R.x:_R.x + 6] = r.x
            buf[_R.g:_R.g + 3] = robot.gravity(r.q)
            buf[_R.tau_h:_R.tau_h + 3] = r.tau_h
            noise = _NO_NOISE[0]
        args[_AT["K"]] = c.strategy.gain  # (a test may change it between ticks)
        now = sup.clock() if sup.clock is not None else math.nan
        while (got := step(t, dt, now, row, xi_star, noise, *args)) != DONE:
            self._resolve(got)  # (a refusal raises there)
        if self.s[L.tripped]:
            self._tripped()
        if self.twin:
            robot.t = self.s[L.robot_t]
        else:
            robot.write(self.s[L.tau:L.tau + 3])

    # -- a whole unpaced trial ---------------------------------------------------------------
    def run(self, until: int | None = None) -> np.ndarray:
        """Tick on to ``until`` (default: the trial's end); returns ``rows``."""
        c = self.c
        if self.k == 0:
            self.rows = np.zeros((self.steps, c.width))
            self.xi_star = np.ascontiguousarray(
                c.correct.sample(c.theta_star, np.arange(self.steps) * c.dt))
            robot = c.robot
            if robot.sensor == "current":  # the stream of one draw of 3 per read, all at once
                self.noise = robot.rng.normal(0.0, robot.current_noise, (self.steps, 3))
        until = self.steps if until is None else min(int(until), self.steps)
        self.load()
        try:
            while self.k < until:
                self.k, got = run_ticks(self.k, until, c.dt, self.rows, self.xi_star,
                                        self.noise, *self.args)
                if self.s[L.tripped]:
                    self._tripped()
                self._resolve(got)
        finally:
            self.store()
        return self.rows

    def inject_nan_reading(self, k: int) -> None:
        """Fault injection for tests: read k (from 0) sees q[0] as NaN (``reading_fault``'s
        effect)."""
        self.state["nan_at"] = float(k)
