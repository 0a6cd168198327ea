"""The Section 6 scenarios, run small, show the paper's orderings (the full runs are the CLI's)."""

import numpy as np
import pytest

from analysis import metrics
from analysis.cost import total_cost
from study.scenarios import best_case, hypothesis_space, observation_model
from study.scenarios.common import Q_ARM, R_ARM, THRESHOLD, rms_error
from study.scenarios.features import feature_shape, ranged_distance
from study.scenarios.kitchen import (
    CONDITIONS,
    DEFAULT_PERSON,
    MOVE,
    RULE_LAMBDA1,
    STOVE_REACH,
    TRIAL,
    USER,
    USER_REACH,
    W_STOVE,
    Kitchen,
    Person,
)


@pytest.fixture(scope="module")
def kitchen():
    return Kitchen()


@pytest.fixture(scope="module")
def om_runs(kitchen):
    return observation_model.run(kitchen=kitchen)


def test_best_case_lqrl_learns_like_replan_and_far_better_than_deform():
    runs = best_case.run(duration=4.0, timing_calls=50)
    err = {n: rms_error(r.extras["learned"], r.extras["correct"]) for n, r in runs.items()}
    effort = {n: metrics.human_effort(r.samples) for n, r in runs.items()}
    assert err["lqrl"] < 0.5 * err["deform"]
    assert err["replan"] < 0.5 * err["deform"]
    assert effort["lqrl"] < effort["deform"]
    # LQR+L's learned θ is closer to θ* than where it started; Deform never changes θ
    start = np.linalg.norm(best_case.THETA0 - best_case.THETA_STAR)
    assert metrics.final_parameter_error(runs["lqrl"].samples, best_case.THETA_STAR) < start
    np.testing.assert_array_equal(runs["deform"].samples["theta"][-1], best_case.THETA0)
    # Replan really re-solved its trajectory optimisation after corrections (each solve timed;
    # how much slower than an LQR+L step is benchmarks/strategies.py's figure, not a test's)
    replan = runs["replan"].extras["update_seconds"]
    assert len(replan) > 0 and (replan > 0).all()


def test_best_case_the_person_stops_pushing_lqrl_but_not_deform():
    runs = best_case.run(duration=5.0, strategies=("deform", "lqrl"), timing_calls=10)
    late = {n: np.linalg.norm(r.samples["u_h"][-1000:], axis=1).mean() for n, r in runs.items()}
    early = {n: np.linalg.norm(r.samples["u_h"][:1000], axis=1).mean() for n, r in runs.items()}
    assert late["lqrl"] < 0.35 * early["lqrl"]
    assert late["lqrl"] < 0.4 * late["deform"]
    assert late["deform"] > 0.5 * early["deform"]


def test_the_ideal_person_pushes_exactly_by_lambda1_e_p_and_all_conditions_share_one_person(
        kitchen):
    # a state off both the plan and the correct trajectory, with velocity errors too
    xi_star, xi = np.array([0.3, 1.2, 0.5, -0.4]), np.array([0.2, 1.1, -0.3, 0.6])
    x = np.array([0.25, 1.3, 0.1, 0.2])
    kp = DEFAULT_PERSON.kp
    pushes = {}
    for c in CONDITIONS:
        person = kitchen.participant(c)
        person.reset(0)
        pushes[c] = person.torque(0.0, x, xi, xi_star)
        assert (person.start, person.stop) == (kp * DEFAULT_PERSON.engage,
                                               kp * DEFAULT_PERSON.release)
    # Eq. 5 with the robot's λ1 = 1, λ2 = 0: no velocity term, by the plan's error
    np.testing.assert_array_equal(pushes["lqrl_ideal"], kp * RULE_LAMBDA1 * (xi_star - xi)[:2])
    # the same person, looking at where the robot is, in Share and LQR+L actual
    np.testing.assert_array_equal(pushes["lqrl_actual"], kp * (xi_star - x)[:2])
    np.testing.assert_array_equal(pushes["share"], pushes["lqrl_actual"])


def test_share_cedes_only_while_the_person_is_in_contact(kitchen):
    share = kitchen.strategy("share")
    x, xi = np.zeros(4), share.family.state(share.theta0, 0.0)
    share.step(0.0, x, np.array([1.0, 0.0]), 1e-3)
    assert share.scale == 0.0  # ceded during contact
    u_r, _ = share.step(1e-3, x, np.zeros(2), 1e-3)
    assert share.scale == 1.0  # full gains at the next tick without contact: no quiet, no ramp
    np.testing.assert_allclose(u_r, kitchen.gain @ (share.family.state(share.theta0, 1e-3) - x))
    assert np.linalg.norm(xi) > 0


def test_the_hypothesis_is_one_feature_weight_with_an_exact_jacobian(kitchen):
    robot, correct = kitchen.robot_family, kitchen.correct_family
    assert robot.names == ("stove",) and robot.n_params == 1
    assert correct.names == ("stove", "user")
    # ∂ξ/∂θ is the DMP's Jacobian through the weights: ξ is affine in θ, so the difference
    # quotient equals it at any step
    t, theta = kitchen.t_half, np.array([0.1])
    fd = (robot.state(theta + 0.2, t) - robot.state(theta, t)) / 0.2
    np.testing.assert_allclose(robot.jacobian(theta, t)[:, 0], fd, atol=1e-9)
    np.testing.assert_allclose(robot.jacobian(theta, t)[:, 0], correct.jacobian(theta, t)[:, 0],
                               rtol=1e-12)

    # weighing a feature moves the hand up its gradient: away from the stove at the stove,
    # away from the person late in the movement
    def hand(family, th, at):
        return kitchen.arm.fk(family.state(np.asarray(th, float), at)[:2])

    def dist(p, c):
        return np.linalg.norm(p - c)

    assert dist(hand(robot, [W_STOVE], t), kitchen.stove) > dist(hand(robot, [0.0], t),
                                                                   kitchen.stove) + 0.03
    user = hand(correct, [0.0, 0.5], kitchen.t_late)
    assert dist(user, USER) > dist(hand(correct, [0.0, 0.0], kitchen.t_late), USER) + 0.05
    # the DMP renders each feature's gradient shape (unit peak) to within 5 % of its peak
    times = np.arange(0.0, TRIAL, 0.01)
    nominal = correct.sample([0.0, 0.0], times)[:, :2]
    for k, (centre, reach) in enumerate(((kitchen.stove, STOVE_REACH), (USER, USER_REACH))):
        want = feature_shape(kitchen.arm, ranged_distance(centre, reach), nominal, times, MOVE)
        got = correct.sample(np.eye(2)[k], times)[:, :2] - nominal
        assert np.linalg.norm(got - want, axis=1).max() < 0.05
    # the pick and place stay where they are
    for at in (0.0, 5.0):
        np.testing.assert_allclose(hand(correct, [W_STOVE, 1.0], at), hand(correct, [0, 0], at),
                                   atol=0.01)


def test_observation_model_lqrl_learns_the_stove_weight_and_costs_less_than_share(kitchen,
                                                                                  om_runs):
    cost = {c: total_cost(r.samples, Q_ARM, R_ARM) for c, r in om_runs.items()}
    assert cost["lqrl_ideal"] < 0.8 * cost["share"]
    assert cost["lqrl_actual"] < 0.8 * cost["share"]
    # Share never changes the trajectory; both LQR+L robots learn θ near the stove's weight
    np.testing.assert_array_equal(om_runs["share"].samples["theta"][-1], kitchen.theta0)
    for c in ("lqrl_ideal", "lqrl_actual"):
        assert om_runs[c].strategy.theta[0] == pytest.approx(W_STOVE, rel=0.15)
    # the person has to guide Share more often than LQR+L
    n = {c: metrics.corrections(r.samples, THRESHOLD) for c, r in om_runs.items()}
    assert n["share"] > n["lqrl_ideal"] and n["share"] > n["lqrl_actual"]


def test_sensitivity_runs_every_condition_for_each_person(kitchen, om_runs):
    soft = Person(kp=5.0)
    rows = observation_model.sensitivity(people=(soft, DEFAULT_PERSON), kitchen=kitchen)
    assert [p for p, _ in rows] == [soft, DEFAULT_PERSON]
    for person, runs in rows:
        assert list(runs) == list(CONDITIONS)
        assert all(r.extras["person"] == person.as_dict() for r in runs.values())
    np.testing.assert_array_equal(rows[1][1]["lqrl_ideal"].samples, om_runs["lqrl_ideal"].samples)
    # a softer person pushes less hard: the first push of the run is about half as large
    first = [np.abs(runs["lqrl_ideal"].samples["u_h"]).max() for _, runs in rows]
    assert first[0] < first[1]


def test_hypothesis_space_share_wins_once_the_hidden_feature_dominates(kitchen):
    small, large = hypothesis_space.run(weights=(0.0, 1.0), kitchen=kitchen)
    c = {k: total_cost(r.samples, Q_ARM, R_ARM) for k, r in small.items()}
    assert c["lqrl_ideal"] < c["share"] and c["lqrl_actual"] < c["share"]
    c = {k: total_cost(r.samples, Q_ARM, R_ARM) for k, r in large.items()}
    assert c["share"] < c["lqrl_ideal"] and c["share"] < c["lqrl_actual"]
    assert large["share"].extras["hidden_weight"] == 1.0
    for r in (*small.values(), *large.values()):
        assert metrics.corrections(r.samples, THRESHOLD) >= 1


def test_the_scenarios_are_deterministic(kitchen):
    a = kitchen.run("lqrl_actual", hidden=0.25)
    b = kitchen.run("lqrl_actual", hidden=0.25)
    np.testing.assert_array_equal(a.samples, b.samples)
