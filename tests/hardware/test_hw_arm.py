import numpy as np
import pytest

from hardware.robots.arm import PlanarArm
from lqrl.lqr import lqr


def test_free_arm_conserves_energy_without_damping():
    arm = PlanarArm(damping=(0.0, 0.0), g=9.81)
    arm.enable()
    arm.set_state([0.3, 1.0], [1.0, -2.0])
    e0 = arm.energy()
    for _ in range(2000):
        arm.advance(1e-3)
    assert arm.energy() == pytest.approx(e0, rel=1e-6)
    assert abs(arm.q[0] - 0.3) > 0.1  # and it did move


def test_gravity_torque_holds_the_vertical_arm_still():
    arm = PlanarArm(g=9.81)
    arm.enable()
    arm.set_state([0.4, -0.7])
    for _ in range(1000):
        arm.write(arm.gravity(arm.q))
        arm.advance(1e-3)
    np.testing.assert_allclose(arm.q, [0.4, -0.7], atol=1e-9)


def test_horizontal_arm_is_gravity_compensated_and_pushed_by_the_human():
    arm = PlanarArm()
    arm.enable()
    np.testing.assert_array_equal(arm.gravity(np.array([0.3, 0.2])), 0.0)
    arm.apply_external_torque(np.array([0.5, 0.0]))
    arm.advance(1e-3)
    np.testing.assert_array_equal(arm.read().tau_h, [0.5, 0.0])
    for _ in range(200):
        arm.advance(1e-3)
    assert arm.q[0] > 0.01 and arm.qd[0] > 0


def test_lqr_on_the_linearised_arm_tracks_a_setpoint():
    arm = PlanarArm()
    arm.enable()
    A, B = arm.linearized(np.array([0.0, 1.0]))
    K, _, E = lqr(A, B, np.diag([400.0, 400.0, 1.0, 1.0]), np.eye(2))
    assert np.all(E.real < 0)
    goal = np.array([0.5, 1.2, 0.0, 0.0])
    arm.set_state([0.0, 1.0])
    for _ in range(3000):
        x = np.concatenate([arm.q, arm.qd])
        arm.write(K @ (goal - x))
        arm.advance(1e-3)
    np.testing.assert_allclose(arm.q, goal[:2], atol=1e-3)


def test_jacobian_matches_forward_kinematics():
    arm = PlanarArm()
    q = np.array([0.3, -1.1])
    h = 1e-6
    J = np.column_stack([(arm.fk(q + d) - arm.fk(q - d)) / (2 * h) for d in np.eye(2) * h])
    np.testing.assert_allclose(arm.jacobian(q), J, atol=1e-8)
