"""The supervisor: each fault injected into the twin puts it in the safe state within the tick
that sees it, records the cause, and needs an explicit re-enable."""

import dataclasses
import math

import numpy as np
import pytest

from hardware.control.controller import Controller
from hardware.control.samples import SAFE, SATURATED, row_slices
from hardware.control.trial import TrialSpec, build_family, build_strategy
from hardware.robots import owparams as ow
from hardware.robots.openwrist import OpenWrist
from hardware.robots.robot import RobotState
from hardware.robots.twin import OpenWristTwin
from hardware.safety.supervisor import Supervisor
from lqrl.errors import InputError

THETA0 = (0.2, 0.2, 0.0, 0.0, 0.0, 0.0, 1.0)
GAIN = ((6.25, 0, 0, 0.29, 0, 0), (0, 5.0, 0, 0, 0.25, 0), (0, 0, 5.0, 0, 0, 0.0625))


class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def _setup(gain=GAIN, clock=None, robot=None):
    spec = TrialSpec("impedance", THETA0, THETA0, gain, ramp=0.0)
    tw = robot if robot is not None else OpenWristTwin(q0=[0.0, 0.2, 0.0])
    tw.enable()
    sup = Supervisor(tw, clock=clock)
    c = Controller(tw, build_strategy(spec), correct=build_family(spec), theta_star=THETA0,
                   supervisor=sup)
    return tw, sup, c


def _ticks(c, k0, k1, clock=None):
    rows = []
    for k in range(k0, k1):
        if clock is not None:
            clock.now += 1e-3
        rows.append(c.tick(k * 1e-3).copy())
    return np.array(rows)


def _flags(c, rows):
    return rows[:, row_slices(c.n, c.m)["flags"].start].astype(int)


def _assert_safe_now(tw, sup, cause, c):
    assert sup.safe and cause in sup.fault
    # the torque written in that same tick is the damping of what the tick read, only
    c.sync()
    qd = np.nan_to_num(c.reading.qd, nan=0.0, posinf=0.0, neginf=0.0)
    np.testing.assert_allclose(tw.tau_cmd, -sup.damping * qd, atol=1e-12)


@pytest.mark.parametrize(
    "fault, cause",
    [
        (lambda r: dataclasses.replace(r, q=r.q * np.nan), "not finite"),
        (lambda r: dataclasses.replace(r, qd=r.qd + np.inf), "not finite"),
        (lambda r: dataclasses.replace(r, q=r.q + np.array([0.3, 0.0, 0.0])), "impossible jump"),
        (lambda r: dataclasses.replace(r, tau_h=np.array([np.nan, 0, 0])), "human torque"),
    ],
    ids=["nan-q", "inf-qd", "jump", "nan-torque"],
)
def test_bad_readings_trip_within_the_tick(fault, cause):
    tw, sup, c = _setup()
    rows = _ticks(c, 0, 200)
    assert not np.any(_flags(c, rows) & SAFE)
    tw.reading_fault = fault
    row = c.tick(0.2)
    assert int(row[row_slices(c.n, c.m)["flags"].start]) & SAFE
    _assert_safe_now(tw, sup, cause, c)
    assert np.all(np.isfinite(tw.tau_cmd))
    # the fault goes away: the robot stays safe until someone re-enables it
    tw.reading_fault = None
    rows = _ticks(c, 201, 300)
    assert np.all(_flags(c, rows) & SAFE)
    sup.reenable(tw.read())
    rows = _ticks(c, 300, 400)
    assert not np.any(_flags(c, rows) & SAFE)
    assert sup.history and cause in sup.history[0][1]


def test_soft_joint_limit_trips_and_reenable_lets_the_joint_come_back_but_not_go_further():
    tw, sup, c = _setup(robot=OpenWristTwin(q0=[0.0, 0.0, 0.0]))
    _ticks(c, 0, 10)
    outside = ow.Q_MAX[2] - math.radians(0.5)  # inside the 1° margin, short of the hard stop
    tw.set_state([0.0, 0.0, outside])
    sup.restart()  # a teleport, not a jump
    c.tick(0.01)
    _assert_safe_now(tw, sup, "soft limit", c)
    # re-enabled where it lies (e.g. an unpowered wrist that sagged there): recovering
    sup.reenable(tw.read())
    assert not sup.safe and sup.recovering
    # further out than where it was re-enabled (beyond the 2° tolerance): trips again
    tw.set_state([0.0, 0.0, outside + math.radians(2.5)])
    sup.restart()
    c.tick(0.02)
    assert sup.safe and "soft limit" in sup.fault
    # back where it was and re-enabled, it comes in: the normal limit is in force again
    tw.set_state([0.0, 0.0, outside])
    sup.reenable(tw.read())
    tw.set_state([0.0, 0.0, 0.3])
    sup.restart()
    c.tick(0.03)
    assert not sup.safe and not sup.recovering
    tw.set_state([0.0, 0.0, outside])
    sup.restart()
    c.tick(0.04)
    assert sup.safe and "soft limit" in sup.fault


def test_reenable_is_refused_for_a_joint_read_beyond_its_hard_stop():
    tw, sup, c = _setup(robot=OpenWristTwin(q0=[0.0, 0.0, 0.0]))
    sup.estop()
    reading = tw.read()
    reading.q[1] = ow.Q_MAX[1] + 0.1
    with pytest.raises(InputError, match="hard stop"):
        sup.reenable(reading)
    assert sup.safe


def test_velocity_limit_trips_and_damping_slows_the_joint():
    tw, sup, c = _setup()
    _ticks(c, 0, 10)
    tw.set_state([0.0, 0.2, 0.0], [0.0, 0.0, ow.QD_MAX[2] + 0.5])
    c.tick(0.01)
    _assert_safe_now(tw, sup, "velocity", c)
    v0 = abs(tw.qd[2])
    _ticks(c, 11, 60)
    assert abs(tw.qd[2]) < v0


def test_stalled_tick_trips_a_physical_robot_at_10_ms():
    clock = FakeClock()
    tw = OpenWristTwin(q0=[0.0, 0.2, 0.0])
    tw.stall_limit = OpenWrist.stall_limit  # as the OpenWrist: 10 ms
    tw, sup, c = _setup(clock=clock, robot=tw)
    _ticks(c, 0, 100, clock)
    assert not sup.safe
    clock.now += 0.015  # the loop froze for 15 ms
    c.tick(0.1)
    _assert_safe_now(tw, sup, "stalled tick", c)


def test_the_twin_trips_only_beyond_its_own_stall_limit():
    clock = FakeClock()
    tw, sup, c = _setup(clock=clock)
    assert sup.stall == OpenWristTwin.stall_limit == 0.250
    _ticks(c, 0, 100, clock)
    clock.now += 0.015  # a loaded machine's stall: its time pauses (hardware.realtime.process)
    c.tick(0.1)
    assert not sup.safe
    _ticks(c, 101, 110, clock)
    clock.now += 0.3
    c.tick(0.11)
    _assert_safe_now(tw, sup, "stalled tick", c)


def test_lost_heartbeat_trips_once_armed():
    clock = FakeClock()
    tw, sup, c = _setup(clock=clock)
    _ticks(c, 0, 400, clock)  # no heartbeat ever: not armed
    assert not sup.safe
    sup.heartbeat()
    for k in range(400, 700):  # the app beats at 20 Hz
        if k % 50 == 0:
            sup.heartbeat()
        clock.now += 1e-3
        c.tick(k * 1e-3)
    assert not sup.safe
    for k in range(700, 960):  # then stops
        clock.now += 1e-3
        c.tick(k * 1e-3)
        if sup.safe:
            break
    _assert_safe_now(tw, sup, "heartbeat", c)
    assert clock.now - sup.last_heartbeat == pytest.approx(0.251, abs=1.5e-3)
    with pytest.raises(InputError, match="heartbeat"):
        sup.reenable(tw.read())
    sup.heartbeat()
    sup.reenable(tw.read())
    assert not sup.safe


def test_estop_trips_at_the_next_tick_and_needs_reenable():
    tw, sup, c = _setup()
    _ticks(c, 0, 100)
    sup.estop()
    c.tick(0.1)
    _assert_safe_now(tw, sup, "e-stop", c)
    rows = _ticks(c, 101, 200)
    assert np.all(_flags(c, rows) & SAFE)


def test_torque_is_saturated_not_tripped():
    big = tuple(tuple(100.0 * v for v in row) for row in GAIN)
    tw, sup, c = _setup(gain=big, robot=OpenWristTwin(q0=[0.3, -0.2, 0.1]))
    row = c.tick(0.0)
    assert int(row[row_slices(c.n, c.m)["flags"].start]) & SATURATED and not sup.safe
    assert np.all(np.abs(tw.tau_cmd) <= ow.TAU_PEAK + 1e-12)


def test_a_real_robot_is_disabled_within_the_tick():
    tw = OpenWristTwin(q0=[0.0, 0.2, 0.0])
    tw.safe_action = "disable"  # as the OpenWrist does
    tw, sup, c = _setup(robot=tw)
    _ticks(c, 0, 10)
    sup.estop()
    c.tick(0.01)
    assert tw.state is RobotState.DISABLED and np.all(tw.tau_cmd == 0.0)
    sup.reenable(tw.read())
    assert tw.state is RobotState.ENABLED


def test_strategy_asking_for_nan_torque_trips():
    tw, sup, c = _setup()
    c.tick(0.0)
    c.strategy.gain = c.strategy.gain * np.nan
    c.tick(0.001)
    assert sup.safe and "not finite" in sup.fault and np.all(np.isfinite(tw.tau_cmd))


def test_reenable_stays_safe_when_the_robot_refuses_to_enable():
    tw = OpenWristTwin(q0=[0.0, 0.2, 0.0])
    tw.safe_action = "disable"
    tw, sup, c = _setup(robot=tw)
    sup.estop()
    c.tick(0.0)

    def refuse():
        raise InputError("amplifier fault on joint(s) [1]: clear it, then re-enable")

    tw.enable = refuse
    with pytest.raises(InputError, match="amplifier fault"):
        sup.reenable(tw.read())
    assert sup.safe and "e-stop" in sup.fault
