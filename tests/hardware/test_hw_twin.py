"""The simulated OpenWrist: physics a user would notice (it holds, falls, stops, saturates)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hardware.robots import owparams as ow
from hardware.robots import wrist_model as wm
from hardware.robots.robot import RobotState
from hardware.robots.twin import OpenWristTwin
from lqrl.errors import InputError

MODEL = wm.WristModel()


def _hold(tw, seconds, extra=None):
    for _ in range(int(seconds / tw.dt)):
        r = tw.read()
        tau = tw.gravity(r.q) if extra is None else tw.gravity(r.q) + extra(r)
        tw.write(tau)
        tw.advance()


def test_joint_inertias_are_the_openwrists():
    for q2 in np.linspace(ow.Q_MIN[1], ow.Q_MAX[1], 5):
        for q3 in np.linspace(ow.Q_MIN[2], ow.Q_MAX[2], 5):
            link = wm.mass_matrix(MODEL, [0.3, q2, q3]).diagonal() - ow.REFLECTED_INERTIA
            assert 0.005 <= link[0] <= 0.011
            assert 0.0014 <= link[1] <= 0.0046
            assert 0.0002 <= link[2] <= 0.0005
    # Jm/η² from the table (the DESIGN quotes it rounded as ≈ 0.0048, 0.0051, 0.0023)
    np.testing.assert_allclose(ow.REFLECTED_INERTIA, [0.0048, 0.0051, 0.0023], atol=3e-4)


def test_gravity_compensation_holds_the_twin_still_and_without_it_it_falls():
    tw = OpenWristTwin(q0=[0.6, -0.5, 0.2])
    tw.enable()
    _hold(tw, 1.0)
    np.testing.assert_allclose(tw.q, [0.6, -0.5, 0.2], atol=3e-3)
    tw.disable()  # amplifiers off: gravity wins
    for _ in range(500):
        tw.write(np.full(3, 1.0))  # ignored while disabled
        tw.advance()
    assert np.abs(tw.q - [0.6, -0.5, 0.2]).max() > 0.05
    assert np.all(tw.tau_motor == 0.0)


def test_gravity_is_the_gradient_of_the_potential_and_free_motion_keeps_its_energy():
    q = np.array([0.3, -0.4, 0.2])
    h = 1e-6
    grad = [(wm.potential_energy(MODEL, q + h * e) - wm.potential_energy(MODEL, q - h * e))
            / (2 * h) for e in np.eye(3)]
    np.testing.assert_allclose(wm.gravity_torque(MODEL, q), -np.array(grad), rtol=1e-6)

    # no friction, no stops, no torque: kinetic + potential energy is conserved (this checks
    # the inertia, Coriolis and gravity terms against each other)
    tw = OpenWristTwin(friction_scale=0.0, hard_stop=(0.0, 0.0), substeps=4)
    tw.set_state([0.8, 0.4, -0.3], [0.0, 1.0, -1.0])

    def energy():
        return 0.5 * tw.qd @ wm.mass_matrix(MODEL, tw.q) @ tw.qd + wm.potential_energy(MODEL, tw.q)

    e0 = energy()
    swing = []
    for _ in range(1000):
        tw.advance()
        swing.append(energy())
    kinetic_scale = 0.5 * 0.0075 * 1.0  # ~ the energy moving around
    assert np.abs(np.array(swing) - e0).max() < 0.05 * (abs(e0) + kinetic_scale)


def test_integration_matches_a_tight_ode_solution():
    fast = OpenWristTwin(friction_scale=1.0)

    def ctrl(t, q, qd):
        qdes = np.array([0.5 * np.sin(2 * t), 0.6 * np.sin(1.5 * t), 0.3 * np.cos(3 * t)])
        return 6.0 * (qdes - q) - 0.3 * qd + fast.gravity(q)

    x = np.r_[0.2, -0.3, 0.1, 0.0, 0.0, 0.0]
    ref = []
    for k in range(500):  # the same 1 kHz zero-order-hold controller on the continuous model
        tau = ctrl(k * 1e-3, x[:3], x[3:])
        sol = solve_ivp(lambda t, x, tau=tau: np.r_[x[3:], fast.acceleration(x[:3], x[3:], tau)],
                        (0, 1e-3), x, rtol=1e-9, atol=1e-11)
        x = sol.y[:, -1]
        ref.append(x[:3])
    ref = np.array(ref)
    errors = []
    for substeps in (1, 4):
        tw = OpenWristTwin(substeps=substeps, q0=[0.2, -0.3, 0.1])
        tw.enable()
        qs = []
        for k in range(500):
            tw.write(ctrl(k * 1e-3, tw.q, tw.qd))
            tw.advance()
            qs.append(tw.q)
        errors.append(np.abs(np.array(qs) - ref).max())
    assert errors[0] < 1e-3  # rad, within half a second of brisk motion
    assert errors[1] < errors[0]


def test_newton_euler_is_lagranges_equation_of_the_same_mass_matrix():
    # the two equations of record agree: inverse_dynamics (Euler's equations) has M(q) (the
    # Lagrangian Σ Jᵀ I J) as its q̈ coefficients, and its velocity terms are the Christoffel
    # symbols of that M (by finite differences here); τ_g is its q̇ = q̈ = 0 value
    rng = np.random.default_rng(3)
    lab = wm.WristModel(com=((0.01, -0.02, -0.05), (0.005, 0.03, 0.01), (0.045, 0.004, -0.003)))
    for model in (MODEL, lab):
        for _ in range(5):
            q, v, a = rng.uniform(-1, 1, 3), rng.uniform(-3, 3, 3), rng.uniform(-5, 5, 3)
            M = wm.mass_matrix(model, q)
            h = 1e-6
            D = [(wm.mass_matrix(model, q + h * e) - wm.mass_matrix(model, q - h * e)) / (2 * h)
                 for e in np.eye(3)]
            c = sum(D[k] * v[k] for k in range(3)) @ v - 0.5 * np.array([v @ d @ v for d in D])
            np.testing.assert_allclose(wm.inverse_dynamics(model, q, v, a),
                                       M @ a + c - wm.gravity_torque(model, q), atol=1e-8)
            np.testing.assert_allclose(M, M.T, atol=1e-15)
            assert np.all(np.linalg.eigvalsh(M) > 0)


def test_hard_stops_hold_the_joint_near_its_limit():
    tw = OpenWristTwin(q0=[0.0, 0.0, 0.4])
    tw.enable()
    _hold(tw, 1.0, extra=lambda r: np.array([0.0, 0.0, 3.0]))  # drive RU into its upper stop
    assert ow.Q_MAX[2] < tw.q[2] < ow.Q_MAX[2] + np.radians(1.5)
    assert abs(tw.qd[2]) < 0.05


def test_motor_torque_saturates_at_peak_then_falls_to_the_continuous_rating():
    tw = OpenWristTwin(hard_stop=(200.0, 0.5))
    tw.enable()
    tw.write(np.array([50.0, -50.0, 50.0]))
    tw.advance()
    np.testing.assert_allclose(tw.tau_motor, ow.TAU_PEAK * [1, -1, 1])
    for _ in range(6000):  # six seconds against the stops
        tw.write(np.array([50.0, -50.0, 50.0]))
        tw.advance()
    np.testing.assert_allclose(np.abs(tw.tau_motor), ow.TAU_CONT, rtol=1e-12)


def test_readings_are_encoder_quantised_and_report_the_external_torque():
    tw = OpenWristTwin(q0=[0.1234567, -0.2345678, 0.0345678])
    r = tw.read()
    counts = r.q / ow.RAD_PER_COUNT
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
    assert np.abs(r.q - tw.q).max() <= ow.RAD_PER_COUNT.max() / 2 + 1e-12
    tw.enable()
    push = np.array([0.5, -0.3, 0.2])
    tw.apply_external_torque(push)
    tw.write(tw.gravity(tw.q))
    tw.advance()
    np.testing.assert_allclose(tw.read().tau_h, push)  # the push that acted over the step
    assert tw.qd @ push > 0  # and it moved the robot its way


def test_coulomb_friction_stops_a_spinning_joint():
    tw = OpenWristTwin()
    tw.enable()
    tw.set_state([0.0, 0.0, 0.0], [2.0, 0.0, 0.0])
    _hold(tw, 0.5)
    assert abs(tw.qd[0]) < 0.01


def test_twin_is_a_robot_with_a_clear_state_and_checks_its_options():
    tw = OpenWristTwin(seed=1)
    assert tw.state is RobotState.DISABLED and tw.n_joints == 3
    tw.enable()
    assert tw.state is RobotState.ENABLED
    tw.close()
    assert tw.state is RobotState.DISABLED
    with pytest.raises(InputError, match="sensor"):
        OpenWristTwin(sensor="magic")
    with pytest.raises(InputError, match="substeps"):
        OpenWristTwin(substeps=0)


def test_a_late_long_step_is_integrated_like_many_short_ones():
    a, b = OpenWristTwin(q0=[0.3, -0.2, 0.5]), OpenWristTwin(q0=[0.3, -0.2, 0.5])
    for tw in (a, b):
        tw.enable()
        tw.write(np.array([0.5, -0.5, 2.0]))  # RU driven into its stop
    a.advance(0.02)  # one 20 ms step, as after a stalled tick
    for _ in range(20):
        b.advance(0.001)
    np.testing.assert_allclose(a.q, b.q, atol=2e-3)
    assert np.all(np.isfinite(a.qd)) and abs(a.qd[2]) < 2.0
