"""The study's statistics (Section 7.5): repeated-measures ANOVAs, simple effects, post hoc tests,
and the questionnaire's reliability and scales.

pingouin does the computing (>= 0.7.0: earlier versions give the interaction's
Greenhouse-Geisser epsilon wrongly when both factors have more than two levels, our 3 × 3 case).
As pingouin's own functions: a tidy DataFrame in (one row per participant × condition), a
DataFrame out (one row per effect or comparison; NaN where a number is undefined). Dicts are made
only where results.json is written (``analysis.report``).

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
import warnings
from dataclasses import dataclass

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


#: the columns of an ANOVA table: one row per effect
ANOVA_COLUMNS = ("effect", "F", "df1", "df2", "p", "p_gg", "eps", "df1_gg", "df2_gg",
                 "mauchly_W", "mauchly_p", "effect_size", "np2")
#: a paired comparison whose differences have no variance (``paired_tests``'s note)
IDENTICAL_DIFFERENCES = ("identical differences: all {n} {subject}s differ by {diff:+.3g}, so "
                         "the differences have no variance and there is no t-test")
#: the columns of a table of paired t-tests: one row per pair
PAIRED_COLUMNS = ("A", "B", "mean_A", "mean_B", "T", "dof", "p", "effect_size", "p_holm",
                  "significant", "note")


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


def _anova_table(res: pd.DataFrame, effects: list[str]) -> pd.DataFrame:
    """pingouin's rm_anova table in ANOVA_COLUMNS.

    A one-degree-of-freedom effect needs no sphericity correction: its ε is 1, its p_gg its p,
    and Mauchly's test does not apply (NaN). Partial η² = F·df1 / (F·df1 + df2).
    """
    # pingouin leaves out the columns it cannot compute (e.g. no variance at all): NaN here
    F, df1, df2, p, p_gg, eps, W, p_spher, ng2 = res.reindex(columns=[
        "F", "ddof1", "ddof2", "p_unc", "p_GG_corr", "eps", "W_spher", "p_spher", "ng2",
    ]).to_numpy(dtype=float).T
    one = df1 == 1
    eps = np.where(one & np.isnan(eps), 1.0, eps)
    with np.errstate(invalid="ignore"):  # F = inf (no error variance): η²_p undefined
        np2 = np.where(np.isfinite(F), F * df1 / (F * df1 + df2), np.nan)
    return pd.DataFrame({
        "effect": effects, "F": F, "df1": df1, "df2": df2, "p": p,
        "p_gg": np.where(one & np.isnan(p_gg), p, p_gg), "eps": eps,
        "df1_gg": df1 * eps, "df2_gg": df2 * eps,
        "mauchly_W": np.where(df1 > 1, W, np.nan), "mauchly_p": np.where(df1 > 1, p_spher, np.nan),
        "effect_size": ng2,  # generalised eta squared
        "np2": np2,
    })


def rm_anova_two_way(
    df: pd.DataFrame, dv: str, within=("strategy", "task"), subject: str = "participant"
) -> pd.DataFrame:
    """Two-way repeated-measures ANOVA with Mauchly's test and Greenhouse-Geisser correction.

    One row per effect ("strategy", "task", "strategy:task") in ANOVA_COLUMNS: F, df1, df2, p
    (uncorrected), p_gg, eps (GG ε; 1 for a two-level factor), df1_gg = ε·df1 and
    df2_gg = ε·df2, mauchly_W/mauchly_p, effect_size (η²_G) and np2 (partial η²).

    Example (pingouin's ``rm_anova2`` data, docs/design.md §4):

    >>> r = rm_anova_two_way(pg.read_dataset("rm_anova2"), "Performance", ("Time", "Metric"),
    ...                      "Subject").set_index("effect")
    >>> r.loc["Time:Metric", ["F", "df1", "df2", "eps", "p_gg"]].round(5).tolist()
    [12.63227, 2.0, 18.0, 0.72717, 0.00171]
    """
    a, b = within
    _check_complete(df, dv, [a, b], subject)
    res = _rm_anova(df, dv, [a, b], subject)
    names = {a: a, b: b, f"{a} * {b}": f"{a}:{b}"}
    return _anova_table(res, [names[s] for s in res["Source"]])


def rm_anova_one_way(
    df: pd.DataFrame, dv: str, within: str = "strategy", subject: str = "participant"
) -> pd.DataFrame:
    """One-way repeated-measures ANOVA (Mauchly, GG correction, η²_G): one row as above."""
    _check_complete(df, dv, [within], subject)
    res = _rm_anova(df, dv, within, subject)
    return _anova_table(res.iloc[:1], [within])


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
) -> pd.DataFrame:
    """Paired t-tests of ``dv`` between levels of ``within`` for ``pairs``, Holm-corrected.

    ``df`` has one row per subject × level. One row per pair in PAIRED_COLUMNS: A, B, mean_A,
    mean_B, T, dof, p, effect_size (Cohen's d_av), p_holm, significant (p_holm < .05) and note
    ("" unless a test could not be made). Two identical columns have no difference to test: T is
    NaN, p 1 and d_av 0. When every subject's difference is the same non-zero amount (e.g. the
    same answers from everyone) the differences have no variance and t would be infinite: T, p
    and p_holm are NaN (no test; the pair does not count as significant), d_av is given where
    the columns vary, and the note says so (``IDENTICAL_DIFFERENCES``).
    """
    wide = df.pivot(index=subject, columns=within, values=dv)
    if pairs is None:
        pairs = comparison_pairs(wide.columns)
    n = len(pairs)
    mean_a, mean_b, T, p, d = (np.full(n, np.nan) for _ in range(5))
    dof = np.full(n, float(len(wide) - 1))
    notes = [""] * n
    for k, (a, b) in enumerate(pairs):
        x, y = wide[a].to_numpy(float), wide[b].to_numpy(float)
        mean_a[k], mean_b[k] = x.mean(), y.mean()
        diff = x - y
        if np.allclose(diff, 0.0):
            p[k], d[k] = 1.0, 0.0
            continue
        if np.ptp(diff) <= 1e-12 * np.abs(diff).max():
            notes[k] = IDENTICAL_DIFFERENCES.format(n=len(diff), subject=subject,
                                                    diff=float(diff.mean()))
            if x.var() + y.var() > 0:
                with _quiet():
                    d[k] = pg.compute_effsize(x, y, paired=True, eftype="cohen")
            continue
        with _quiet():
            t = pg.ttest(x, y, paired=True).iloc[0]
        T[k], dof[k], p[k], d[k] = t["T"], t["dof"], t["p_val"], t["cohen_d"]
    p_holm = pg.multicomp(p, method="holm")[1] if n else p
    return pd.DataFrame({"A": [a for a, _ in pairs], "B": [b for _, b in pairs],
                         "mean_A": mean_a, "mean_B": mean_b, "T": T, "dof": dof, "p": p,
                         "effect_size": d, "p_holm": p_holm, "significant": p_holm < ALPHA,
                         "note": notes})


@dataclass(frozen=True)
class MeasureAnalysis:
    """Section 7.5's analysis of one measure, in the order it is done (see ``analyze_measure``).

    ``simple_effects`` and ``posthoc`` lead with the ``by`` column (the task; "all" on a
    posthoc row that compares marginal means); ``simple_effects`` is empty without an
    interaction.
    """

    anova: pd.DataFrame
    interaction: bool
    simple_effects: pd.DataFrame
    posthoc: pd.DataFrame


def analyze_measure(
    df: pd.DataFrame,
    dv: str,
    factor: str = "strategy",
    by: str = "task",
    subject: str = "participant",
    factor_levels=None,
    by_levels=None,
) -> MeasureAnalysis:
    """The paper's analysis of one objective measure (Section 7.5).

    1. A two-way RM-ANOVA (factor × by).
    2. If the interaction is significant (GG-corrected p < .05): simple main effects of
       ``factor`` within each level of ``by`` (one-way RM-ANOVAs, see
       ``SIMPLE_EFFECTS_METHOD``) and paired t-tests within each level, Holm-corrected per level.
    3. Otherwise: paired t-tests on the ``factor`` marginal means (averaged over ``by``).
    """
    factor_levels = list(factor_levels or pd.unique(df[factor]))
    by_levels = list(by_levels or pd.unique(df[by]))
    anova = rm_anova_two_way(df, dv, (factor, by), subject)
    p_inter = anova.loc[anova["effect"] == f"{factor}:{by}", "p_gg"].iloc[0]
    interaction = bool(p_inter < ALPHA)  # NaN (undefined) is not significant
    pairs = comparison_pairs(factor_levels)
    simple, posthoc = [], []
    if interaction:
        for level in by_levels:
            sub = df[df[by] == level]
            simple.append(rm_anova_one_way(sub, dv, factor, subject))
            posthoc.append(paired_tests(sub, dv, factor, subject, pairs))
        simple_levels = by_levels
    else:
        marginal = df.groupby([subject, factor], as_index=False, observed=True)[dv].mean()
        posthoc.append(paired_tests(marginal, dv, factor, subject, pairs))
        simple_levels = []
    return MeasureAnalysis(
        anova=anova,
        interaction=interaction,
        simple_effects=_lead(simple, by, simple_levels, ANOVA_COLUMNS),
        posthoc=_lead(posthoc, by, by_levels if interaction else ["all"], PAIRED_COLUMNS),
    )


def _lead(tables: list[pd.DataFrame], by: str, levels: list, columns) -> pd.DataFrame:
    """The tables stacked, each led by a column ``by`` holding its level."""
    if not tables:
        return pd.DataFrame(columns=[by, *columns])
    return pd.concat([t.assign(**{by: lv}) for t, lv in zip(tables, levels, strict=True)],
                     ignore_index=True)[[by, *columns]]


def reverse_code(values, reverse, low=1, high=7):
    """Reverse-code the reverse-worded items of a Likert scale: x -> (low + high) − x (8 − x).

    ``low``/``high`` may be per-answer arrays (items with different ranges).
    """
    values = np.asarray(values, dtype=float)
    flip = np.asarray(low, dtype=float) + np.asarray(high, dtype=float) - values
    return np.where(np.asarray(reverse, dtype=bool), flip, values)


def cronbach_alpha(wide: pd.DataFrame, ci: float = 0.95) -> tuple[float, tuple[float, float]]:
    """Cronbach's α of the items (columns) over the responses (rows), with its CI (pingouin).

    α = k/(k − 1) · (1 − Σ_i var(item_i) / var(Σ_i item_i)); NaN (and a NaN interval) with
    fewer than 2 items or 3 responses, or when the total score does not vary.
    """
    if wide.shape[1] < 2 or wide.shape[0] < 3 or not wide.sum(axis=1).var(ddof=1) > 0:
        return np.nan, (np.nan, np.nan)
    with _quiet():
        alpha, bounds = pg.cronbach_alpha(data=wide, ci=ci)
    return float(alpha), (float(bounds[0]), float(bounds[1]))


@dataclass(frozen=True)
class QuestionnaireAnalysis:
    """Table 1's analysis (see ``questionnaire``), one table per step, each led by the scale.

    reliability: scale, alpha, alpha_lo, alpha_hi (95% CI); scores: scale, participant,
    strategy, score; anova: scale + ANOVA_COLUMNS; posthoc: scale + PAIRED_COLUMNS.
    """

    reliability: pd.DataFrame
    scores: pd.DataFrame
    anova: pd.DataFrame
    posthoc: pd.DataFrame

    @property
    def scales(self) -> list[str]:
        return self.reliability["scale"].tolist()


def questionnaire(
    answers: pd.DataFrame,
    scales: dict[str, list[str]],
    strategies=None,
    subject: str = "participant",
) -> QuestionnaireAnalysis:
    """Table 1's analysis: reliability, scale scores, one-way RM-ANOVA and post hoc per scale.

    ``answers`` has subject, strategy, item, reverse, value (1..7; optional columns low, high for
    other item ranges). ``scales`` maps each scale to its item ids. Per scale:
    1. the reverse-worded items are reverse-coded (8 − x, i.e. low + high − x);
    2. Cronbach's α (95% CI) over all participant × strategy responses of the scale's items;
    3. the scale score: the mean of its (reverse-coded) items;
    4. a one-way RM-ANOVA of the score by strategy;
    5. paired t-tests of LQR+L against each other strategy, Holm-corrected within the scale.
    """
    a = answers.copy()
    low = a["low"] if "low" in a else 1
    high = a["high"] if "high" in a else 7
    a["coded"] = reverse_code(a["value"], a["reverse"], low, high)
    strategies = list(strategies or pd.unique(a["strategy"]))
    pairs = [(FOCUS, s) for s in strategies if s != FOCUS] if FOCUS in strategies else None
    reliability, scores, anova, posthoc = [], [], [], []
    for scale, items in scales.items():
        sub = a[a["item"].isin(items)]
        wide = sub.pivot_table(index=[subject, "strategy"], columns="item", values="coded",
                               aggfunc="first")[list(items)]
        alpha, (lo, hi) = cronbach_alpha(wide)
        reliability.append({"scale": scale, "alpha": alpha, "alpha_lo": lo, "alpha_hi": hi})
        score = wide.mean(axis=1).rename("score").reset_index()
        scores.append(score.assign(scale=scale)[["scale", subject, "strategy", "score"]])
        anova.append(rm_anova_one_way(score, "score", "strategy", subject))
        posthoc.append(paired_tests(score, "score", "strategy", subject, pairs))
    names = list(scales)
    return QuestionnaireAnalysis(
        reliability=pd.DataFrame(reliability, columns=["scale", "alpha", "alpha_lo", "alpha_hi"]),
        scores=pd.concat(scores, ignore_index=True),
        anova=_lead(anova, "scale", names, ANOVA_COLUMNS),
        posthoc=_lead(posthoc, "scale", names, PAIRED_COLUMNS),
    )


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
