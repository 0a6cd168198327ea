"""The OpenWrist on a Q8-USB, against a fake ``quanser.hardware`` that records every call:
conversions, watchdog use, enable order, shutdown on every exit path, calibration."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from hardware.robots import owparams as ow
from hardware.robots.robot import RobotState
from lqrl.errors import InputError, RobotFault

FAKE = str(Path(__file__).parent / "fake_quanser")


def _forget_quanser():
    for name in [m for m in sys.modules if m == "quanser" or m.startswith("quanser.")]:
        del sys.modules[name]


@pytest.fixture
def hil(monkeypatch):
    """The fake SDK, importable for this test only (later tests must not see a Quanser SDK)."""
    monkeypatch.syspath_prepend(FAKE)
    _forget_quanser()
    import quanser.hardware as fake

    fake.instances.clear()
    fake.HIL.fail_open = False
    yield fake
    _forget_quanser()


@pytest.fixture
def robot(hil):
    from hardware.robots.openwrist import OpenWrist

    r = OpenWrist(offsets=[0.0, 0.0, 0.0])
    r.open()
    yield r
    r.close()


def _card(hil):
    return hil.instances[-1]


def test_without_the_sdk_one_line_says_what_is_needed(monkeypatch):
    monkeypatch.setitem(sys.modules, "quanser", None)  # import fails as if not installed
    from hardware.robots.openwrist import OpenWrist

    with pytest.raises(InputError) as err:
        OpenWrist()
    msg = str(err.value)
    assert "Quanser SDK" in msg and "quanser_sdk" in msg and "\n" not in msg


def test_open_puts_outputs_safe_and_arms_the_100ms_watchdog(robot, hil):
    card = _card(hil)
    names = card.names()
    assert names[0] == "open" and card.calls[0][1:] == ("q8_usb", "0")
    i_dir, i_start = names.index("set_digital_directions"), names.index("watchdog_start")
    assert i_dir < names.index("write_analog") < names.index("write_digital") < i_start
    analog = [c for c in card.calls if c[0] == "watchdog_set_analog_expiration_state"][0]
    digital = [c for c in card.calls if c[0] == "watchdog_set_digital_expiration_state"][0]
    np.testing.assert_array_equal(analog[3], 0.0)
    np.testing.assert_array_equal(digital[3], hil.DigitalState.LOW)
    assert card.watchdog == pytest.approx(0.1)
    assert not card.enabled.any()


def test_enable_zeroes_the_commands_before_raising_the_enables(robot, hil):
    card = _card(hil)
    card.volts[:] = 3.0  # something left on the outputs
    start = len(card.calls)
    robot.enable()
    names = card.names()[start:]
    i_zero = names.index("write_analog")
    i_enable = names.index("write_digital")
    assert i_zero < i_enable
    np.testing.assert_array_equal(card.calls[start + i_zero][3], 0.0)
    np.testing.assert_array_equal(card.calls[start + i_enable][3], 1)
    assert robot.state is RobotState.ENABLED and card.enabled.all()


def test_enable_is_refused_on_a_fault_line_or_without_calibration(hil):
    from hardware.robots.openwrist import OpenWrist

    r = OpenWrist()
    r.open()
    with pytest.raises(InputError, match="calibrat"):
        r.enable()
    r.calibrated = True
    _card(hil).faults[1] = 1
    with pytest.raises(RobotFault, match="fault on joint"):
        r.enable()
    assert r.state is RobotState.FAULT and not _card(hil).enabled.any()
    r.close()


def test_conversions_counts_velocity_current_and_torque(robot, hil):
    card = _card(hil)
    robot.enable()
    card.counts[:] = [1000, -2000, 300]
    card.velocity[:] = [500.0, 0.0, -100.0]
    tau = np.array([1.0, -2.0, 0.5])
    robot.write(tau)
    volts = card.calls[[c[0] for c in card.calls].index("write_analog", len(card.calls) - 3)][3]
    np.testing.assert_allclose(volts, tau * ow.ETA / ow.KT)  # i = τη/kt at 1 A/V
    card.counts[:] = [1000, -2000, 300]
    card.velocity[:] = [500.0, 0.0, -100.0]
    r = robot.read()
    np.testing.assert_allclose(r.q, np.array([1000, -2000, 300]) * ow.RAD_PER_COUNT)
    np.testing.assert_allclose(r.qd, np.array([500.0, 0.0, -100.0]) * ow.RAD_PER_COUNT)
    reads = [c for c in card.calls if c[0] == "read_other"]
    np.testing.assert_array_equal(reads[-1][1], [14000, 14001, 14002])
    # the current sense reads back the command: motor torque = τ, tau_h = τ − gravity
    np.testing.assert_allclose(r.tau_h, tau - robot.gravity(r.q), atol=1e-12)
    # the peak current limits the command
    robot.write(np.array([100.0, -100.0, 100.0]))
    np.testing.assert_allclose(np.abs(card.volts), ow.I_PEAK)


def test_every_write_reloads_the_watchdog_and_expiry_is_a_fault(robot, hil):
    card = _card(hil)
    robot.enable()
    before = card.names().count("watchdog_reload")
    for _ in range(5):
        robot.read()
        robot.write(np.zeros(3))
    assert card.names().count("watchdog_reload") == before + 5
    card.expire()
    with pytest.raises(RobotFault, match="watchdog"):
        robot.write(np.zeros(3))  # the card locks its outputs once expired
    card.expired = True
    card.fail.clear()
    robot.state = RobotState.ENABLED
    card.expired = False
    card.watchdog_reload = lambda: False  # expired between writes
    robot.write(np.zeros(3))
    assert robot.state is RobotState.FAULT and "watchdog" in robot.fault


def test_a_fault_line_disables_within_the_read(robot, hil):
    card = _card(hil)
    robot.enable()
    card.faults[2] = 1
    robot.read()
    assert robot.state is RobotState.FAULT and not card.enabled.any()
    assert "joint(s) [2]" in robot.fault


@pytest.mark.parametrize("failing", ["write_analog", "watchdog_stop", "none"])
def test_close_always_disables_the_amplifiers(robot, hil, failing):
    card = _card(hil)
    robot.enable()
    card.fail.add(failing)
    robot.close()
    assert not card.enabled.any() and card.closed
    assert robot.state is RobotState.DISABLED
    last_digital = [c for c in card.calls if c[0] == "write_digital"][-1]
    np.testing.assert_array_equal(last_digital[3], 0)
    robot.close()  # twice is fine


def test_a_failing_open_leaves_nothing_enabled(hil):
    from hardware.robots.openwrist import OpenWrist

    hil.HIL.fail_open = True
    with pytest.raises(RobotFault, match="no Q8-USB found"):
        OpenWrist().open()
    hil.HIL.fail_open = False
    r = OpenWrist()
    original = hil.HIL.__init__

    def broken(self, *a):
        original(self, *a)
        self.fail.add("watchdog_start")

    hil.HIL.__init__ = broken
    try:
        with pytest.raises(RobotFault, match="watchdog"):
            r.open()
    finally:
        hil.HIL.__init__ = original
    card = _card(hil)
    assert card.closed and not card.enabled.any()


def test_calibration_finds_the_stops_and_ends_at_zero(hil):
    from hardware.robots.openwrist import OpenWrist

    r = OpenWrist()
    r.gravity = lambda q: np.zeros(3)  # the fake plant has no gravity
    r.open()
    card = _card(hil)
    res = ow.RAD_PER_COUNT
    lo = ow.Q_MIN / res
    card.stops = np.stack([lo - 1234, lo - 1234 + (ow.Q_MAX - ow.Q_MIN) / res], axis=1)
    card.counts[:] = card.stops.mean(axis=1)
    offsets = r.calibrate(speed=2.0, clock=card.now, sleep=lambda s: None)
    assert np.all(np.abs(offsets - 1234 * res) < 6 * res)
    q = r.read().q
    np.testing.assert_allclose(q, 0.0, atol=0.02)
    assert r.state is RobotState.ENABLED and r.calibrated
    r.close()


def test_calibration_with_the_wrong_span_disables_and_says_why(hil):
    from hardware.robots.openwrist import OpenWrist

    r = OpenWrist()
    r.open()
    card = _card(hil)
    card.stops[:] = [[-100.0, 100.0]] * 3  # far too close together
    with pytest.raises(RobotFault, match="apart"):
        r.calibrate(speed=2.0, clock=card.now, sleep=lambda s: None)
    assert not card.enabled.any() and not r.calibrated
    r.close()


def test_the_controller_process_reports_the_missing_sdk_in_one_line():
    from hardware.realtime.process import ControllerProcess

    p = ControllerProcess("openwrist", participant="none")
    with pytest.raises(InputError, match="Quanser SDK"):
        p.start()
    assert not p.status().alive
    assert math.isfinite(ow.TAU_PEAK.sum())


def test_a_labs_identified_model_is_the_one_its_gravity_compensation_uses(hil, tmp_path):
    from hardware.robots import wrist_model as wm
    from hardware.robots.openwrist import OpenWrist
    from hardware.robots.twin import OpenWristTwin

    path = tmp_path / "our-wrist.toml"
    path.write_text("[RU]\ncom = [0.06, 0.0, 0.004]\nmass = 0.25\n")
    q = np.array([0.3, -0.4, 0.5])
    ours, theirs = OpenWrist(offsets=[0.0] * 3, model=path), OpenWrist(offsets=[0.0] * 3)
    model = wm.WristModel.from_toml(path)
    np.testing.assert_allclose(ours.gravity(q), -wm.gravity_torque(model, q), rtol=1e-12)
    assert np.abs(ours.gravity(q) - theirs.gravity(q)).max() > 0.01  # N·m: it changed
    # the twin of that device holds still under the same compensation
    twin = OpenWristTwin(model=model, q0=q)
    twin.enable()
    for _ in range(500):
        twin.write(ours.gravity(twin.read().q))
        twin.advance()
    np.testing.assert_allclose(twin.q, q, atol=3e-3)
