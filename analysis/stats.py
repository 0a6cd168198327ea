"""The study's statistics (Section 7.5): repeated-measures ANOVAs, simple effects, post hoc tests,
and the questionnaire's reliability and scales.

pingouin does the computing (>= 0.7.0: earlier versions give the interaction's
Greenhouse-Geisser epsilon wrongly when both factors have more than two levels, our 3 × 3 case).
Inputs are tidy DataFrames (one row per participant × condition); outputs are plain dicts and
lists, ready for results.json.

Decisions, stated once (the report's methods paragraph repeats them):
- significance level α = .05; an effect counts as significant by its Greenhouse-Geisser
  corrected p (``p_gg``), whatever Mauchly's test says;
- effect size: generalised eta squared (η²_G) for ANOVAs, Cohen's d_av (pingouin, paired) for
  t-tests; partial η² is given beside η²_G;
- simple main effects of strategy: a separate one-way repeated-measures ANOVA of strategy within
  each task (its own error term, GG-corrected), not a joint test on the full model's error term;
- pairwise comparisons: paired t-tests, Holm-corrected within each task (or over the strategy
  marginal means when the interaction is not significant).
"""

from __future__ import annotations

import contextlib
import itertools
import math
import warnings

import numpy as np
import pandas as pd
import pingouin as pg

ALPHA = 0.05
FOCUS = "lqrl"  # the proposed method: listed first in every pairwise comparison

SIMPLE_EFFECTS_METHOD = (
    "separate one-way repeated-measures ANOVAs of strategy within each task "
    "(each with its own error term and Greenhouse-Geisser correction)"
)


def _require_pingouin() -> None:
    version = tuple(int(p) for p in pg.__version__.split(".")[:2] if p.isdigit())
    if version < (0, 7):
        raise ImportError(
            f"pingouin {pg.__version__} computes the 3x3 interaction's Greenhouse-Geisser "
            "epsilon wrongly; install pingouin>=0.7.0"
        )


_require_pingouin()


@contextlib.contextmanager
def _quiet():
    """Silence pingouin's own deprecation chatter (pandas 3) so the terminal summary stays clean."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", module=r"pingouin(\.|$)")
        warnings.filterwarnings("ignore", category=FutureWarning)
        warnings.filterwarnings("ignore", category=DeprecationWarning)
        yield


def _num(x) -> float | None:
    """A JSON-safe float: NaN/inf -> None."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _check_complete(df: pd.DataFrame, dv: str, within: list[str], subject: str) -> None:
    if df[dv].isna().any():
        raise ValueError(f"{dv}: missing values; exclude those participants first")
    counts = df.groupby([subject, *within], observed=True).size()
    n_cells = int(np.prod([df[w].nunique() for w in within]))
    per_subject = counts.groupby(level=0).size()
    if (counts != 1).any() or (per_subject != n_cells).any():
        raise ValueError(
            f"{dv}: every {subject} needs exactly one value per {' x '.join(within)} cell"
        )


def _row(effect: str, r: pd.Series) -> dict:
    # pingouin drops the columns it cannot compute (e.g. no variance at all): they become None
    F, df1, df2 = (float(r.get(k, np.nan)) for k in ("F", "ddof1", "ddof2"))
    eps = float(r.get("eps", np.nan))
    eps = 1.0 if math.isnan(eps) and df1 == 1 else eps
    p = float(r.get("p_unc", np.nan))
    p_gg = float(r.get("p_GG_corr", np.nan))
    p_gg = p if math.isnan(p_gg) and df1 == 1 else p_gg
    # Mauchly's test does not apply to a one-degree-of-freedom effect (sphericity holds)
    w = r.get("W_spher", np.nan) if df1 > 1 else np.nan
    p_spher = r.get("p_spher", np.nan) if df1 > 1 else np.nan
    return {
        "effect": effect,
        "F": _num(F),
        "df1": _num(df1),
        "df2": _num(df2),
        "p": _num(p),
        "p_gg": _num(p_gg),
        "eps": _num(eps),
        "df1_gg": _num(df1 * eps),
        "df2_gg": _num(df2 * eps),
        "mauchly_W": _num(w),
        "mauchly_p": _num(p_spher),
        "effect_size": _num(r.get("ng2", np.nan)),  # generalised eta squared
        "np2": _num(F * df1 / (F * df1 + df2)) if math.isfinite(F) else None,
    }


def rm_anova_two_way(
    df: pd.DataFrame, dv: str, within=("strategy", "task"), subject: str = "participant"
) -> list[dict]:
    """Two-way repeated-measures ANOVA with Mauchly's test and Greenhouse-Geisser correction.

    One dict per effect ("strategy", "task", "strategy:task"): F, df1, df2, p (uncorrected),
    p_gg, eps (GG epsilon; 1 for a two-level factor), df1_gg/df2_gg, mauchly_W/mauchly_p,
    effect_size (η²_G) and np2 (partial η²).
    """
    a, b = within
    _check_complete(df, dv, [a, b], subject)
    res = _rm_anova(df, dv, [a, b], subject)
    names = {a: a, b: b, f"{a} * {b}": f"{a}:{b}"}
    return [_row(names[r["Source"]], r) for _, r in res.iterrows()]


def rm_anova_one_way(
    df: pd.DataFrame, dv: str, within: str = "strategy", subject: str = "participant"
) -> dict:
    """One-way repeated-measures ANOVA (Mauchly, GG correction, η²_G): one dict as above."""
    _check_complete(df, dv, [within], subject)
    res = _rm_anova(df, dv, within, subject)
    return _row(within, res.iloc[0])


def _rm_anova(df: pd.DataFrame, dv: str, within, subject: str) -> pd.DataFrame:
    """pingouin's rm_anova with Mauchly's test and the GG correction (needs >= 3 subjects:
    with 2, Mauchly's test divides by zero)."""
    if df[subject].nunique() < 3:
        raise ValueError("a repeated-measures ANOVA with sphericity test needs >= 3 participants")
    with _quiet():
        return pg.rm_anova(data=df, dv=dv, within=within, subject=subject, correction=True,
                           effsize="ng2")


def comparison_pairs(levels, focus: str = FOCUS) -> list[tuple[str, str]]:
    """All pairs of levels, the focus level first in its pairs and its pairs listed first."""
    levels = list(levels)
    pairs = [(focus, other) for other in levels if other != focus] if focus in levels else []
    rest = [lv for lv in levels if lv != focus]
    return pairs + list(itertools.combinations(rest, 2))


def paired_tests(
    df: pd.DataFrame,
    dv: str,
    within: str = "strategy",
    subject: str = "participant",
    pairs: list[tuple[str, str]] | None = None,
) -> list[dict]:
    """Paired t-tests of ``dv`` between levels of ``within`` for ``pairs``, Holm-corrected.

    ``df`` has one row per subject × level. Each dict: A, B, mean_A, mean_B, T, dof, p,
    p_holm, effect_size (Cohen's d_av), significant (p_holm < .05).
    """
    wide = df.pivot(index=subject, columns=within, values=dv)
    if pairs is None:
        pairs = comparison_pairs(wide.columns)
    out = []
    for a, b in pairs:
        x, y = wide[a].to_numpy(float), wide[b].to_numpy(float)
        if np.allclose(x - y, 0.0):  # identical columns: no difference, t undefined
            out.append({"A": a, "B": b, "mean_A": _num(x.mean()), "mean_B": _num(y.mean()),
                        "T": None, "dof": _num(len(x) - 1), "p": 1.0, "effect_size": 0.0})
            continue
        with _quiet():
            t = pg.ttest(x, y, paired=True).iloc[0]
        out.append({"A": a, "B": b, "mean_A": _num(x.mean()), "mean_B": _num(y.mean()),
                    "T": _num(t["T"]), "dof": _num(t["dof"]), "p": _num(t["p_val"]),
                    "effect_size": _num(t["cohen_d"])})
    if out:
        _, p_holm = pg.multicomp([r["p"] for r in out], method="holm")
        for r, ph in zip(out, p_holm, strict=True):
            r["p_holm"] = _num(ph)
            r["significant"] = bool(ph < ALPHA)
    return out


def analyze_measure(
    df: pd.DataFrame,
    dv: str,
    factor: str = "strategy",
    by: str = "task",
    subject: str = "participant",
    factor_levels=None,
    by_levels=None,
) -> dict:
    """The paper's analysis of one objective measure (Section 7.5).

    A two-way RM-ANOVA (factor × by). If the interaction is significant (GG-corrected p < .05):
    simple main effects of ``factor`` within each level of ``by`` (one-way RM-ANOVAs, see
    ``SIMPLE_EFFECTS_METHOD``) and paired t-tests within each level, Holm-corrected per level.
    Otherwise: paired t-tests on the ``factor`` marginal means (averaged over ``by``).
    Returns {"anova": [...], "simple_effects": [...], "posthoc": [...], "interaction": bool}.
    """
    factor_levels = list(factor_levels or pd.unique(df[factor]))
    by_levels = list(by_levels or pd.unique(df[by]))
    anova = rm_anova_two_way(df, dv, (factor, by), subject)
    inter = next(r for r in anova if r["effect"] == f"{factor}:{by}")
    interaction = inter["p_gg"] is not None and inter["p_gg"] < ALPHA
    pairs = comparison_pairs(factor_levels)
    simple, posthoc = [], []
    if interaction:
        for level in by_levels:
            sub = df[df[by] == level]
            se = rm_anova_one_way(sub, dv, factor, subject)
            se.pop("effect")
            simple.append({by: level, "effect": factor, **se})
            for r in paired_tests(sub, dv, factor, subject, pairs):
                posthoc.append({by: level, **r})
    else:
        marginal = df.groupby([subject, factor], as_index=False, observed=True)[dv].mean()
        for r in paired_tests(marginal, dv, factor, subject, pairs):
            posthoc.append({by: "all", **r})
    return {"anova": anova, "simple_effects": simple, "posthoc": posthoc,
            "interaction": interaction}


def reverse_code(values, reverse, low=1, high=7):
    """Reverse-code the reverse-worded items of a Likert scale: x -> (low + high) − x (8 − x).

    ``low``/``high`` may be per-answer arrays (items with different ranges).
    """
    values = np.asarray(values, dtype=float)
    flip = np.asarray(low, dtype=float) + np.asarray(high, dtype=float) - values
    return np.where(np.asarray(reverse, dtype=bool), flip, values)


def cronbach_alpha(wide: pd.DataFrame, ci: float = 0.95) -> tuple[float | None, list]:
    """Cronbach's α of the items (columns) over the responses (rows), with its CI (pingouin)."""
    if wide.shape[1] < 2 or wide.shape[0] < 3:
        return None, [None, None]
    if not wide.sum(axis=1).var(ddof=1) > 0:
        return None, [None, None]  # the total score does not vary: α is undefined
    with _quiet():
        alpha, bounds = pg.cronbach_alpha(data=wide, ci=ci)
    return _num(alpha), [_num(bounds[0]), _num(bounds[1])]


def questionnaire(
    answers: pd.DataFrame,
    scales: dict[str, list[str]],
    strategies=None,
    subject: str = "participant",
) -> dict:
    """Table 1's analysis: reliability, scale scores, one-way RM-ANOVA and post hoc per scale.

    ``answers`` has subject, strategy, item, reverse, value (1..7; optional columns low, high for
    other item ranges). ``scales`` maps each scale to its item ids. The reverse-worded items are
    reverse-coded (8 − x, i.e. low + high − x); Cronbach's α (95% CI) is
    computed over all participant × strategy responses of the scale's items; the scale score is
    the mean of its (reverse-coded) items; a one-way RM-ANOVA of the score by strategy follows,
    with paired t-tests of LQR+L against each other strategy, Holm-corrected within the scale.
    """
    a = answers.copy()
    low = a["low"] if "low" in a else 1
    high = a["high"] if "high" in a else 7
    a["coded"] = reverse_code(a["value"], a["reverse"], low, high)
    strategies = list(strategies or pd.unique(a["strategy"]))
    out = {}
    for scale, items in scales.items():
        sub = a[a["item"].isin(items)]
        wide = sub.pivot_table(index=[subject, "strategy"], columns="item", values="coded",
                               aggfunc="first")[list(items)]
        alpha, alpha_ci = cronbach_alpha(wide)
        scores = wide.mean(axis=1).rename("score").reset_index()
        anova = rm_anova_one_way(scores, "score", "strategy", subject)
        pairs = [(FOCUS, s) for s in strategies if s != FOCUS] if FOCUS in strategies else None
        out[scale] = {
            "alpha": alpha,
            "alpha_ci": alpha_ci,
            "items": list(items),
            "anova": anova,
            "posthoc": paired_tests(scores, "score", "strategy", subject, pairs),
            "means": {s: _num(scores.loc[scores["strategy"] == s, "score"].mean())
                      for s in strategies},
        }
    return out


def item_table(answers: pd.DataFrame, strategies, items) -> pd.DataFrame:
    """Mean and SD of each item's raw answers per strategy (Table 1: higher = agreement)."""
    g = answers.groupby(["item", "strategy"])["value"].agg(["mean", "std"])
    rows = []
    for item in items:
        row = {"item": item}
        for s in strategies:
            m, sd = (g.loc[(item, s)] if (item, s) in g.index else (np.nan, np.nan))
            row[f"{s}_mean"], row[f"{s}_sd"] = float(m), float(sd)
        rows.append(row)
    return pd.DataFrame(rows)
