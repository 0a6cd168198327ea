"""The measures on samples the real controller tick recorded (not hand-made arrays)."""

import dataclasses

import numpy as np
import pytest

from analysis import cost, metrics
from hardware.control.controller import run_trial
from hardware.control.samples import INTERACTING, RAMP
from hardware.robots.sim import LinearJoints
from person.models import ActualParticipant
from study.protocol import load_protocol


@pytest.fixture(scope="module")
def recorded():
    protocol = load_protocol()
    spec = dataclasses.replace(protocol.trial_spec("lqrl", "global"), duration=3.0, ramp=0.5)
    robot = LinearJoints(protocol.inertia, protocol.damping, dt=spec.dt)
    person = ActualParticipant(kp=np.array([1.0, 1.0, 1.0]), kv=np.zeros(3))
    return protocol, spec, run_trial(robot, spec, person)


def test_interaction_time_agrees_with_the_controllers_interacting_flag(recorded):
    protocol, spec, s = recorded
    flagged = np.count_nonzero(s["flags"] & INTERACTING) * spec.dt
    assert flagged > 1.0  # the person pushed for most of the trial after the ramp
    assert metrics.interaction_time(s, protocol.interaction_threshold) == pytest.approx(
        flagged, abs=1.5 * spec.dt)
    ramp = (s["flags"] & RAMP) != 0
    assert metrics.interaction_time(s[ramp], protocol.interaction_threshold) == 0.0


def test_cost_speed_and_learning_on_recorded_samples(recorded):
    protocol, spec, s = recorded
    m = metrics.trial_measures(s, Q=protocol.Q, R=protocol.R,
                               threshold=protocol.interaction_threshold,
                               theta_star=spec.theta_star)
    assert m["cost"] > 0 and np.isfinite(m["smoothness"]) and m["smoothness"] < 0
    final = metrics.final_theta(s)
    np.testing.assert_array_equal(final, s["theta"][-1])
    assert np.linalg.norm(final - np.array(spec.theta0)) > 0.01  # LQR+L learned from pushes
    assert m["final_parameter_error"] == pytest.approx(
        np.linalg.norm(final - np.array(spec.theta_star)))
    # the cost integrand is Eq. 3 on the recorded state and torque
    k = len(s) // 2
    x = np.concatenate([s["q"][k], s["qd"][k]])
    e = x - s["xi_star"][k]
    assert cost.loss(s[k:k + 1], protocol.Q, protocol.R)[0] == pytest.approx(
        e @ protocol.Q @ e + s["u_r"][k] @ protocol.R @ s["u_r"][k])
