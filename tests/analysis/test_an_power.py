"""The power analysis's sources and rule: a study folder read as analyze reads it (same
exclusions), the bootstrap of whole participants, analyze's gating of the follow-up tests."""

import numpy as np
import pytest
from an_synthetic import write_study

from analysis.load import load_study
from analysis.power import estimate as power
from lqrl.errors import InputError


def test_study_source_has_the_observed_cells_of_analyzes_participants(tmp_path):
    write_study(tmp_path / "s.sqlite", n=5, seed=2, skip=[("P03", "lqrl", "local")])
    study = load_study(tmp_path)
    normal = power.study_source(tmp_path)
    boot = power.study_source(tmp_path, resample=True)
    assert normal.about["participants"] == 4 == boot.pool["cost"].shape[0]
    assert [e["participant"] for e in normal.about["excluded"]] == ["P03"]
    trials = study.trials
    for m in ("cost", "interaction_time", "smoothness"):
        for t, task in enumerate(study.tasks):
            for s, strategy in enumerate(study.strategies):
                cell = trials[(trials["task"] == task) & (trials["strategy"] == strategy)]
                assert normal.means[m][t, s] == pytest.approx(cell[m].mean())
                assert sorted(boot.pool[m][:, t, s]) == pytest.approx(sorted(cell[m]))
        assert normal.covs[m].shape == (9, 9)


def test_bootstrap_draws_whole_participants_for_every_measure():
    rng = np.random.default_rng(0)
    pool = {m: rng.normal(size=(6, 3, 3)) for m in ("a", "b")}
    src = power.Bootstrap(["lqrl", "share", "deform"], ["x", "y", "z"], pool)
    draw = src.draw(np.random.default_rng(1), 5, 8)
    for k in range(5):
        for i in range(8):
            # the same person (one row of the pool) in every cell and every measure
            row = [j for j in range(6) if np.array_equal(pool["a"][j], draw["a"][k, i])]
            assert len(row) == 1 and np.array_equal(pool["b"][row[0]], draw["b"][k, i])


def test_follow_up_tests_count_only_on_their_branch_of_the_interaction():
    """Simple effects and per-task pairs need a significant interaction, the 'all' pairs its
    absence: their power is bounded by the interaction's (or its complement)."""
    cov = np.full((9, 9), 0.5)
    np.fill_diagonal(cov, 1.0)
    means = np.array([[0.0, 0.8, 1.2], [0.0, 0.1, 0.0], [0.3, 0.9, 0.6]])
    src = power.Normal(["lqrl", "share", "deform"], ["g", "l", "t"], {"y": means}, {"y": cov})
    res = power.power_analysis(src, [6, 10], sims=600, seed=2)["measures"]["y"]
    inter = np.array(res["anova"]["strategy:task"])
    assert 0.05 < inter[0] < 0.95  # both branches occur
    for curve in res["simple_effects"].values():
        assert np.all(np.array(curve) <= inter)
    for p in res["posthoc"]:
        bound = 1 - inter if p["task"] == "all" else inter
        assert np.all(np.array(p["power"]) <= bound + 1e-12)
    assert any(p["task"] == "all" and p["power"][0] > 0 for p in res["posthoc"])


def test_datasets_at_one_n_do_not_depend_on_the_other_ns():
    cov = np.eye(9)
    src = power.Normal(["a", "b", "c"], ["x", "y", "z"], {"y": np.zeros((3, 3))}, {"y": cov})
    alone = power.power_analysis(src, [8], sims=300, seed=9)["measures"]["y"]
    among = power.power_analysis(src, [4, 8, 12], sims=300, seed=9)["measures"]["y"]
    assert [v[1] for v in among["anova"].values()] == [v[0] for v in alone["anova"].values()]


def test_a_covariance_that_is_not_positive_semi_definite_is_an_input_error():
    cov = np.full((9, 9), -0.9)
    np.fill_diagonal(cov, 1.0)
    with pytest.raises(InputError, match="not positive semi-definite"):
        power.Normal(["a", "b", "c"], ["x", "y", "z"], {"y": np.zeros((3, 3))}, {"y": cov})


def test_a_design_error_shows_a_huge_value_cut_short(tmp_path):
    """A [means] that is a list of 300-digit numbers (found by the junk test) is named in a
    message of one short line, not echoed whole."""
    path = tmp_path / "design.toml"
    path.write_text('strategies = ["a", "b"]\ntasks = ["t", "u"]\nsd = 1\nr = 0.5\n'
                    f"means = [{'7' * 300}, -{'1' * 80}]\n")
    with pytest.raises(InputError) as err:
        power.design_source(path)
    message = str(err.value)
    assert "design.toml: means: expected a table" in message and "\n" not in message
    assert len(message) < len(str(path)) + 160  # the path, the words and 80 characters of value
