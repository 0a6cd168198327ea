"""The per-trial measures of Section 7.2 on trials whose answers are known in closed form."""

import numpy as np
import pytest

from analysis import metrics
from lqrl.trajectories import WristFamily

Q = np.diag([1.0, 2.0, 3.0, 0.1, 0.2, 0.3])
R = np.diag([0.5, 0.5, 0.25])


def test_interaction_time_counts_the_time_above_the_threshold(samples):
    s = samples(duration=10.0)
    s["u_h"][2000:4500] = [0.008, 0.008, 0.008]  # each joint below 0.01 but ‖u_h‖ = 0.0139
    s["u_h"][6000:6100] = [0.0, -0.005, 0.0]  # below the threshold: not interaction
    assert metrics.interaction_time(s, 0.01) == pytest.approx(2.5, abs=1e-9)
    assert metrics.interaction_time(s, 0.02) == 0.0


def test_interaction_time_follows_the_recorded_clock_with_missed_ticks(samples):
    s = samples(duration=1.0)
    keep = np.ones(s.size, bool)
    keep[100:200] = False  # 100 ms of ticks lost while the participant pushed
    s["u_h"][50:300] = [0.0, 1.0, 0.0]
    assert metrics.interaction_time(s[keep], 0.01) == pytest.approx(0.25, abs=1e-9)


def test_smoothness_is_sparc_of_the_joint_speed(samples):
    s = samples(duration=2.0, fs=100.0)
    t = s["t"] - 1.0
    s["qd"][:, 1] = 0.6 * np.exp(-5 * t**2)
    s["qd"][:, 2] = 0.8 * np.exp(-5 * t**2)  # ‖q̇‖ = exp(-5 t²)
    assert metrics.smoothness(s) == pytest.approx(-1.41403, abs=5e-6)


def test_final_parameter_error_and_learned_trajectory(samples):
    s = samples(duration=1.0)
    theta0 = np.array([0.3, 0, 0, 0.1, 0, 0, 1.0])
    theta_star = np.array([0.5, 0, 0, 0.1, 0, 0, 1.0])
    s["theta"] = theta0
    s["theta"][-1] = [0.45, 0.0, 0.0, 0.1, 0.0, 0.0, 1.0]
    assert metrics.final_parameter_error(s, theta_star) == pytest.approx(0.05)
    fam = WristFamily()
    times = np.linspace(0, 2 * np.pi, 50)
    learned = metrics.learned_trajectory(fam, s, times)
    assert learned.shape == (50, 6)
    np.testing.assert_allclose(learned, fam.sample(s["theta"][-1], times))
    assert metrics.period(fam, theta_star) == pytest.approx(2 * np.pi)


def test_measures_refuse_a_trial_without_samples(samples):
    with pytest.raises(ValueError, match="at least 2 samples"):
        metrics.interaction_time(samples(duration=0.0), 0.01)
    with pytest.raises(ValueError, match="at least 2 samples"):
        metrics.trial_measures(samples(duration=0.001), Q=Q, R=R, threshold=0.01,
                               theta_star=np.zeros(7))
