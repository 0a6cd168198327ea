"""The statistics reproduce docs/design.md §4's reference values and agree with statsmodels."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pingouin as pg
import pytest
from scipy import stats as sps
from statsmodels.stats.anova import AnovaRM

from analysis import stats

MD_12_1 = Path(__file__).parent / "data" / "md_12_1.csv"  # Maxwell & Delaney Table 12.1


def _by_effect(table: pd.DataFrame) -> dict:
    return table.set_index("effect").to_dict(orient="index")


def test_pingouin_is_new_enough_for_the_3x3_epsilon():
    major, minor = (int(x) for x in pg.__version__.split(".")[:2])
    assert (major, minor) >= (0, 7)


def test_rm_anova2_reference_values():
    df = pg.read_dataset("rm_anova2")  # ships with pingouin: works offline
    r = _by_effect(stats.rm_anova_two_way(df, "Performance", ("Time", "Metric"), "Subject"))
    assert r["Time"]["F"] == pytest.approx(33.852, abs=1e-3)
    assert (r["Time"]["df1"], r["Time"]["df2"]) == (1, 9)
    assert r["Time"]["p"] == pytest.approx(0.000254, abs=1e-6)
    assert r["Metric"]["F"] == pytest.approx(26.959, abs=1e-3)
    inter = r["Time:Metric"]
    assert inter["F"] == pytest.approx(12.632, abs=1e-3)
    assert (inter["df1"], inter["df2"]) == (2, 18)
    assert inter["eps"] == pytest.approx(0.72717, abs=1e-5)
    assert inter["p_gg"] == pytest.approx(0.00171, abs=1e-5)


def test_maxwell_delaney_12_1_with_greenhouse_geisser_as_afex():
    df = pd.read_csv(MD_12_1)
    r = _by_effect(stats.rm_anova_two_way(df, "rt", ("angle", "noise"), "id"))
    assert r["angle"]["F"] == pytest.approx(40.72, abs=5e-3)
    assert r["noise"]["F"] == pytest.approx(33.77, abs=5e-3)
    assert r["angle:noise"]["F"] == pytest.approx(45.31, abs=5e-3)
    assert r["angle"]["df1_gg"] == pytest.approx(1.9233, abs=1e-4)
    assert r["angle"]["df2_gg"] == pytest.approx(17.309, abs=1e-3)
    assert r["angle"]["p_gg"] == pytest.approx(3.402e-07, rel=1e-3)
    assert r["angle:noise"]["df1_gg"] == pytest.approx(1.8080, abs=1e-4)
    assert r["angle:noise"]["df2_gg"] == pytest.approx(16.272, abs=1e-3)
    assert r["angle:noise"]["p_gg"] == pytest.approx(3.454e-07, rel=1e-3)
    assert r["angle"]["effect_size"] == pytest.approx(0.390, abs=1e-3)
    assert r["noise"]["effect_size"] == pytest.approx(0.387, abs=1e-3)
    assert r["angle:noise"]["effect_size"] == pytest.approx(0.188, abs=1e-3)
    assert np.isnan(r["noise"]["mauchly_W"])  # a two-level factor: sphericity holds trivially
    assert r["noise"]["eps"] == 1.0 and r["noise"]["p_gg"] == r["noise"]["p"]
    assert 0 < r["angle"]["mauchly_p"] <= 1


@pytest.mark.parametrize("name", ["rm_anova2", "md_12_1"])
def test_f_and_df_agree_with_statsmodels(name):
    if name == "rm_anova2":
        df, dv, subject = pg.read_dataset("rm_anova2"), "Performance", "Subject"
        within = ["Time", "Metric"]
    else:
        df, dv, within, subject = pd.read_csv(MD_12_1), "rt", ["angle", "noise"], "id"
    ours = _by_effect(stats.rm_anova_two_way(df, dv, tuple(within), subject))
    table = AnovaRM(df, dv, subject, within=within).fit().anova_table
    for effect, row in table.iterrows():
        mine = ours[effect]
        assert mine["F"] == pytest.approx(row["F Value"], rel=1e-9)
        assert mine["df1"] == row["Num DF"] and mine["df2"] == row["Den DF"]
        assert mine["p"] == pytest.approx(row["Pr > F"], rel=1e-6)


def _study_like(seed=1, n=12, interaction=True):
    """A 3 strategy x 3 task design where lqrl is best in two tasks only (when interaction)."""
    rng = np.random.default_rng(seed)
    rows = []
    for p in range(n):
        subject_effect = rng.normal(0, 1)
        for s in ("share", "deform", "lqrl"):
            for t in ("global", "local", "timing"):
                mean = 10.0
                if s == "lqrl" and (t != "timing" or not interaction):
                    mean = 5.0
                rows.append({"participant": f"P{p:02d}", "strategy": s, "task": t,
                             "cost": mean + subject_effect + rng.normal(0, 1)})
    return pd.DataFrame(rows)


def test_simple_effects_are_one_way_anovas_per_task_and_agree_with_statsmodels():
    df = _study_like()
    res = stats.analyze_measure(df, "cost")
    assert res.interaction is True
    assert res.simple_effects["task"].tolist() == ["global", "local", "timing"]
    assert list(res.simple_effects.columns) == ["task", *stats.ANOVA_COLUMNS]
    for se in res.simple_effects.to_dict(orient="records"):
        sub = df[df.task == se["task"]]
        row = AnovaRM(sub, "cost", "participant", within=["strategy"]).fit().anova_table.iloc[0]
        assert se["F"] == pytest.approx(row["F Value"], rel=1e-9)
        assert (se["df1"], se["df2"]) == (row["Num DF"], row["Den DF"])
    by_task = res.simple_effects.set_index("task").to_dict(orient="index")
    assert by_task["global"]["p_gg"] < 0.001 and by_task["timing"]["p_gg"] > 0.01


def test_posthoc_is_paired_t_holm_corrected_within_each_task_lqrl_first():
    df = _study_like()
    res = stats.analyze_measure(df, "cost")
    assert list(res.posthoc.columns) == ["task", *stats.PAIRED_COLUMNS]
    glob = res.posthoc[res.posthoc.task == "global"].to_dict(orient="records")
    assert [(r["A"], r["B"]) for r in glob] == [("lqrl", "share"), ("lqrl", "deform"),
                                                ("share", "deform")]
    wide = df[df.task == "global"].pivot(index="participant", columns="strategy", values="cost")
    raw = [sps.ttest_rel(wide[a], wide[b]).pvalue for a, b in [("lqrl", "share"),
                                                                ("lqrl", "deform"),
                                                                ("share", "deform")]]
    order = np.argsort(raw)
    holm = np.empty(3)
    running = 0.0
    for rank, i in enumerate(order):  # Holm step-down, monotone
        running = max(running, min(1.0, (3 - rank) * raw[i]))
        holm[i] = running
    for r, p, ph in zip(glob, raw, holm, strict=True):
        assert r["p"] == pytest.approx(p, rel=1e-9)
        assert r["p_holm"] == pytest.approx(ph, rel=1e-9)
    assert glob[0]["significant"] and not glob[2]["significant"]


def test_without_an_interaction_posthoc_uses_strategy_marginal_means():
    df = _study_like(interaction=False)
    res = stats.analyze_measure(df, "cost")
    assert res.interaction is False and res.simple_effects.empty
    assert list(res.simple_effects.columns) == ["task", *stats.ANOVA_COLUMNS]
    assert set(res.posthoc["task"]) == {"all"}
    first = res.posthoc.iloc[0]
    assert first["A"] == "lqrl" and first["significant"]


def test_incomplete_data_is_refused():
    df = _study_like().iloc[1:]
    with pytest.raises(ValueError, match="exactly one value"):
        stats.rm_anova_two_way(df, "cost")


def _answers(seed=0, n=12):
    """Two items per scale, the second reverse-worded and answered consistently."""
    rng = np.random.default_rng(seed)
    rows = []
    for p in range(n):
        for s, base in (("share", 3), ("deform", 3), ("lqrl", 6)):
            agree = int(np.clip(base + rng.integers(-1, 2), 1, 7))
            rows.append({"participant": f"P{p}", "strategy": s, "item": "learned",
                         "reverse": False, "value": agree})
            rows.append({"participant": f"P{p}", "strategy": s, "item": "not_learned",
                         "reverse": True, "value": 8 - agree})
    return pd.DataFrame(rows)


def test_questionnaire_reverse_codes_then_alpha_scores_anova_and_posthoc():
    ans = _answers()
    q = stats.questionnaire(ans, {"learning": ["learned", "not_learned"]},
                            strategies=["share", "deform", "lqrl"])
    assert q.scales == ["learning"]
    (rel,) = q.reliability.itertuples()
    assert rel.alpha == pytest.approx(1.0)  # perfectly consistent once reverse-coded
    assert rel.alpha_lo <= rel.alpha <= rel.alpha_hi
    means = q.scores.groupby("strategy")["score"].mean()
    assert means["lqrl"] > 5 and means["share"] < 4
    (anova,) = q.anova.itertuples()
    assert anova.scale == "learning" and (anova.df1, anova.df2) == (2, 22)
    scores = ans[ans.item == "learned"].rename(columns={"value": "score"})
    ref = AnovaRM(scores, "score", "participant", within=["strategy"]).fit().anova_table.iloc[0]
    assert anova.F == pytest.approx(ref["F Value"], rel=1e-9)
    assert list(zip(q.posthoc.A, q.posthoc.B, strict=True)) == [("lqrl", "share"),
                                                                ("lqrl", "deform")]
    assert q.posthoc["significant"].all()


def test_alpha_without_reverse_coding_would_be_negative():
    ans = _answers()
    rng = np.random.default_rng(5)
    ans["value"] = np.clip(ans["value"] + rng.integers(-1, 2, len(ans)), 1, 7)
    wide = ans.pivot_table(index=["participant", "strategy"], columns="item", values="value")
    raw_alpha, _ = stats.cronbach_alpha(wide)
    assert raw_alpha < 0
    assert stats.reverse_code([1, 4, 7], [True, False, True]).tolist() == [7, 4, 1]


def test_alpha_agrees_with_its_textbook_formula():
    rng = np.random.default_rng(3)
    base = rng.normal(size=40)
    wide = pd.DataFrame({"a": base + rng.normal(0, .5, 40), "b": base + rng.normal(0, .5, 40)})
    k = 2
    expected = k / (k - 1) * (1 - wide.var(ddof=1).sum() / wide.sum(axis=1).var(ddof=1))
    alpha, (lo, hi) = stats.cronbach_alpha(wide)
    assert alpha == pytest.approx(expected, rel=1e-9)
    assert lo < alpha < hi


def test_undefined_values_are_null_in_results_json_not_nan():
    from analysis.report import dumps

    text = dumps({"a": float("nan"), "b": [1.0, float("inf")], "c": {"d": np.float64("nan")}})
    assert json.loads(text) == {"a": None, "b": [1.0, None], "c": {"d": None}}


def test_alpha_is_undefined_when_nobody_varies():
    wide = pd.DataFrame({"a": [4, 4, 4, 4], "b": [4, 4, 4, 4]})
    alpha, (lo, hi) = stats.cronbach_alpha(wide)
    assert np.isnan([alpha, lo, hi]).all()


def test_identical_strategies_have_no_t_but_p_one_and_no_effect():
    df = _study_like(seed=2)
    df.loc[df.strategy == "deform", "cost"] = df.loc[df.strategy == "share", "cost"].to_numpy()
    tests = stats.paired_tests(df[df.task == "global"], "cost")
    (tie,) = [r for _, r in tests.iterrows() if {r["A"], r["B"]} == {"share", "deform"}]
    assert np.isnan(tie["T"]) and tie["p"] == 1.0 and tie["effect_size"] == 0.0
    assert not tie["significant"] and tie["dof"] == 11.0
    assert tests["significant"].dtype == bool


def test_the_worked_examples_in_the_docstrings_hold():
    import doctest

    result = doctest.testmod(stats)
    assert result.attempted > 0 and result.failed == 0
