import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from lqrl_helpers import numeric_jacobian
from scipy.integrate import solve_ivp

from lqrl.dmp import DMP
from lqrl.errors import InputError
from lqrl.learning import LearningRule
from lqrl.waypoints import Waypoints

DMP2 = DMP([0.2, -0.4], [1.0, 0.3], duration=4.0, n_basis=6,
           directions=np.array([[1.0, 0.3], [0.0, 1.0]]))


def integrate_dmp(dmp, theta, t_end):
    """The DMP equations integrated directly (not through the affine tables)."""
    tau = dmp.duration

    def rhs(t, z):
        y, yd = z[: dmp.n_joints], z[dmp.n_joints:]
        f = dmp.forcing(theta, t)
        ydd = (dmp.alpha_z * (dmp.beta_z * (dmp.goal - y) - tau * yd) + f) / tau**2
        return np.concatenate([yd, ydd])

    z0 = np.concatenate([dmp.y0, np.zeros(dmp.n_joints)])
    sol = solve_ivp(rhs, (0, t_end), z0, rtol=1e-10, atol=1e-12, dense_output=True)
    return sol.sol


weights = st.lists(st.floats(-80, 80, allow_nan=False), min_size=12, max_size=12)


@settings(max_examples=8, deadline=None)
@given(weights, st.floats(0, 5.5))
def test_dmp_state_matches_direct_integration_of_its_equations(theta, t):
    theta = np.array(theta)
    direct = integrate_dmp(DMP2, theta, 6.0)(t)
    np.testing.assert_allclose(DMP2.state(theta, t), direct, atol=2e-5)


@settings(max_examples=40, deadline=None)
@given(weights, st.floats(0, 6.5))
def test_dmp_jacobian_matches_finite_differences(theta, t):
    theta = np.array(theta)
    np.testing.assert_allclose(
        DMP2.jacobian(theta, t), numeric_jacobian(DMP2, theta, t, h=1e-4), atol=1e-8
    )


def test_dmp_jacobian_is_the_integrated_forcing_derivative_of_the_equations():
    # Eq. 11: perturbing one weight of the directly integrated DMP moves ξ by the Jacobian column
    theta = np.linspace(-30, 30, DMP2.n_params)
    h = 1e-3
    for i in (0, 4, 7):
        d = np.zeros(DMP2.n_params)
        d[i] = h
        plus, minus = integrate_dmp(DMP2, theta + d, 4.0), integrate_dmp(DMP2, theta - d, 4.0)
        for t in (0.5, 1.7, 3.9):
            fd = (plus(t) - minus(t)) / (2 * h)
            np.testing.assert_allclose(DMP2.jacobian(theta, t)[:, i], fd, atol=1e-6)


def test_dmp_starts_at_y0_and_ends_at_the_goal_whatever_the_weights():
    theta = np.full(DMP2.n_params, 60.0)
    np.testing.assert_allclose(DMP2.state(theta, 0.0), [0.2, -0.4, 0, 0], atol=1e-12)
    end = DMP2.state(theta, 6.0)
    np.testing.assert_allclose(end[:2], [1.0, 0.3], atol=5e-3)
    assert np.max(np.abs(DMP2.state(theta, 2.0)[:2] - DMP2.state(0 * theta, 2.0)[:2])) > 0.05


def test_dmp_learning_rule_moves_the_path_towards_the_push():
    dmp = DMP([0.0], [1.0], duration=2.0, n_basis=8)
    rule = LearningRule(alpha=2e4)
    theta = np.zeros(8)
    before = dmp.state(theta, 1.0)[0]
    for k in range(200):
        theta, _ = rule.update(dmp, theta, 0.9 + k * 1e-3, np.array([1.0]), 1e-3)
    assert dmp.state(theta, 1.0)[0] > before + 1e-3


def test_dmp_weights_for_reproduce_a_path():
    dmp = DMP([0.0, 0.0], [1.0, 0.5], duration=3.0, n_basis=15)
    target = np.linspace(-20, 40, dmp.n_params)
    times = np.linspace(0, 3, 601)
    path = dmp.sample(target, times)[:, :2]
    fitted = dmp.weights_for(path, times)
    np.testing.assert_allclose(dmp.sample(fitted, times)[:, :2], path, atol=1e-2)


def test_dmp_bad_shapes_are_input_errors():
    with pytest.raises(InputError):
        DMP([0.0, 1.0], [1.0], duration=1.0)
    with pytest.raises(InputError):
        DMP([0.0], [1.0], duration=0.0)


WP = Waypoints([0.0, 0.7, 1.5, 2.0, 3.1, 4.0], n_joints=2)
points = st.lists(st.floats(-2, 2, allow_nan=False), min_size=12, max_size=12)


@settings(max_examples=40, deadline=None)
@given(points, st.floats(-0.5, 4.5))
def test_waypoint_jacobian_matches_finite_differences(theta, t):
    theta = np.array(theta)
    np.testing.assert_allclose(
        WP.jacobian(theta, t), numeric_jacobian(WP, theta, t, h=1e-4), atol=1e-8
    )


@settings(max_examples=30, deadline=None)
@given(points, st.floats(0.01, 3.99))
def test_waypoint_velocity_is_the_time_derivative(theta, t):
    theta = np.array(theta)
    h = 1e-6
    dq = (WP.state(theta, t + h)[:2] - WP.state(theta, t - h)[:2]) / (2 * h)
    np.testing.assert_allclose(WP.state(theta, t)[2:], dq, atol=1e-4)


def test_waypoints_pass_through_their_points_and_rest_at_the_ends():
    pts = np.array([[0, 0], [1, 0.5], [0, 1], [2, 2], [1, 1], [0.5, 0]], dtype=float)
    theta = WP.through(pts)
    for k, t in enumerate(WP.times):
        np.testing.assert_allclose(WP.state(theta, t)[:2], pts[k], atol=1e-12)
    np.testing.assert_allclose(WP.state(theta, 0.0)[2:], 0.0)
    np.testing.assert_allclose(WP.state(theta, 4.0)[2:], 0.0)
    np.testing.assert_allclose(WP.state(theta, 9.0), [0.5, 0.0, 0.0, 0.0])


def test_moving_one_waypoint_changes_the_curve_only_nearby():
    theta = WP.through(np.zeros((6, 2)))
    moved = theta.copy()
    moved[3] = 1.0  # joint 0, waypoint 3 (t = 2.0)
    times = np.linspace(0, 4, 401)
    diff = np.abs(WP.sample(moved, times) - WP.sample(theta, times)).max(axis=1)
    near = (times > WP.times[1]) & (times < WP.times[5])
    assert np.all(diff[~near] < 1e-12) and diff[near].max() > 0.5
    # a push on joint 0 at t = 2.0 updates only joint 0's waypoints near t = 2.0
    rule = LearningRule(alpha=1.0)
    new, _ = rule.update(WP, theta, 2.05, np.array([1.0, 0.0]), 1e-3)
    changed = np.flatnonzero(new != theta)
    assert set(changed) <= {1, 2, 3, 4, 5} and 3 in changed


def test_waypoints_refuse_unordered_times():
    with pytest.raises(InputError):
        Waypoints([0.0, 1.0, 1.0], n_joints=1)
