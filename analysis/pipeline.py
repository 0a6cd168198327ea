"""The whole analysis of a loaded study: measures' statistics, questionnaire, Fig. 7's curves."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from analysis import metrics, paper_findings, stats
from analysis.load import MIN_PARTICIPANTS, StudyData

#: the measures analysed with the two-way RM-ANOVA (Fig. 8), in the paper's order
ANOVA_MEASURES = ("cost", "interaction_time", "smoothness")


def descriptives(trials: pd.DataFrame, strategies, tasks) -> pd.DataFrame:
    """Mean, SD, SEM (SD/√n) and n over participants: one row per measure × task × strategy,
    in the order of ``metrics.MEASURES``, ``tasks`` and ``strategies``."""
    cells = pd.MultiIndex.from_product([tasks, strategies], names=["task", "strategy"])
    g = trials.groupby(["task", "strategy"])[list(metrics.MEASURES)]
    agg = g.agg(["mean", "std", "count"]).reindex(cells)
    tables = []
    for m in metrics.MEASURES:
        d = agg[m].rename(columns={"std": "sd", "count": "n"})
        d["sem"] = d["sd"] / np.sqrt(d["n"])
        tables.append(d.reset_index().assign(measure=m))
    out = pd.concat(tables, ignore_index=True)
    return out[["measure", "task", "strategy", "mean", "sd", "sem", "n"]].astype({"n": int})


def scales_of(protocol) -> dict[str, list[str]]:
    """Questionnaire scale (topic) -> its item ids, in the protocol's order."""
    scales: dict[str, list[str]] = {}
    for it in protocol.questionnaire:
        scales.setdefault(it.topic or it.id, []).append(it.id)
    return scales


def is_timing_task(family, task) -> bool:
    """A task whose θ0 and θ* differ only in the family's rate parameter."""
    diff = np.flatnonzero(~np.isclose(task.theta0, task.theta_star))
    return family.rate_index is not None and diff.tolist() == [family.rate_index]


def trajectories(study: StudyData, n_points: int = 400) -> list[dict]:
    """Fig. 7's curves per task: the correct, the initial, and per strategy the learned
    trajectory ξ(θ_final, t) averaged over participants (pointwise, in time).

    Two joints are shown, the two that move most over all tasks (FE and RU on the wrist). A
    task whose correct trajectory moves both is drawn as a path in their plane over one period;
    otherwise (a timing task, a task moving one joint) the moving joint against time: over the
    trial after the ramp for a timing task, over two periods for the others.
    """
    fam, protocol = study.family, study.protocol
    n = fam.n_joints
    spread = np.zeros(n)
    for name in study.tasks:
        task = protocol.tasks[name]
        span = metrics.period(fam, task.theta_star)
        times = np.linspace(0.0, span if math.isfinite(span) else protocol.duration, 200)
        for theta in (task.theta_star, task.theta0):
            spread = np.maximum(spread, np.ptp(fam.sample(np.array(theta), times)[:, :n], axis=0))
    joints = tuple(sorted(np.argsort(-spread, kind="stable")[:2].tolist()))
    panels = []
    for name in study.tasks:
        task = protocol.tasks[name]
        periods = [metrics.period(fam, task.theta_star), metrics.period(fam, task.theta0)]
        periods = [p for p in periods if math.isfinite(p)]
        one = max(periods) if periods else protocol.duration
        probe = fam.sample(np.array(task.theta_star), np.linspace(0.0, one, 200))
        moving = [j for j in joints if np.ptp(probe[:, j]) > 1e-9]
        if is_timing_task(fam, task):
            kind, span = "time", protocol.duration - protocol.ramp
        elif len(moving) == len(joints) == 2:
            kind, span = "path", one
        else:
            kind, span = "time", 2 * one
        times = np.linspace(0.0, span, n_points if kind == "path" else 2 * n_points)
        learned = {}
        for s in study.strategies:
            rows = study.trials[(study.trials["task"] == name) & (study.trials["strategy"] == s)]
            curves = [fam.sample(np.array(th), times) for th in rows["theta_final"]]
            learned[s] = np.mean(curves, axis=0) if curves else None
        panels.append({"task": name, "kind": kind, "times": times, "joints": joints,
                       "moving": moving[0] if moving else joints[-1],
                       "correct": fam.sample(np.array(task.theta_star), times),
                       "initial": fam.sample(np.array(task.theta0), times),
                       "learned": learned})
    return panels


@dataclass(frozen=True)
class StudyResults:
    """Everything ``analyze`` finds, a superset of results.json (``report.results_json``)."""

    n_participants: int
    participants: list[str]
    excluded: list[dict]
    synthetic: bool
    strategies: list[str]
    tasks: list[str]
    #: ``descriptives``: measure, task, strategy, mean, sd, sem, n
    descriptives: pd.DataFrame
    #: per measure of ANOVA_MEASURES, its ``stats.analyze_measure``
    measures: dict[str, stats.MeasureAnalysis]
    n_questionnaire: int
    #: ``stats.questionnaire`` (None when not analysed: see the notes)
    questionnaire: stats.QuestionnaireAnalysis | None
    #: ``stats.item_table`` (None when the questionnaire is not analysed)
    items: pd.DataFrame | None
    notes: list[str]
    #: ``paper_findings.compare`` (``analyze(..., paper=True)``), else None
    paper: paper_findings.PaperComparison | None = None


def analyze(study: StudyData, paper: bool = False) -> StudyResults:
    """The study's statistics (Section 7.5): descriptives, each measure's RM-ANOVA and its
    follow-ups, and the questionnaire's (Table 1) when enough participants answered it;
    ``paper``: also the study next to the paper's findings (``paper_findings``)."""
    trials = study.trials
    measures = {m: stats.analyze_measure(trials, m, "strategy", "task", "participant",
                                         factor_levels=study.strategies,
                                         by_levels=study.tasks)
                for m in ANOVA_MEASURES}
    answers = study.answers
    n_q = int(answers["participant"].nunique()) if len(answers) else 0
    scales = scales_of(study.protocol)
    notes = list(study.notes)
    questionnaire = items = None
    if n_q >= MIN_PARTICIPANTS and scales:
        questionnaire = stats.questionnaire(answers, scales, study.strategies)
        items = stats.item_table(answers, study.strategies,
                                 [it.id for it in study.protocol.questionnaire])
    elif scales:
        notes.append(f"questionnaire not analysed: {n_q} participant(s) answered every item "
                     f"(at least {MIN_PARTICIPANTS} needed)")
    comparison = None
    if paper:
        why_not = paper_findings.applies(study.strategies, study.tasks)
        if why_not:
            notes.append(why_not)
        else:
            comparison = paper_findings.compare(measures)
    return StudyResults(
        n_participants=int(trials["participant"].nunique()),
        participants=study.participants,
        excluded=study.excluded,
        synthetic=study.synthetic,
        strategies=study.strategies,
        tasks=study.tasks,
        descriptives=descriptives(trials, study.strategies, study.tasks),
        measures=measures,
        n_questionnaire=n_q,
        questionnaire=questionnaire,
        items=items,
        notes=notes,
        paper=comparison,
    )
