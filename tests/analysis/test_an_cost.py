"""The cost of Eqs. 2-3 on runs whose cost is known in closed form."""

import numpy as np
import pytest

from analysis import cost

Q = np.diag([1.0, 2.0, 3.0, 0.1, 0.2, 0.3])
R = np.diag([0.5, 0.5, 0.25])


def test_total_cost_is_eq2_with_eq3(samples):
    s = samples(duration=10.0)
    e = np.array([0.1, -0.2, 0.05, 0.0, 0.3, 0.0])
    s["xi_star"] = np.array([0.2, 0.1, 0.0, 0.0, 0.0, 0.0])
    x = s["xi_star"] + e
    s["q"], s["qd"] = x[:, :3], x[:, 3:]
    s["u_r"] = [0.2, -0.4, 1.0]
    per_second = e @ Q @ e + np.array([0.2, -0.4, 1.0]) @ R @ np.array([0.2, -0.4, 1.0])
    T = s["t"][-1] - s["t"][0]
    assert cost.total_cost(s, Q, R) == pytest.approx(per_second * T, rel=1e-12)


def test_total_cost_integrates_a_time_varying_error(samples):
    s = samples(duration=2.0)
    s["q"][:, 1] = s["t"]  # error in FE grows linearly: ∫ 2 t² dt over [0, T] = 2 T³ / 3
    T = s["t"][-1]
    assert cost.total_cost(s, Q, R) == pytest.approx(2 * T**3 / 3, rel=1e-5)


def test_perfect_tracking_without_effort_costs_nothing(samples):
    s = samples()
    s["xi_star"][:, 1] = np.sin(s["t"])
    s["q"][:, 1] = np.sin(s["t"])
    assert cost.total_cost(s, Q, R) == 0.0


def test_a_full_weight_matrix_is_the_quadratic_form(samples):
    s = samples(duration=1.0)
    rng = np.random.default_rng(4)
    s["q"], s["qd"], s["u_r"] = (rng.normal(size=(s.size, 3)) for _ in range(3))
    A = rng.normal(size=(6, 6))
    Q_full = A @ A.T  # symmetric, not diagonal
    e = cost.state(s) - s["xi_star"]
    expected = np.array([v @ Q_full @ v for v in e]) + np.array([u @ R @ u for u in s["u_r"]])
    np.testing.assert_allclose(cost.loss(s, Q_full, R), expected, rtol=1e-12)


def test_the_cost_so_far_ends_at_the_total_cost(samples):
    s = samples(duration=2.0)
    s["q"][:, 1] = s["t"]  # ∫_0^t 2 τ² dτ = 2 t³ / 3
    so_far = cost.cumulative_cost(s, Q, R)
    assert so_far[0] == 0.0
    assert so_far[-1] == pytest.approx(cost.total_cost(s, Q, R), rel=1e-12)
    np.testing.assert_allclose(so_far[::100], 2 * s["t"][::100] ** 3 / 3, rtol=1e-4, atol=1e-9)


def test_the_cost_refuses_a_run_without_samples(samples):
    with pytest.raises(ValueError, match="at least 2 samples"):
        cost.total_cost(samples(duration=0.0), Q, R)
    with pytest.raises(ValueError, match="structured sample array"):
        cost.cumulative_cost(np.zeros(10), Q, R)
