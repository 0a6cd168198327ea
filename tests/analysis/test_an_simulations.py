"""Section 6's summaries (analysis.section6.summary) on runs whose numbers are known."""

from types import SimpleNamespace

import numpy as np
import pytest
from an_synthetic import synthetic_samples

from analysis import cost
from analysis.section6 import summary as simulations
from study.scenarios.common import Q_ARM, R_ARM


def _run(offset: float, pushes: int, hidden=None):
    """A 2-joint run 1 s long: a constant error ``offset`` in q1, ``pushes`` separate pushes."""
    s = synthetic_samples(duration=1.0, fs=1000.0, n=2, m=3)
    s["q"][:, 0] = offset
    for k in range(pushes):
        s["u_h"][100 + 200 * k:150 + 200 * k] = [0.5, 0.0]
    return SimpleNamespace(samples=s, extras={"hidden_weight": hidden})


def test_observation_model_summary_table_and_json():
    runs = {"share": _run(0.2, 3), "lqrl_ideal": _run(0.1, 2), "lqrl_actual": _run(0.1, 1)}
    summary = simulations.summarise_observation_model(runs)
    assert summary.index.tolist() == ["share", "lqrl_ideal", "lqrl_actual"]
    assert summary.at["share", "total_cost"] == pytest.approx(400 * 0.2**2 * 0.999)  # Eq. 2
    assert summary["corrections"].tolist() == [3, 2, 1]
    table = simulations.table("observation-model", summary)
    assert table.columns.tolist() == ["condition", "total_cost", "percent_of_share",
                                      "corrections"]
    assert table["condition"].tolist() == ["Share", "LQR+L, Ideal", "LQR+L, Actual"]
    assert table["percent_of_share"].tolist() == pytest.approx([100.0, 25.0, 25.0])
    out = simulations.as_json("observation-model", summary)
    assert out["strategies"]["lqrl_actual"] == {
        "total_cost": cost.total_cost(runs["lqrl_actual"].samples, Q_ARM, R_ARM),
        "corrections": 1}
    assert type(out["strategies"]["share"]["corrections"]) is int


def test_hypothesis_space_sweep_is_tidy_and_its_table_one_row_per_weight():
    rows = [{"share": _run(0.1, 1, w), "lqrl_actual": _run(0.1 + w, 2, w)} for w in (0.0, 0.5)]
    summary = simulations.summarise_hypothesis_space(rows)
    assert summary.columns.tolist() == ["hidden_weight", "condition", "total_cost",
                                        "corrections"]
    assert len(summary) == 4
    table = simulations.table("hypothesis-space", summary)
    assert table.columns.tolist() == ["hidden_weight_rad", "share_total_cost",
                                      "share_corrections", "lqrl_actual_total_cost",
                                      "lqrl_actual_corrections"]
    assert table["hidden_weight_rad"].tolist() == [0.0, 0.5]
    assert table["lqrl_actual_total_cost"].iloc[1] == pytest.approx(400 * 0.6**2 * 0.999)
    sweep = simulations.as_json("hypothesis-space", summary)["sweep"]
    assert [list(e) for e in sweep] == [["hidden_weight", "share", "lqrl_actual"]] * 2
    assert sweep[1]["lqrl_actual"]["corrections"] == 2


def test_best_case_summary_per_strategy():
    correct = np.zeros((50, 2))
    run = _run(0.0, 1)
    run.theta_star = np.array([0.0, 0.0, 0.0])
    run.samples["theta"][-1] = [0.3, 0.4, 0.0]
    run.extras.update(learned=correct + [0.3, 0.4], correct=correct,
                      update_seconds=np.array([1e-6, 2e-6, 9e-6]))
    summary = simulations.summarise_best_case({"lqrl": run})
    row = summary.loc["lqrl"]
    assert row["final_trajectory_error"] == pytest.approx(0.5)
    assert row["final_parameter_error"] == pytest.approx(0.5)
    assert row["human_effort"] == pytest.approx(0.5 * 0.05, rel=0.05)
    assert row["update_us_median"] == pytest.approx(2.0)
    table = simulations.table("best-case", summary)
    assert table.columns[0] == "strategy" and table["strategy"].tolist() == ["LQR+L"]
