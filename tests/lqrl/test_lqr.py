import warnings

import numpy as np
import pytest

from lqrl.errors import InputError
from lqrl.lqr import discretize, dlqr, finite_horizon_dlqr, joint_space_model, lqr


def test_double_integrator_gain_matches_closed_form():
    # q̈ = u / m, Q = diag(qp, qv), R = r: K = [sqrt(qp/r), sqrt(2 m sqrt(qp/r) + qv/r)]
    m, qp, qv, r = 0.01, 6.25, 0.0, 1.0
    A, B = joint_space_model([m])
    K, S, E = lqr(A, B, np.diag([qp, qv]), [[r]])
    kp = np.sqrt(qp / r)
    kd = np.sqrt(2 * m * kp + qv / r)
    np.testing.assert_allclose(K, [[kp, kd]], rtol=1e-9)
    assert np.all(E.real < 0)


def test_discrete_gain_approaches_continuous_for_small_dt():
    A, B = joint_space_model([0.01, 0.005], damping=[0.02, 0.002])
    Q, R = np.diag([4.0, 4.0, 0.01, 0.01]), np.eye(2)
    K, _, _ = lqr(A, B, Q, R)
    Ad, Bd = discretize(A, B, 1e-4)
    Kd, _, _ = dlqr(Ad, Bd, Q * 1e-4, R * 1e-4)
    np.testing.assert_allclose(Kd, K, rtol=2e-2)


def test_finite_horizon_gains_converge_to_infinite_horizon_far_from_the_end():
    A, B = joint_space_model([0.01])
    Ad, Bd = discretize(A, B, 1e-3)
    Q, R = np.diag([1.0, 0.01]), np.eye(1)
    K_inf, _, _ = dlqr(Ad, Bd, Q, R)
    K, S = finite_horizon_dlqr(Ad, Bd, Q, R, steps=5000)
    np.testing.assert_allclose(K[0], K_inf, rtol=1e-6)
    assert not np.allclose(K[-1], K_inf, rtol=1e-2)


def test_bad_shapes_are_an_input_error():
    with pytest.raises(InputError):
        lqr(np.eye(2), np.ones((2, 1)), np.eye(3), [[1.0]])


@pytest.mark.parametrize("solve", ["continuous", "discrete"])
def test_weights_too_large_for_float64_are_an_input_error_without_a_warning(solve):
    """scipy's Riccati solvers overflow on such weights and warn before they fail: the person
    gets the one line, not a RuntimeWarning above it (seen with a junk protocol)."""
    A, B = joint_space_model([0.01, 0.005, 0.002])
    Q, R = np.eye(6) * 1e200, np.eye(3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(InputError, match="no finite Riccati solution"):
            if solve == "continuous":
                lqr(A, B, Q, R)
            else:
                dlqr(*discretize(A, B, 1e-3), Q, R)
