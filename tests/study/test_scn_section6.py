"""The Section 6 scenarios, run small, show the paper's orderings (the full runs are the CLI's)."""

import numpy as np
import pytest

from analysis import metrics
from analysis.cost import total_cost
from study.scenarios import best_case, hypothesis_space, observation_model
from study.scenarios.common import Q_ARM, R_ARM, THRESHOLD, rms_error
from study.scenarios.kitchen import Kitchen


@pytest.fixture(scope="module")
def kitchen():
    return Kitchen()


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
    # Replan really solved (measured), and each solve is far slower than an LQR+L step
    replan = runs["replan"].extras["update_seconds"]
    assert len(replan) > 0
    assert np.median(replan) > 20 * np.median(runs["lqrl"].extras["update_seconds"])


def test_best_case_the_person_stops_pushing_lqrl_but_not_deform():
    runs = best_case.run(duration=5.0, strategies=("deform", "lqrl"), timing_calls=10)
    late = {n: np.linalg.norm(r.samples["u_h"][-1000:], axis=1).mean() for n, r in runs.items()}
    early = {n: np.linalg.norm(r.samples["u_h"][:1000], axis=1).mean() for n, r in runs.items()}
    assert late["lqrl"] < 0.35 * early["lqrl"]
    assert late["lqrl"] < 0.4 * late["deform"]
    assert late["deform"] > 0.5 * early["deform"]


def test_observation_model_lqrl_costs_less_than_share_either_way(kitchen):
    runs = observation_model.run(kitchen=kitchen)
    cost = {c: total_cost(r.samples, Q_ARM, R_ARM) for c, r in runs.items()}
    assert cost["lqrl_ideal"] < 0.8 * cost["share"]
    assert cost["lqrl_actual"] < 0.8 * cost["share"]
    # Share never changes the trajectory; LQR+L bends it away from the stove
    np.testing.assert_array_equal(runs["share"].samples["theta"][-1], kitchen.theta0)
    t = kitchen.t_half
    away = kitchen.robot_family.state(runs["lqrl_ideal"].strategy.theta, t)[:2]
    nominal = kitchen.robot_family.state(kitchen.theta0, t)[:2]
    assert (away - nominal) @ kitchen.d_stove > 0.1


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
