import numpy as np
import pytest

from lqrl.errors import InputError
from lqrl.strategies import STRATEGIES, Replan, make_strategy
from lqrl.trajectories import stirring

GAIN = np.hstack([np.eye(2) * 10.0, np.eye(2)])
THETA0 = np.array([0.0, 0.3, 0.0, 0.0])
THETA_STAR = np.array([0.0, 0.5, 0.2, -0.1])


def test_replan_is_registered_and_refuses_nan():
    assert STRATEGIES["replan"] is Replan
    s = make_strategy("replan", stirring(), THETA0, GAIN, duration=2.0)
    with pytest.raises(InputError, match="not finite"):
        s.step(0.0, np.array([np.nan, 0, 0, 0]), np.zeros(2), 1e-3)
    with pytest.raises(InputError):
        make_strategy("replan", stirring(), THETA0, GAIN, duration=-1.0)


def test_without_corrections_replan_follows_the_initial_trajectory():
    family = stirring()
    s = Replan(family, THETA0, GAIN, duration=4.0)
    times = np.linspace(0, 4, 81)
    plan = s.trajectory(times)
    np.testing.assert_allclose(plan, family.sample(THETA0, times)[:, :2], atol=5e-3)
    _, xi = s.step(0.0, np.zeros(4), np.zeros(2), 1e-3)
    np.testing.assert_allclose(xi[:2], family.state(THETA0, 0.0)[:2], atol=5e-3)  # from rest


def test_corrections_by_the_observation_model_teach_theta_with_start_and_goal_fixed():
    family = stirring()
    s = Replan(family, THETA0, GAIN, duration=6.0, latency=0.1, knot_rate=5.0)
    x = np.zeros(4)
    xi = family.state(THETA0, 0.0)
    solves = 0
    for k in range(4000):
        t = k * 1e-3
        u_h = (family.state(THETA_STAR, t) - xi)[:2]  # the ideal human of Eq. 5
        before = s._pending
        _, xi = s.step(t, x, u_h, 1e-3)
        solves += s._pending is not None and s._pending is not before
    assert np.linalg.norm(s.theta - THETA_STAR) < 0.5 * np.linalg.norm(THETA0 - THETA_STAR)
    assert solves <= 4.0 / 0.1 + 1  # one solve per latency period at most
    times = np.linspace(0, 6, 121)
    plan = s.trajectory(times)
    start, goal = family.state(THETA0, 0.0)[:2], family.state(THETA0, 6.0)[:2]
    np.testing.assert_allclose(plan[0], start, atol=1e-9)
    np.testing.assert_allclose(plan[-1], goal, atol=1e-9)
    star = family.sample(THETA_STAR, times)[:, :2]
    mid = slice(20, 100)  # away from the pinned ends the plan is close to ξ(θ*)
    err_new = np.sqrt(np.mean(np.sum((plan[mid] - star[mid]) ** 2, axis=1)))
    err_old = np.sqrt(np.mean(np.sum((family.sample(THETA0, times)[mid, :2] - star[mid]) ** 2, 1)))
    assert err_new < 0.5 * err_old


def test_measured_solve_time_sets_when_the_new_plan_is_used():
    clock = iter(np.arange(0.0, 1000.0, 0.25))  # a fake timer: every solve "takes" 0.25 s
    s = Replan(stirring(), THETA0, GAIN, duration=3.0, timer=lambda: float(next(clock)))
    x = np.zeros(4)
    s.step(0.0, x, np.array([1.0, 0.0]), 1e-3)  # a push: θ̂ changes, a solve starts
    assert s.solve_seconds == [0.25]
    knots_before = s.knots.copy()
    for k in range(1, 249):
        s.step(k * 1e-3, x, np.zeros(2), 1e-3)
    np.testing.assert_array_equal(s.knots, knots_before)  # still solving
    s.step(0.25, x, np.zeros(2), 1e-3)
    assert not np.array_equal(s.knots, knots_before)  # the new plan is in use
