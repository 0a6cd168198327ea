"""The vectorised tests of the power analysis equal ``analysis.stats`` (pingouin) on random
datasets — F, p, ε, p_GG, Holm-corrected p and every decision — and the power they give matches
the exact power of the noncentral F and t distributions."""

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from analysis import stats
from analysis.power import estimate as power
from analysis.power.anova import holm, measure_tests

STRATEGIES = ["lqrl", "share", "deform"]
TASKS = ["global", "local", "timing"]


def _records(table: pd.DataFrame) -> list[dict]:
    return table.to_dict(orient="records")


def _tidy(cells: np.ndarray) -> pd.DataFrame:
    """(N, T, S) cells -> analyze's tidy table."""
    n = cells.shape[0]
    return pd.DataFrame([{"participant": f"P{i}", "task": t, "strategy": s,
                          "cost": float(cells[i, a, b])}
                         for i in range(n) for a, t in enumerate(TASKS)
                         for b, s in enumerate(STRATEGIES)])


def _random_datasets(seed: int, k: int, n: int, interaction: float) -> np.ndarray:
    """K random datasets with unequal variances and correlations (sphericity violated)."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(9, 9)) * rng.uniform(0.1, 0.6, size=9)
    means = np.outer([0.0, 0.5, 1.0], [1.0, 0.2, 0.0]) * interaction + rng.normal(size=(3, 3))
    return means + (rng.normal(size=(k, n, 9)) @ A.T).reshape(k, n, 3, 3)


def _close(a, b):
    if b is None or not np.isfinite(b):
        return not np.isfinite(a)
    return a == pytest.approx(b, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("seed,n,interaction", [(1, 5, 0.0), (2, 8, 3.0), (3, 12, 1.0),
                                                (4, 6, 6.0), (5, 20, 0.3)])
def test_vectorised_tests_equal_analyze_on_random_datasets(seed, n, interaction):
    Y = _random_datasets(seed, 4, n, interaction)
    pairs = [(i, j) for *_, i, j in power.pair_indices(STRATEGIES)]
    vt = measure_tests(Y, pairs)
    dec = power.decide(vt)
    for k in range(Y.shape[0]):
        ref = stats.analyze_measure(_tidy(Y[k]), "cost", "strategy", "task", "participant",
                                    factor_levels=STRATEGIES, by_levels=TASKS)
        for row in _records(ref.anova):
            ft = vt.anova[row["effect"]]
            for key in ("F", "p", "p_gg", "eps"):
                assert _close(getattr(ft, key)[k], row[key]), (row["effect"], key)
            assert (ft.df1, ft.df2) == (row["df1"], row["df2"])
            assert bool(dec.anova[row["effect"]][k]) == (row["p_gg"] < stats.ALPHA)
        interaction_sig = bool(ref.interaction)
        simple = _records(ref.simple_effects)
        assert len(simple) == (len(TASKS) if interaction_sig else 0)
        for row in simple:
            t = TASKS.index(row["task"])
            for key in ("F", "p", "p_gg", "eps"):
                assert _close(getattr(vt.simple[t], key)[k], row[key]), (row["task"], key)
            assert bool(dec.simple[k, t]) == (row["p_gg"] < stats.ALPHA)
        assert not dec.simple[k].any() or interaction_sig
        for row in _records(ref.posthoc):
            j = pairs.index((STRATEGIES.index(row["A"]), STRATEGIES.index(row["B"])))
            if row["task"] == "all":
                p, ph, sig = vt.p_marginal[k, j], vt.p_holm_marginal[k, j], dec.marginal[k, j]
            else:
                t = TASKS.index(row["task"])
                p, ph, sig = vt.p_within[k, t, j], vt.p_holm_within[k, t, j], dec.within[k, t, j]
            assert _close(p, row["p"]) and _close(ph, row["p_holm"])
            assert bool(sig) == row["significant"]
        # the branch analyze did not take reports nothing significant
        assert not (dec.within[k].any() and not interaction_sig)
        assert not (dec.marginal[k].any() and interaction_sig)


def test_both_branches_of_the_rule_are_exercised():
    """The random datasets above reach both of analyze's branches (else the test is weak)."""
    seen = set()
    for seed, n, inter in [(1, 5, 0.0), (2, 8, 3.0), (4, 6, 6.0)]:
        Y = _random_datasets(seed, 4, n, inter)
        d = power.decide(measure_tests(Y, [(0, 1), (0, 2), (1, 2)]))
        seen |= set(d.anova["strategy:task"].tolist())
    assert seen == {True, False}


def test_holm_equals_pingouin_with_ties_and_clipping():
    import pingouin as pg

    p = np.array([[0.01, 0.04, 0.03], [0.5, 0.5, 0.01], [0.9, 0.2, 0.6], [0.02, 0.02, 0.02]])
    for row, got in zip(p, holm(p), strict=True):
        assert got == pytest.approx(pg.multicomp(row, method="holm")[1])


def test_identical_columns_give_p_one_as_analyze():
    Y = _random_datasets(7, 2, 6, 0.0)
    Y[..., 2] = Y[..., 1]  # share == deform in every cell
    vt = measure_tests(Y, [(0, 1), (0, 2), (1, 2)])
    assert np.all(vt.p_within[..., 2] == 1.0) and np.all(vt.p_marginal[..., 2] == 1.0)
    ref = stats.analyze_measure(_tidy(Y[0]), "cost", "strategy", "task", "participant",
                                factor_levels=STRATEGIES, by_levels=TASKS)
    row = next(r for r in _records(ref.posthoc) if (r["A"], r["B"]) == ("share", "deform"))
    assert row["p"] == 1.0


def _cs_design(means, sd=1.0, r=0.5):
    cov = np.full((9, 9), r * sd**2)
    np.fill_diagonal(cov, sd**2)
    return power.Normal(STRATEGIES, TASKS, {"y": np.asarray(means, float)}, {"y": cov})


def _exact_f_power(means, sd, r, n, effect, alpha=0.05):
    """Noncentral F under compound symmetry: λ = N ‖C μ‖² / (σ² (1 − ρ))."""
    from analysis.power.anova import contrasts

    cs, ct = contrasts(3), contrasts(3)
    C = {"strategy": np.kron(np.full((1, 3), 3 ** -0.5), cs),
         "task": np.kron(ct, np.full((1, 3), 3 ** -0.5)),
         "strategy:task": np.kron(ct, cs)}[effect]
    mu = np.asarray(means, float).ravel()
    lam = n * float(np.sum((C @ mu) ** 2)) / (sd**2 * (1 - r))
    d1, d2 = C.shape[0], (n - 1) * C.shape[0]
    return sps.ncf.sf(sps.f.isf(alpha, d1, d2), d1, d2, lam)


@pytest.mark.parametrize("n", [6, 12])
def test_anova_power_matches_the_noncentral_f(n):
    means = [[0.0, 0.3, 0.9], [0.0, 0.0, 0.2], [0.1, 0.4, 0.8]]
    sims = 4000
    res = power.power_analysis(_cs_design(means), [n], sims=sims, seed=3, correction="none")
    got = res["measures"]["y"]
    for effect in ("strategy", "task", "strategy:task"):
        exact = _exact_f_power(means, 1.0, 0.5, n, effect)
        se = np.sqrt(exact * (1 - exact) / sims)
        assert abs(got["anova"][effect][0] - exact) < 4 * se + 1e-3, effect
        assert got["anova_mcse"][effect][0] == pytest.approx(
            np.sqrt(got["anova"][effect][0] * (1 - got["anova"][effect][0]) / sims))


def test_ungated_simple_effect_and_t_test_match_the_exact_power():
    """Before the rule's gating: the one-way simple effect (noncentral F) and the uncorrected
    paired t-test (noncentral t) reject as often as theory says."""
    n, sims, sd, r = 10, 4000, 1.0, 0.5
    means = np.array([[0.0, 0.4, 0.8], [0.0, 0.0, 0.0], [0.0, 0.2, 0.1]])
    src = _cs_design(means, sd, r)
    Y = src.draw(np.random.default_rng(11), sims, n)["y"]
    vt = measure_tests(Y, [(0, 1), (0, 2), (1, 2)])
    mu = means[0]
    lam = n * np.sum((mu - mu.mean()) ** 2) / (sd**2 * (1 - r))
    exact = sps.ncf.sf(sps.f.isf(0.05, 2, 2 * (n - 1)), 2, 2 * (n - 1), lam)
    got = np.mean(vt.simple[0].p < 0.05)
    assert abs(got - exact) < 4 * np.sqrt(exact * (1 - exact) / sims)
    delta = (mu[2] - mu[0]) / np.sqrt(2 * sd**2 * (1 - r) / n)
    crit = sps.t.isf(0.025, n - 1)
    exact_t = sps.nct.sf(crit, n - 1, delta) + sps.nct.cdf(-crit, n - 1, delta)
    got_t = np.mean(vt.p_within[:, 0, 1] < 0.05)
    assert abs(got_t - exact_t) < 4 * np.sqrt(exact_t * (1 - exact_t) / sims)


def test_no_effect_rejects_at_alpha_and_gg_is_conservative_under_sphericity():
    """A null design: uncorrected, each ANOVA effect rejects at ≈ α; GG-corrected (sphericity
    holds here, so ε̂ < 1 only by chance) at most that."""
    se = 4 * np.sqrt(0.05 * 0.95 / 4000)
    none = power.power_analysis(_cs_design(np.zeros((3, 3))), [8], sims=4000, seed=5,
                                correction="none")["measures"]["y"]["anova"]
    gg = power.power_analysis(_cs_design(np.zeros((3, 3))), [8], sims=4000, seed=5,
                              correction="gg")["measures"]["y"]["anova"]
    for effect in none:
        assert abs(none[effect][0] - 0.05) < se, effect
        assert gg[effect][0] <= none[effect][0], effect
