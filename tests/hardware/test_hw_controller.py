"""The controller tick: tracking, ramp, learning from the measured torque, gravity, records."""

import numpy as np
import pytest

from hardware.control.controller import Controller, run_trial
from hardware.control.samples import INTERACTING, RAMP, sample_dtype
from hardware.control.trial import TrialSpec, build_family, build_strategy
from hardware.robots.robot import RobotState
from hardware.robots.sim import LinearJoints
from lqrl.errors import InputError
from lqrl.lqr import joint_space_model, lqr
from lqrl.trajectories import stirring
from person.models import IdealParticipant, Participant

INERTIA = [0.01, 0.006, 0.002]
THETA0 = (0.2, 0.2, 0.0, 0.0, 0.0, 0.0, 1.0)
THETA_STAR = (0.4, 0.3, 0.1, 0.0, 0.0, 0.0, 1.0)


def _gain():
    A, B = joint_space_model(INERTIA)
    K, _, _ = lqr(A, B, np.diag([100.0] * 3 + [1.0] * 3), np.eye(3))
    return tuple(map(tuple, K))


def _spec(strategy="lqrl", duration=6.0, ramp=1.0, **kw):
    return TrialSpec(strategy, THETA0, THETA_STAR, _gain(), duration=duration, ramp=ramp, **kw)


class Recorder(Participant):
    """Pushes a known sequence and remembers it."""

    def __init__(self):
        self.pushed = []

    def torque(self, t, x, xi, xi_star):
        tau = np.array([np.sin(7 * t), 0.1 * t, -0.05])
        self.pushed.append((t, tau))
        return tau


def test_impedance_tracks_the_initial_trajectory_after_the_ramp():
    spec = _spec("impedance", duration=4.0)
    s = run_trial(LinearJoints(INERTIA), spec)
    assert s.dtype == sample_dtype(3, 7)
    assert len(s) == 4000
    after = s["t"] >= 2.0
    err = np.abs(s["q"][after] - s["xi"][after, :3]).max()
    assert err < 0.02
    # and ξ(θ0) is what it tracks, not the correct trajectory
    fam = build_family(spec)
    np.testing.assert_allclose(s["xi"][3000], fam.state(np.array(THETA0), s["t"][3000]), atol=1e-9)
    np.testing.assert_allclose(
        s["xi_star"][3000], fam.state(np.array(THETA_STAR), s["t"][3000]), atol=1e-12
    )


def test_ramp_scales_torque_blocks_learning_and_sets_the_flag():
    spec = _spec(duration=3.0, ramp=1.0)
    s = run_trial(LinearJoints(INERTIA), spec, IdealParticipant(kp=[2.0, 2.0, 2.0]))
    ramp = s["t"] < 1.0
    assert np.all(s["flags"][ramp] & RAMP) and not np.any(s["flags"][~ramp] & RAMP)
    assert np.all(s["u_h"][ramp] == 0.0)  # the strategy saw no human torque
    np.testing.assert_array_equal(s["theta"][ramp], np.tile(THETA0, (ramp.sum(), 1)))
    assert np.all(s["u_r"][0] == 0.0)  # the ramp starts from zero torque
    assert not np.all(s["theta"][-1] == THETA0)  # learning starts after the ramp


def test_lqrl_learns_the_correct_trajectory_from_an_ideal_participant():
    s = run_trial(LinearJoints(INERTIA), _spec(duration=8.0), IdealParticipant(kp=[2, 2, 2]))
    start = np.linalg.norm(np.subtract(THETA0, THETA_STAR))
    end = np.linalg.norm(s["theta"][-1] - THETA_STAR)
    assert end < 0.4 * start
    # the person pushes less once the robot has learned
    assert s["flags"][1100] & INTERACTING
    push = np.linalg.norm(s["u_h"], axis=1)
    assert push[-1000:].mean() < 0.5 * push[1000:2000].mean()


def test_strategy_sees_the_measured_torque_one_tick_behind_the_push():
    rec = Recorder()
    c = Controller(LinearJoints(INERTIA), build_strategy(_spec()), correct=build_family(_spec()),
                   theta_star=THETA_STAR, participant=rec, ramp=0.0)
    c.robot.enable()
    s = c.run(0.05)
    pushed = np.array([p for _, p in rec.pushed])
    np.testing.assert_allclose(s["u_h"][1:], pushed[:-1])
    assert np.all(s["u_h"][0] == 0.0)


class NoSensor(LinearJoints):
    def read(self):
        r = super().read()
        r.tau_h = None
        return r


def test_without_a_torque_sensor_the_strategy_sees_the_participants_torque():
    rec = Recorder()
    spec = _spec(duration=0.05, ramp=0.0)
    s = run_trial(NoSensor(INERTIA), spec, rec)
    np.testing.assert_allclose(s["u_h"], np.array([p for _, p in rec.pushed]))


class Hanging(LinearJoints):
    """Joints that fall under a constant load unless the controller holds them up."""

    load = np.array([0.3, -0.2, 0.1])

    def gravity(self, q):
        return self.load.copy()

    def _integrate(self, dt, tau):
        super()._integrate(dt, tau - self.load)


def test_gravity_compensation_is_added_to_the_command_and_not_recorded_as_u_r():
    spec = _spec("impedance", duration=2.0, ramp=1.0)
    robot = Hanging(INERTIA)
    s = run_trial(robot, spec)
    plain = run_trial(LinearJoints(INERTIA), spec)
    # the load is cancelled exactly, even during the ramp's weak gains
    np.testing.assert_allclose(s["q"], plain["q"], atol=1e-12)
    # the record's u_r is the strategy's effort, without the compensation
    np.testing.assert_allclose(s["u_r"], plain["u_r"], atol=1e-9)
    assert robot.state is RobotState.ENABLED
    # and without the compensation the same robot sags
    robot.gravity = lambda q: np.zeros(3)
    robot.set_state(np.zeros(3))
    sag = run_trial(robot, spec)
    assert np.abs(sag["q"] - plain["q"]).max() > 0.01


def test_controller_rejects_mismatched_shapes():
    spec = _spec()
    with pytest.raises(InputError, match="joints"):
        Controller(LinearJoints([1.0, 1.0]), build_strategy(spec), correct=build_family(spec),
                   theta_star=THETA_STAR)
    with pytest.raises(InputError, match="theta_star"):
        Controller(LinearJoints(INERTIA), build_strategy(spec), correct=build_family(spec),
                   theta_star=(1.0, 2.0))
    with pytest.raises(InputError, match="joints"):
        Controller(LinearJoints(INERTIA), build_strategy(spec), correct=stirring(),
                   theta_star=(0, 1, 0, 0))


def test_same_inputs_same_samples():
    spec = _spec(duration=1.5, ramp=0.5)
    a = run_trial(LinearJoints(INERTIA), spec, IdealParticipant(kp=[2, 2, 2]))
    b = run_trial(LinearJoints(INERTIA), spec, IdealParticipant(kp=[2, 2, 2]))
    assert a.tobytes() == b.tobytes()


def test_share_on_the_twin_with_a_realistic_person_stays_within_the_safety_limits():
    # regression: the person's damping used to be clipped with their push, so once Share
    # dropped its gains a push flung the RU joint past 400°/s and tripped the supervisor
    from hardware.control.motion import HOLD_GAIN
    from hardware.robots.twin import OpenWristTwin
    from hardware.safety.supervisor import Supervisor
    from person.models import RealisticParticipant

    spec = TrialSpec("share", (0.2, 0.1, 0, 0.2, 0.2, 0, 1), (0.5, 0.5, 0.2, 0, 0, 0, 1),
                     tuple(map(tuple, HOLD_GAIN)), duration=7.0, ramp=5.0)
    twin = OpenWristTwin()
    sup = Supervisor(twin)
    s = run_trial(twin, spec, RealisticParticipant(seed=1), supervisor=sup)
    assert sup.fault is None
    assert np.any(s["flags"] & INTERACTING)
    assert np.abs(s["qd"]).max() < 4.0  # rad/s, well below the 7 rad/s limit


def test_the_twins_current_sense_goes_through_the_authors_estimate():
    from hardware.control.motion import HOLD_GAIN
    from hardware.robots.twin import OpenWristTwin

    class Steady(Participant):
        def torque(self, t, x, xi, xi_star):
            return np.array([0.0, 0.8, 0.0])

    spec = TrialSpec("impedance", (0, 0, 0, 0, 0, 0, 1), (0, 0, 0, 0, 0, 0, 1),
                     tuple(map(tuple, HOLD_GAIN)), duration=3.0, ramp=0.0)
    twin = OpenWristTwin(sensor="current", current_noise=0.0)
    s = run_trial(twin, spec, Steady())
    # held against the push, the motors resist it: u_h ≈ push − the 0.2 N·m FE deadband
    np.testing.assert_allclose(s["u_h"][-1], [0.0, 0.6, 0.0], atol=0.03)
    assert np.all(s["u_h"][:, 0] == 0.0)  # PS: inside its deadband


class Lean(Participant):
    """Leans on PS ever harder, 2 N·m more each second: past what the motor can hold."""

    def torque(self, t, x, xi, xi_star):
        return np.array([2.0 * t, 0.0, 0.0])


def test_an_unpaced_trial_has_the_safety_of_a_real_session():
    # issue 12: run_trial (simulated studies, Section 6) attached no supervisor, so an unpaced
    # run skipped the torque clamps and the soft-limit trips a real session has
    from hardware.control.motion import HOLD_GAIN
    from hardware.control.samples import SAFE, SATURATED
    from hardware.robots.twin import OpenWristTwin

    spec = TrialSpec("impedance", (0, 0, 0, 0, 0, 0, 1), (0, 0, 0, 0, 0, 0, 1),
                     tuple(map(tuple, HOLD_GAIN)), duration=4.0, ramp=0.0)
    twin = OpenWristTwin()
    s = run_trial(twin, spec, Lean())
    sat, safe = np.flatnonzero(s["flags"] & SATURATED), np.flatnonzero(s["flags"] & SAFE)
    # the hold asks more than PS's 4.48 N·m peak: clamped; PS gives way to its soft limit: safe
    assert len(sat) and len(safe) and sat[0] < safe[0]
    tau = s["u_r"] + np.array([twin.gravity(q) for q in s["q"]])  # what the motors were asked
    assert np.all(np.abs(tau[:safe[0]]) <= twin.limits.tau_max + 1e-12)
    assert s["q"][safe[0], 0] > twin.limits.q_max[0] - np.radians(1.0)
    assert np.all(s["flags"][safe[0]:] & SAFE)  # and it holds until re-enabled
    # without the supervisor (the bare tick) neither happens
    bare = run_trial(OpenWristTwin(), spec, Lean(), safety=False)
    assert not np.any(bare["flags"] & (SATURATED | SAFE))
