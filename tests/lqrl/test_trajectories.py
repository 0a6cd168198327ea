import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from lqrl_helpers import numeric_jacobian

from lqrl.trajectories import Lookahead, WristFamily, stirring

finite = st.floats(-1.5, 1.5, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(st.lists(finite, min_size=7, max_size=7), st.floats(0, 35))
def test_wrist_jacobian_matches_finite_differences(theta, t):
    family = WristFamily()
    theta = np.array(theta)
    theta[6] = abs(theta[6]) + 0.1
    np.testing.assert_allclose(
        family.jacobian(theta, t), numeric_jacobian(family, theta, t), atol=1e-5
    )


@settings(max_examples=30, deadline=None)
@given(st.lists(finite, min_size=4, max_size=4), st.floats(0, 20))
def test_stirring_velocity_rows_are_the_time_derivative(theta, t):
    family = stirring()
    theta = np.array(theta)
    h = 1e-6
    dq = (family.state(theta, t + h)[:2] - family.state(theta, t - h)[:2]) / (2 * h)
    np.testing.assert_allclose(family.state(theta, t)[2:], dq, atol=1e-6)


def test_wrist_velocity_is_the_time_derivative_of_position():
    family = WristFamily()
    theta = np.array([0.3, 0.2, 0.1, 0.05, -0.05, np.pi / 8, 1.3])
    for t in np.linspace(0, 30, 13):
        h = 1e-6
        dq = (family.state(theta, t + h)[:3] - family.state(theta, t - h)[:3]) / (2 * h)
        np.testing.assert_allclose(family.state(theta, t)[3:], dq, atol=1e-6)


def test_lookahead_gives_the_state_at_every_tick_of_the_clock_and_off_it():
    family, theta = WristFamily(), np.array([0.3, 0.2, 0.1, 0.05, -0.05, 0.4, 1.3])
    dt = 1e-3
    ahead = Lookahead(family, theta, 0.25, dt, chunk=7)  # blocks of 7: several refills below
    tau = 0.25
    for _ in range(30):  # the clock a strategy keeps: each time the previous plus dt
        np.testing.assert_array_equal(ahead.at(tau), family.state(theta, tau))
        tau += dt
    # measured periods off the grid: the state at those times all the same
    for late in (tau + 0.37 * dt, tau + 2.01 * dt, tau + 5 * dt):
        np.testing.assert_array_equal(ahead.at(late), family.state(theta, late))
    np.testing.assert_array_equal(family.sample(theta, [0.0, 0.5]),
                                  [family.state(theta, 0.0), family.state(theta, 0.5)])
