"""The compiled trial (``hardware.control.compiled_tick``) against the Python tick, its reference of
record (``Controller.tick``): the same samples bit for bit, on every study strategy × task, with
either twin sensor, with and without a person, and with faults injected (an e-stop, a stall's
trip, a NaN reading, a joint driven into its soft limit, one too fast) — and the same state left
behind in the supervisor, the strategy, the person and the twin.

Both paths run the same kernels in the same order, and the Python tick's own arithmetic is
NumPy's elementwise operations, each correctly rounded, that the compiled loop repeats one by
one (numba compiles without fast-math): so exact equality holds on any machine and is what is
asserted (with ``NUMBA_DISABLE_JIT=1`` both are interpreted: equal too).
"""

import dataclasses
import math

import numpy as np
import pytest

from hardware.control import compiled_tick
from hardware.control.controller import Controller
from hardware.control.samples import INTERACTING, SAFE
from hardware.control.trial import build_family, build_strategy
from hardware.robots.robot import Reading
from hardware.robots.twin import OpenWristTwin
from person.models import RealisticParticipant
from study.protocol import load_protocol

PROTOCOL = load_protocol()
DT = PROTOCOL.dt


def _controller(strategy, task, *, sensor="current", person=True, seed=5, duration=3.0,
                q0=None, qd0=None, ramp=0.5):
    spec = dataclasses.replace(PROTOCOL.trial_spec(strategy, task), duration=duration)
    robot = OpenWristTwin(seed=seed, sensor=sensor)
    if q0 is not None:
        robot.set_state(q0, qd0)
    robot.enable()
    participant = RealisticParticipant(seed=seed + 100) if person else None
    if participant is not None:
        participant.reset(seed + 7)
    c = Controller(robot, build_strategy(spec), correct=build_family(spec),
                   theta_star=spec.theta_star, participant=participant, ramp=ramp,
                   interaction_threshold=spec.interaction_threshold, dt=spec.dt)
    return c, int(round(duration / spec.dt))


def _python(c, steps, at=None, fault=None):
    """The reference: ``Controller.tick`` once per tick, ``fault(c, t)`` before tick ``at``."""
    rows = np.zeros((steps, c.width))
    xi_star = c.correct.sample(c.theta_star, np.arange(steps) * c.dt)
    for k in range(steps):
        if k == at:
            fault(c, k * c.dt)
        c.python_tick(k * c.dt, c.dt, rows[k], xi_star[k])
    return rows


def _jit() -> bool:
    """Whether ``Controller.run`` takes the compiled loop at all (not with LQRL_TICK=python or
    NUMBA_DISABLE_JIT=1; the comparisons below run ``CompiledTick`` either way)."""
    return compiled_tick.TICK == "compiled" and not compiled_tick.numba.config.DISABLE_JIT


def _compiled(c, steps, at=None, fault=None):
    assert compiled_tick.compiled_for(c) or not _jit()
    trial = compiled_tick.CompiledTick(c, steps)
    if at is not None:
        trial.run(at)
        fault(c, at * c.dt)
    return trial.run()


def _assert_same(a, b, rows_a, rows_b):
    np.testing.assert_array_equal(rows_a, rows_b)
    sa, sb = a.supervisor, b.supervisor
    assert (sa.safe, sa.fault, sa.history) == (sb.safe, sb.fault, sb.history)
    np.testing.assert_array_equal(sa.state, sb.state)
    np.testing.assert_array_equal(sa.prev_q, sb.prev_q)
    np.testing.assert_array_equal(sa.bounds, sb.bounds)
    np.testing.assert_array_equal(a.strategy.theta, b.strategy.theta)
    assert a.strategy.tau == b.strategy.tau
    np.testing.assert_array_equal(a.xi, b.xi)
    np.testing.assert_array_equal(a.row, b.row)
    np.testing.assert_array_equal(a.robot._w, b.robot._w)
    assert a.robot.t == b.robot.t
    np.testing.assert_array_equal(a.reading.x, b.reading.x)
    if a.participant is not None:
        assert (a.participant.effort, a.participant.contact) == (
            b.participant.effort, b.participant.contact)
        np.testing.assert_array_equal(a.participant._lag, b.participant._lag)
    if a.estimator is not None:
        np.testing.assert_array_equal(a.estimator._z, b.estimator._z)


@pytest.mark.parametrize("task", list(PROTOCOL.tasks))
@pytest.mark.parametrize("strategy", PROTOCOL.strategies)
def test_every_strategy_and_task_gives_the_python_ticks_samples(strategy, task):
    a, steps = _controller(strategy, task)
    b, _ = _controller(strategy, task)
    assert compiled_tick.compiled_for(b) or not _jit()
    rows_a, rows_b = _python(a, steps), _compiled(b, steps)
    assert np.any(rows_a[:, -2].astype(int) & INTERACTING), "the person must push"
    _assert_same(a, b, rows_a, rows_b)


@pytest.mark.parametrize("sensor,person", [("ideal", True), ("current", False),
                                           ("ideal", False)])
def test_either_sensor_with_or_without_a_person(sensor, person):
    a, steps = _controller("lqrl", "global", sensor=sensor, person=person)
    b, _ = _controller("lqrl", "global", sensor=sensor, person=person)
    _assert_same(a, b, _python(a, steps), _compiled(b, steps))


def test_a_trial_run_in_pieces_is_the_trial_run_at_once():
    a, steps = _controller("deform", "local")
    b, _ = _controller("deform", "local")
    trial = compiled_tick.CompiledTick(b, steps)
    for k in (1, 700, 701, 2500):
        trial.run(k)
    _assert_same(a, b, _python(a, steps), trial.run())


def _estop(c, t):
    c.supervisor.estop(t)


def _stall(c, t):
    """What the clocked check of a paced loop does on a stall (``Supervisor.check``)."""
    c.supervisor.trip("stalled tick: no tick for 312.0 ms", t)


@pytest.mark.parametrize("fault", [_estop, _stall], ids=["estop", "stall"])
@pytest.mark.parametrize("strategy", PROTOCOL.strategies)
def test_a_trip_between_ticks_holds_the_robot_safe_in_both(strategy, fault):
    a, steps = _controller(strategy, "global")
    b, _ = _controller(strategy, "global")
    rows_a, rows_b = _python(a, steps, 1800, fault), _compiled(b, steps, 1800, fault)
    assert rows_a[-1, -2].astype(int) & SAFE
    _assert_same(a, b, rows_a, rows_b)


def test_a_nan_reading_trips_both_the_same_way():
    a, steps = _controller("lqrl", "timing")
    b, _ = _controller("lqrl", "timing")
    reads = []

    def nan_on_the_1234th(r):
        reads.append(r)
        if len(reads) == 1235:
            q = r.q.copy()
            q[0] = math.nan
            return Reading.of_state(r.t, np.concatenate((q, r.qd)), r.tau_h)
        return r

    a.robot.reading_fault = nan_on_the_1234th
    trial = compiled_tick.CompiledTick(b, steps)
    trial.inject_nan_reading(1234)
    rows_a, rows_b = _python(a, steps), trial.run()
    assert a.supervisor.fault.startswith("reading is not finite")
    _assert_same(a, b, rows_a, rows_b)


@pytest.mark.parametrize("q0,qd0,cause", [
    ([0.0, 1.15, 0.0], [0.0, 5.0, 0.0], "joint 1 beyond its soft limit"),
    ([0.0, 0.0, 0.0], [0.0, 0.0, 8.0], "joint 2 faster than the velocity limit"),
])
def test_a_joint_at_its_limit_or_too_fast_trips_both_the_same_way(q0, qd0, cause):
    a, steps = _controller("share", "local", q0=q0, qd0=qd0, duration=1.0)
    b, _ = _controller("share", "local", q0=q0, qd0=qd0, duration=1.0)
    rows_a, rows_b = _python(a, steps), _compiled(b, steps)
    assert a.supervisor.fault.startswith(cause)
    _assert_same(a, b, rows_a, rows_b)


def test_controller_run_takes_the_compiled_loop_only_where_it_is_the_same_tick():
    c, _ = _controller("lqrl", "global")
    assert compiled_tick.compiled_for(c) == _jit()
    c.robot.reading_fault = lambda r: r
    assert not compiled_tick.compiled_for(c)


@pytest.mark.parametrize("strategy", ["lqrl", "share", "deform", "impedance"])
def test_strategy_step_is_each_strategys_own_step(strategy):
    """``lqrl._compiled.strategy_step`` on a strategy's ``kernel_state`` against its ``step``,
    tick for tick, on random states and pushes (some ticks without one)."""
    from lqrl._compiled import strategy_step
    from lqrl.strategies import make_strategy
    from lqrl.trajectories import WristFamily

    spec = PROTOCOL.trial_spec("lqrl", "timing")
    options = {"lqrl": {"rule": build_strategy(spec).rule}}.get(strategy, {})
    a, b = (make_strategy(strategy, WristFamily(), spec.theta0, np.asarray(spec.gain), **options)
            for _ in range(2))
    ks = b.kernel_state()
    rng = np.random.default_rng(4)
    work, xi, u_r = np.empty(7), np.empty(6), np.empty(3)
    for k in range(1500):
        t, x = k * DT, rng.normal(0, 0.3, 6)
        u_h = rng.normal(0, 1.0, 3) * (k % 3 != 0)
        u_ref, xi_ref = a.step(t, x, u_h, DT)
        got = strategy_step(ks.kind, t, x, u_h, DT, b.gain, ks.theta, ks.clocks, ks.params,
                            ks.rule, ks.share, ks.buffer, ks.H, ks.mu, ks.step_dt, ks.theta0,
                            work, xi, u_r)
        assert got == (1 if strategy == "share" and a.interacting else 0)
        np.testing.assert_array_equal(u_r, u_ref)
        np.testing.assert_array_equal(xi, xi_ref)
        np.testing.assert_array_equal(ks.theta, a.theta)
        assert ks.clocks[0] == a.tau
    b.load_kernel_state(ks)
    assert b.tau == a.tau
    assert strategy_step(ks.kind, 0.0, np.full(6, np.nan), np.zeros(3), DT, b.gain, ks.theta,
                         ks.clocks, ks.params, ks.rule, ks.share, ks.buffer, ks.H, ks.mu,
                         ks.step_dt, ks.theta0, work, xi, u_r) == -1
