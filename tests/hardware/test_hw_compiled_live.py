"""The live loop's tick compiled (``Controller.tick`` → ``CompiledTick.tick``) against the Python
tick of record (``Controller.python_tick``), tick by tick as ``hardware.realtime.loop`` calls it:
measured dt, a supervisor on a clock (stalls, heartbeats), commands between ticks (e-stop,
re-enable, a joint brought back from beyond its soft limit), every study strategy × task, the
loop's own motions (``GoTo``), the browser's drag (the spring to the handle) and the OpenWrist on
a fake Quanser card (its driver's I/O in Python around the compiled step).

Both paths run the same kernels in the same order, and where the Python tick does arithmetic
of its own (the ramp's scaling, the gravity sum, the safe state's damping, GoTo's path, the
spring's pull) it is NumPy's elementwise operations, which the compiled step repeats one by one.
Each of those is one correctly rounded IEEE-754 operation on any machine, and numba compiles
without fast-math (no fused multiply-adds, no reordered sums), so the two paths agree exactly
on any machine, not just this one: exact equality is what is asserted.
"""

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from hardware.control import compiled_tick
from hardware.control.controller import Controller
from hardware.control.motion import GoTo
from hardware.control.samples import SAFE
from hardware.control.trial import build_family, build_strategy
from hardware.robots.twin import OpenWristTwin
from hardware.safety.supervisor import Supervisor
from person.models import RealisticParticipant, VirtualSpringParticipant
from study.protocol import load_protocol

PROTOCOL = load_protocol()
FAKE = str(Path(__file__).parent / "fake_quanser")


def _jit() -> bool:
    return compiled_tick.TICK == "compiled" and not compiled_tick.numba.config.DISABLE_JIT


class Clock:
    """The supervisor's clock, moved by the test (one per path: both see the same times)."""

    def __init__(self):
        self.now = 50.0

    def __call__(self):
        return self.now


def _pair(make):
    """Two identical set-ups from ``make()`` → (robot, controller, clock): a for the Python
    tick, b for the compiled one."""
    return make(), make()


def _trial(strategy, task, *, person="realistic", sensor="current", seed=3, q0=None,
           duration=4.0):
    def make():
        spec = dataclasses.replace(PROTOCOL.trial_spec(strategy, task), duration=duration,
                                   ramp=0.5)
        robot = OpenWristTwin(seed=seed, sensor=sensor)
        if q0 is not None:
            robot.set_state(q0)
        robot.enable()
        clock = Clock()
        sup = Supervisor(robot, clock=clock)
        who = {"realistic": lambda: RealisticParticipant(seed=seed + 1),
               "spring": VirtualSpringParticipant, "none": lambda: None}[person]()
        c = Controller(robot, build_strategy(spec), correct=build_family(spec),
                       theta_star=spec.theta_star, participant=who, supervisor=sup,
                       ramp=spec.ramp, interaction_threshold=spec.interaction_threshold,
                       dt=spec.dt)
        return robot, c, clock
    return _pair(make)


def _run(pair, ticks, between=None, seed=0, beats=lambda i: i % 100 == 0,
         compiled_to_the_end=True):
    """Tick both the loop's way: measured dt (1 ms ± jitter, the clock moved by it), a heartbeat
    before the ticks i that ``beats`` (every 100 ms); ``between(i, robot, controller, clock)``
    before tick i on each. Returns the two paths' rows."""
    rng = np.random.default_rng(seed)
    dts = 1e-3 + rng.uniform(-2e-5, 2e-5, ticks)
    out = []
    for (robot, c, clock), tick in zip(pair, ("python_tick", "tick"), strict=True):
        rows, t = np.zeros((ticks, c.width)), 0.0
        for i in range(ticks):
            if between is not None:
                between(i, robot, c, clock)
            clock.now += dts[i]
            if beats(i):
                c.supervisor.heartbeat()
            getattr(c, tick)(t, dts[i], rows[i])
            t += dts[i]
        out.append(rows)
    b = pair[1][1]
    if compiled_to_the_end:
        assert isinstance(b._compiled, compiled_tick.CompiledTick) == _jit()
    b.sync()
    return out


def _assert_same(pair, rows):
    (ra, a, _), (rb, b, _) = pair
    np.testing.assert_array_equal(rows[0], rows[1])
    sa, sb = a.supervisor, b.supervisor
    assert (sa.fault, sa.history) == (sb.fault, sb.history)
    for name in ("state", "prev_q", "bounds"):
        np.testing.assert_array_equal(getattr(sa, name), getattr(sb, name))
    np.testing.assert_array_equal(a.strategy.theta, b.strategy.theta)
    assert a.strategy.tau == b.strategy.tau
    np.testing.assert_array_equal(a.xi, b.xi)
    np.testing.assert_array_equal(a.reading.x, b.reading.x)
    if isinstance(ra, OpenWristTwin):
        np.testing.assert_array_equal(ra._w, rb._w)
        assert ra.t == rb.t
    if isinstance(a.participant, RealisticParticipant):
        assert (a.participant.effort, a.participant.contact) == (
            b.participant.effort, b.participant.contact)


@pytest.mark.parametrize("task", list(PROTOCOL.tasks))
@pytest.mark.parametrize("strategy", PROTOCOL.strategies)
def test_every_strategy_and_task_ticks_live_as_the_python_tick(strategy, task):
    pair = _trial(strategy, task)
    rows = _run(pair, 3000)
    assert np.any(rows[0][:, 7:10] != 0)  # the person pushed: u_h measured
    _assert_same(pair, rows)


def test_a_stall_trips_both_and_a_reenable_goes_on():
    def between(i, robot, c, clock):
        if i == 1500:
            clock.now += 0.3  # no tick for 300 ms: beyond the twin's 250 ms
        if i == 2100:
            c.supervisor.reenable(robot.read())

    pair = _trial("lqrl", "global")
    rows = _run(pair, 3000, between)
    sup = pair[0][1].supervisor
    assert sup.history[0][1].startswith("stalled tick: no tick for 30")
    flags = rows[0][:, -2].astype(int)
    assert not flags[1499] & SAFE and flags[1500] & SAFE and not flags[2100] & SAFE
    _assert_same(pair, rows)


def test_a_lost_heartbeat_trips_both():
    def between(i, robot, c, clock):
        if i == 1800:
            c.supervisor.reenable(robot.read())

    pair = _trial("share", "local")
    rows = _run(pair, 2500, between, beats=lambda i: i % 100 == 0 and not 1200 <= i < 1600)
    sup = pair[0][1].supervisor
    assert sup.history[0][1].startswith("lost heartbeat: none for 0.25")
    assert not sup.safe
    _assert_same(pair, rows)


def test_an_estop_and_a_reenable_between_ticks_in_both():
    def between(i, robot, c, clock):
        if i == 900:
            c.supervisor.estop(0.9)
        if i == 1400:
            c.supervisor.reenable(robot.read())

    pair = _trial("deform", "timing")
    rows = _run(pair, 2500, between)
    assert pair[0][1].supervisor.history[0][1] == "e-stop pressed"
    assert not pair[0][1].supervisor.safe
    _assert_same(pair, rows)


def test_a_joint_beyond_its_soft_limit_trips_and_comes_back_the_same_in_both():
    """The loop's re-enable: the robot left beyond a soft limit, the limit follows it back
    inside while ``GoTo`` brings it there (the supervisor's recovery, in the compiled step)."""
    def make():
        robot = OpenWristTwin(seed=2, sensor="current")
        robot.set_state([0.0, 1.185, 0.0])
        robot.enable()
        clock = Clock()
        sup = Supervisor(robot, clock=clock)
        sup.trip("joint 1 beyond its soft limit (67.9°)", 0.0)
        sup.reenable(robot.read())
        assert sup.recovering
        goal = np.clip(robot.read().q, sup.q_lo, sup.q_hi)
        s = GoTo(robot.read().q, goal, 2.0)
        c = Controller(robot, s, correct=s.family, theta_star=s._theta(goal),
                       supervisor=sup, dt=1e-3)
        return robot, c, clock

    pair = _pair(make)
    start = pair[0][1].supervisor.limits_in_force[1][1]
    rows = _run(pair, 2500)
    for _, c, _ in pair:  # brought back to the soft limit: its limit followed it in
        sup = c.supervisor
        assert not sup.safe and sup.limits_in_force[1][1] < start - 0.01
    _assert_same(pair, rows)


def test_the_drag_handle_moves_and_lets_go_the_same_in_both():
    def between(i, robot, c, clock):
        if i == 700:
            c.participant.set_handle([0.3, np.nan, -0.2])
        if i == 1500:
            c.participant.set_handle([np.nan, 0.4, np.nan])
        if i == 2200:
            c.participant.set_handle(None)

    pair = _trial("lqrl", "local", person="spring", sensor="ideal")
    rows = _run(pair, 2800, between)
    assert np.any(rows[0][800:1500, 7] != 0)
    _assert_same(pair, rows)


def test_a_fault_hook_set_mid_run_hands_over_to_the_python_tick():
    def nan_once(r):
        robot.reading_fault = None
        return dataclasses.replace(r, q=r.q * np.nan)

    def between(i, robot_now, c, clock):
        nonlocal robot
        if i == 1000:
            robot = robot_now
            robot.reading_fault = nan_once

    robot = None
    pair = _trial("share", "global", person="none")
    rows = _run(pair, 1500, between, compiled_to_the_end=False)
    assert pair[1][1]._compiled is False
    assert pair[0][1].supervisor.fault.startswith("reading is not finite")
    _assert_same(pair, rows)


@pytest.fixture
def hil(monkeypatch):
    """The fake Quanser SDK, for this test only."""
    monkeypatch.syspath_prepend(FAKE)
    for name in [m for m in sys.modules if m == "quanser" or m.startswith("quanser.")]:
        del sys.modules[name]
    import quanser.hardware as fake
    fake.instances.clear()
    fake.HIL.fail_open = False
    yield fake
    for name in [m for m in sys.modules if m == "quanser" or m.startswith("quanser.")]:
        del sys.modules[name]


def test_the_openwrist_ticks_with_its_driver_around_the_compiled_step(hil):
    """The real driver on a fake card: what is written to the card, tick by tick, and the
    trip that disables the amplifiers, are the same."""
    from hardware.robots.openwrist import OpenWrist

    def make():
        robot = OpenWrist(offsets=[0.0, 0.0, 0.0])
        robot.open()
        robot.enable()
        clock = Clock()
        sup = Supervisor(robot, clock=clock)
        spec = PROTOCOL.trial_spec("lqrl", "global")
        c = Controller(robot, build_strategy(spec), correct=build_family(spec),
                       theta_star=spec.theta_star, supervisor=sup, ramp=0.2,
                       interaction_threshold=spec.interaction_threshold, dt=spec.dt)
        return robot, c, clock

    def between(i, robot, c, clock):
        if i == 400:
            robot.card.counts[1] += 2.0  # a push: the wrist moves under the person's hand
        if i == 900:
            c.supervisor.estop(0.9)

    pair = _pair(make)
    rows = _run(pair, 1200, between)
    cards = hil.instances[-2:]
    np.testing.assert_array_equal(*(np.array([c[3] for c in card.calls
                                              if c[0] == "write_analog"]) for card in cards))
    for robot, c, _ in pair:
        assert c.supervisor.fault == "e-stop pressed" and not robot.card.enabled.any()
        robot.close()
    _assert_same(pair, rows)


def test_the_loop_s_controllers_all_tick_compiled():
    """What ``hardware.realtime.loop`` makes: the hold between trials (``GoTo``) and each study
    strategy's trial, on the twin with the spring or the realistic person."""
    if not _jit():
        pytest.skip("the compiled tick is off (LQRL_TICK=python or NUMBA_DISABLE_JIT=1)")
    robot = OpenWristTwin(seed=1, sensor="current")
    robot.enable()
    sup = Supervisor(robot, clock=Clock())
    s = GoTo(np.zeros(3), np.zeros(3), 0.0)
    for person in (VirtualSpringParticipant(), RealisticParticipant(seed=1)):
        hold = Controller(robot, s, correct=s.family, theta_star=s._theta(np.zeros(3)),
                          participant=person, supervisor=sup)
        assert compiled_tick.live_for(hold)
        for strategy in PROTOCOL.strategies:
            spec = PROTOCOL.trial_spec(strategy, "global")
            c = Controller(robot, build_strategy(spec), correct=build_family(spec),
                           theta_star=spec.theta_star, participant=person, supervisor=sup)
            assert compiled_tick.live_for(c), strategy
    assert not math.isnan(robot.t)


def test_the_compiled_tick_loads_with_the_controller_not_in_a_first_tick():
    """Its kernels take ~0.6 s to load: in the first tick of the loop that would be a stall
    (and on the OpenWrist, enabled by then, a Q8-USB watchdog expiry), so importing the
    controller, which the loop's child does before it enables the robot, loads them."""
    import subprocess

    done = subprocess.run(
        [sys.executable, "-c", "import sys, hardware.control.controller; "
         "print('hardware.control.compiled_tick' in sys.modules)"],
        capture_output=True, text=True, check=True, timeout=120)
    assert done.stdout.strip() == "True"
