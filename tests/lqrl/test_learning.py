import dataclasses

import numpy as np
import pytest

from lqrl.errors import InputError
from lqrl.learning import LearningRule, TimingRule
from lqrl.strategies import LQRLearning
from lqrl.trajectories import WristFamily, stirring


def V(family, theta, theta_star, t):
    """Eq. 6 with λ1 = 1, λ2 = 0: half the squared position error."""
    n = family.n_joints
    e = family.state(theta_star, t) - family.state(theta, t)
    return 0.5 * float(e[:n] @ e[:n])


def test_learning_decreases_V_when_the_human_follows_the_observation_model():
    family = stirring()
    rule = LearningRule(alpha=0.5)
    theta_star = np.array([0.0, 0.6, 0.3, -0.2])
    theta = np.array([0.05, 0.3, 0.0, 0.0])
    dt = 1e-3
    for k in range(3000):
        t = k * dt
        e = family.state(theta_star, t) - family.state(theta, t)
        u_h = e[:2]  # Eq. 5 with λ1 = 1
        before = V(family, theta, theta_star, t)
        theta, _ = rule.update(family, theta, t, u_h, dt)
        assert V(family, theta, theta_star, t) <= before + 1e-15
    assert np.linalg.norm(theta - theta_star) < 0.5 * np.linalg.norm(
        np.array([0.05, 0.3, 0.0, 0.0]) - theta_star
    )


def test_theta_stays_bounded_for_bounded_human_torque():
    family = WristFamily()
    lower, upper = -np.ones(7), np.ones(7) * 2
    rule = LearningRule(alpha=5.0, lower=lower, upper=upper)
    theta = np.array([0.2, 0.2, 0.0, 0.0, 0.0, 0.0, 1.0])
    rng = np.random.default_rng(0)
    for k in range(5000):
        theta, _ = rule.update(family, theta, k * 1e-3, rng.uniform(-2, 2, 3), 1e-3)
        assert np.all(theta >= lower) and np.all(theta <= upper)


def test_sparse_rule_updates_only_the_largest_parameters():
    family = WristFamily()
    rule = LearningRule(alpha=1.0, sparse=2)
    theta = np.array([0.2, 0.2, 0.0, 0.0, 0.0, 0.0, 1.0])
    new, _ = rule.update(family, theta, 0.3, np.array([0.5, 1.0, -0.1]), 1e-3)
    assert np.count_nonzero(new - theta) == 2


def test_timing_rule_steps_g_and_keeps_the_phase_continuous():
    family = WristFamily()
    rule = LearningRule(alpha=1.0, timing=TimingRule(step=0.002))
    theta = np.array([0.5, 0.0, 0.0, 0.0, 0.0, np.pi / 8, 1.5])
    tau = 2.0
    new, new_tau = rule.update(family, theta, tau, np.array([0.0, 0.3, 0.1]), 1e-3)
    assert abs(abs(new[6] - theta[6]) - 0.002) < 1e-12
    assert new[6] * new_tau == pytest.approx(theta[6] * tau)


def test_negative_rates_are_refused_when_the_rule_is_made():
    with pytest.raises(InputError, match="alpha must be >= 0"):
        LearningRule(alpha=-1.0)


def test_rates_of_the_wrong_length_are_an_input_error():
    with pytest.raises(InputError, match="alpha has 2 values, the trajectory family has 7"):
        LQRLearning(WristFamily(), np.ones(7), np.zeros((3, 6)), rule=LearningRule(alpha=[1, 2]))


def test_a_rule_cannot_change_after_it_is_made():
    # a rule's arrays are built once: a field changed afterwards used to be silently ignored
    alpha = np.ones(4)
    rule = LearningRule(alpha=alpha)
    with pytest.raises(dataclasses.FrozenInstanceError):
        rule.alpha = 2.0
    with pytest.raises(ValueError, match="read-only"):
        rule.alpha[0] = 2.0
    alpha[0] = 5.0  # the caller's array is not the rule's
    np.testing.assert_array_equal(rule.rates(4), np.ones(4))
