"""A study next to the paper's (Section 7.5): its 18 pairwise findings and 3 interaction F values.

The findings are the paper's simple-effect comparisons of LQR+L against Share and against Deform
for the three objective measures (total cost, Eq. 2; interaction time; smoothness, SPARC) in
each task (Task 1 global, Task 2 local, Task 3 timing): 3 × 3 × 2 = 18. Each is either
"better" (LQR+L significantly better: lower cost, less interaction time, smoother, i.e. a
higher SPARC) or "n.s." (no significant difference; the paper's p in ``PAPER_FINDINGS``).

A study's finding is read from ``analysis.stats.analyze_measure``'s post hoc table (paired
t-tests within the task, Holm-corrected per task, as ``analyze`` reports them): "better" or
"worse" when p_Holm < .05 in that direction, else "n.s.". It is *reproduced* when it equals the
paper's; *reversed* when it is significant in the opposite direction of the paper's (LQR+L
significantly worse). Without a significant strategy × task interaction there are no
within-task tests: every finding of that measure is then "no simple effects" (not reproduced).

The interaction effects are the paper's F(4, 44) = 21.6 (cost), 17.3 (interaction time) and
8.33 (smoothness), all p < .001; one is reproduced when it is significant (GG-corrected
p < .05) and its F is within a factor of ``F_FACTOR`` of the paper's.

How surprising a miss is: F itself varies from sample to sample. ``InteractionF.chances``
gives, for a study of this one's size whose population effect were exactly the one the paper
observed, the probability that its F would be significant and that it would fall within the
factor: F is then non-central F(df1, df2) with λ = df1·(F_paper − 1) (the moment estimate
from the paper's 12 participants) scaled by N / 12, N = df2 / df1 + 1 participants. With 12,
all three F values fall within a factor of 2 together in only ~85 % of such studies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from scipy import stats as distributions

from analysis import stats

#: the paper's tasks, by the paper protocol's task names
PAPER_TASKS = {"global": "Task 1 (global)", "local": "Task 2 (local)",
               "timing": "Task 3 (timing)"}
#: +1 where a larger value is better (SPARC), −1 where a smaller one is
BETTER_SIGN = {"cost": -1, "interaction_time": -1, "smoothness": +1}
#: (measure, task, LQR+L vs) → (the paper's finding, its p as reported)
PAPER_FINDINGS: dict[tuple[str, str, str], tuple[str, str]] = {
    **{(m, task, other): ("better", "< .05")
       for m in BETTER_SIGN for task in ("global", "local") for other in ("share", "deform")},
    ("cost", "timing", "share"): ("n.s.", ".242"),
    ("cost", "timing", "deform"): ("better", "< .001"),
    ("interaction_time", "timing", "share"): ("n.s.", ".664"),
    ("interaction_time", "timing", "deform"): ("better", ".020"),
    ("smoothness", "timing", "share"): ("better", ".002"),
    ("smoothness", "timing", "deform"): ("n.s.", ".131"),
}
#: the interaction effects strategy × task, F(4, 44), all p < .001
PAPER_INTERACTION_F = {"cost": 21.6, "interaction_time": 17.3, "smoothness": 8.33}
PAPER_DF = (4, 44)  # F(4, 44): 12 participants
F_FACTOR = 2.0


@dataclass(frozen=True)
class Finding:
    measure: str
    task: str
    other: str  # the strategy LQR+L is compared with
    paper: str  # "better" | "n.s."
    paper_p: str
    observed: str  # "better" | "worse" | "n.s." | "no simple effects" | "missing"
    mean_lqrl: float
    mean_other: float
    p_holm: float

    @property
    def reproduced(self) -> bool:
        return self.observed == self.paper

    @property
    def reversed(self) -> bool:
        return self.observed == "worse"


@dataclass(frozen=True)
class InteractionF:
    measure: str
    paper_F: float
    F: float
    p_gg: float
    df1: float = PAPER_DF[0]
    df2: float = PAPER_DF[1]

    def chances(self) -> tuple[float, float]:
        """(P(significant), P(within ``F_FACTOR`` of the paper's F)) for a study of this one's
        size if its population effect were the paper's (see the module docstring); NaN when
        this study's degrees of freedom are undefined."""
        if not (self.df1 > 0 and self.df2 > 0):
            return math.nan, math.nan
        n = self.df2 / self.df1 + 1
        paper_n = PAPER_DF[1] / PAPER_DF[0] + 1
        lam = PAPER_DF[0] * (self.paper_F - 1) * n / paper_n
        f = distributions.ncf(self.df1, self.df2, lam)
        critical = distributions.f.ppf(1 - stats.ALPHA, self.df1, self.df2)
        return (float(f.sf(critical)),
                float(f.cdf(self.paper_F * F_FACTOR) - f.cdf(self.paper_F / F_FACTOR)))

    @property
    def significant(self) -> bool:
        return bool(self.p_gg < stats.ALPHA)  # NaN (undefined) is not significant

    @property
    def reproduced(self) -> bool:
        return self.significant and self.paper_F / F_FACTOR <= self.F <= self.paper_F * F_FACTOR


@dataclass(frozen=True)
class PaperComparison:
    findings: list[Finding]
    interactions: list[InteractionF]

    @property
    def reproduced(self) -> int:
        return sum(f.reproduced for f in self.findings)

    @property
    def reversed(self) -> int:
        return sum(f.reversed for f in self.findings)

    def to_json(self) -> dict:
        return {
            "findings": [{"measure": f.measure, "task": f.task, "comparison": f"lqrl vs {f.other}",
                          "paper": f.paper, "paper_p": f.paper_p, "observed": f.observed,
                          "mean_lqrl": f.mean_lqrl, "mean_other": f.mean_other,
                          "p_holm": f.p_holm, "reproduced": f.reproduced,
                          "reversed": f.reversed} for f in self.findings],
            "interactions": [{"measure": i.measure, "paper_F": i.paper_F, "F": i.F,
                              "p_gg": i.p_gg, "significant": i.significant,
                              "reproduced": i.reproduced,
                              **dict(zip(("chance_significant", "chance_within_factor"),
                                         i.chances(), strict=True))}
                             for i in self.interactions],
            "reproduced": self.reproduced, "reversed": self.reversed,
            "of": len(self.findings),
            "interactions_reproduced": sum(i.reproduced for i in self.interactions),
        }


def _observe(analysis: stats.MeasureAnalysis, measure: str, task: str, other: str):
    """(observed, mean LQR+L, mean other, p_Holm) of one finding in one measure's analysis."""
    nan = float("nan")
    if not analysis.interaction:
        return "no simple effects", nan, nan, nan
    ph = analysis.posthoc
    row = ph[(ph["task"] == task) & (ph["A"] == stats.FOCUS) & (ph["B"] == other)]
    if row.empty:
        return "missing", nan, nan, nan
    r = row.iloc[0]
    a, b, p = float(r["mean_A"]), float(r["mean_B"]), float(r["p_holm"])
    if not bool(r["significant"]):
        return "n.s.", a, b, p
    return ("better" if BETTER_SIGN[measure] * (a - b) > 0 else "worse"), a, b, p


def compare(measures: dict[str, stats.MeasureAnalysis]) -> PaperComparison:
    """The paper comparison of a study's measure analyses (``pipeline.StudyResults.measures``):
    every finding of ``PAPER_FINDINGS`` and every interaction of ``PAPER_INTERACTION_F``."""
    findings = []
    for (measure, task, other), (paper, paper_p) in PAPER_FINDINGS.items():
        observed, a, b, p = _observe(measures[measure], measure, task, other)
        findings.append(Finding(measure, task, other, paper, paper_p, observed, a, b, p))
    interactions = []
    for measure, paper_F in PAPER_INTERACTION_F.items():
        anova = measures[measure].anova
        row = anova[anova["effect"] == "strategy:task"].iloc[0]
        interactions.append(InteractionF(measure, paper_F, float(row["F"]), float(row["p_gg"]),
                                         float(row["df1"]), float(row["df2"])))
    return PaperComparison(findings, interactions)


def applies(strategies, tasks) -> str | None:
    """Why the comparison cannot be made for a study with these strategies and tasks, or None."""
    missing = sorted({"share", "deform", stats.FOCUS} - set(strategies)) + sorted(
        set(PAPER_TASKS) - set(tasks))
    if missing:
        return ("the paper comparison needs the paper's strategies (lqrl, share, deform) and "
                f"tasks (global, local, timing); this study lacks {', '.join(missing)}")
    return None
