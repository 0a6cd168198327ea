"""The paper's figures and table from the analysis results: Fig. 7, Fig. 8, Table 1.

Drawn with matplotlib as ``analysis.plotting`` sets it up (Agg, no display needed); every
figure is saved as PNG and SVG (``render``).
"""

from __future__ import annotations

import math
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.transforms import offset_copy

from analysis import labels, stats
from analysis.load import fork_workers
from analysis.pipeline import ANOVA_MEASURES, StudyResults, scales_of
from analysis.plotting import plt, render
from analysis.stats import MeasureAnalysis


def _margins(fig: Figure) -> None:
    # fixed margins: a layout engine would cost a full extra draw per saved format
    fig.subplots_adjust(left=0.07, right=0.99, bottom=0.13, top=0.85, wspace=0.32)


def _bracket(ax, x1, x2, y, h, text, down=False):
    ax.plot([x1, x1, x2, x2], [y, y + h, y + h, y], color="black", lw=0.8)
    ax.text((x1 + x2) / 2, y + h, text, ha="center", va="top" if down else "bottom",
            fontsize=10)


#: Fig. 8's header, in points: the figure's title and legend on one row, above the panels'
#: titles; each line of a panel's subtitle (its over-all-tasks comparisons) adds one more line
FIG8_HEADER_PT, FIG8_TITLE_PT, FIG8_LINE_PT = 20.0, 20.0, 9.5


def _marginal_lines(posthoc: pd.DataFrame) -> list[str]:
    """A panel's subtitle: the pairs that differ over all tasks (no interaction), one a line."""
    pairs = posthoc.loc[posthoc["significant"] & (posthoc["task"] == "all"), ["A", "B"]]
    lines = [f"{labels.strategy(a)} vs {labels.strategy(b)}*"
             for a, b in pairs.itertuples(index=False, name=None)]
    return [f"(all tasks) {lines[0]}", *lines[1:]] if lines else []


def fig8(descriptives: pd.DataFrame, measures: dict[str, MeasureAnalysis], strategies: list[str],
         tasks: list[str], synthetic: bool = False) -> Figure:
    """Fig. 8: mean ± SEM per strategy × task for each measure (``pipeline.descriptives``),
    asterisks on the pairs that differ (the measures' post hoc tests: Holm-corrected p < .05
    within the task; over all tasks when there is no interaction, named under the panel's
    title). The header has room for the longest subtitle: title, subtitles and legend never
    overlap."""
    subtitles = {m: _marginal_lines(measures[m].posthoc) for m in ANOVA_MEASURES}
    n_lines = max(len(lines) for lines in subtitles.values())
    base_height = 3.4
    height = base_height + n_lines * FIG8_LINE_PT / 72.0
    fig, axes = plt.subplots(1, len(ANOVA_MEASURES), figsize=(3.6 * len(ANOVA_MEASURES), height))
    header = FIG8_HEADER_PT + FIG8_TITLE_PT + n_lines * FIG8_LINE_PT
    fig.subplots_adjust(left=0.07, right=0.99, bottom=0.13 * base_height / height,
                        top=1.0 - header / (72.0 * height), wspace=0.32)
    width = 0.8 / len(strategies)
    # (measure, task, strategy) -> mean, sem: plain lookups while drawing
    cells = descriptives.set_index(["measure", "task", "strategy"])[["mean", "sem"]]
    cell = dict(zip(cells.index, cells.itertuples(index=False, name=None), strict=True))
    for ax, m in zip(np.atleast_1d(axes), ANOVA_MEASURES, strict=True):
        offsets = {s: (k - (len(strategies) - 1) / 2) * width for k, s in enumerate(strategies)}
        tops = {}
        for k, s in enumerate(strategies):
            means, sems = np.array([cell[(m, t, s)] for t in tasks]).T
            xs = np.arange(len(tasks)) + offsets[s]
            ax.bar(xs, means, width * 0.95, yerr=sems, capsize=2, label=labels.strategy(s),
                   color=labels.color(s, k), error_kw={"lw": 0.8})
            for t, x, mu, se in zip(tasks, xs, means, sems, strict=True):
                tops[(t, s)] = (x, mu, se)
        ax.set_xticks(np.arange(len(tasks)), [labels.task(t, tasks).replace(" (", "\n(")
                                              for t in tasks])
        lines = subtitles[m]
        ax.set_title(labels.MEASURE[m], pad=6.0 + len(lines) * FIG8_LINE_PT)
        ax.axhline(0, color="black", lw=0.6)
        # significance brackets, stacked beyond the bars of each task (below for SPARC < 0)
        lo, hi = ax.get_ylim()
        span = hi - lo
        posthoc = measures[m].posthoc
        significant = list(posthoc.loc[posthoc["significant"], ["task", "A", "B"]]
                           .itertuples(index=False, name=None))
        down = all(mu <= 0 for _, mu, _ in tops.values())
        sign = -1.0 if down else 1.0
        for t in tasks:
            reach = max(sign * mu + se for _, mu, se in (tops[(t, s)] for s in strategies))
            level = max(reach, 0.0) + 0.04 * span
            for a, b in [(a, b) for task, a, b in significant if task == t]:
                _bracket(ax, tops[(t, a)][0], tops[(t, b)][0], sign * level,
                         sign * 0.02 * span, "*", down)
                level += 0.09 * span
        if lines:
            ax.text(0.5, 1.0, "\n".join(lines), ha="center", va="bottom", fontsize=7,
                    linespacing=1.15,
                    transform=offset_copy(ax.transAxes, fig=fig, y=3.0, units="points"))
        ax.relim()
        ax.autoscale_view()
    handles, names = np.atleast_1d(axes)[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="upper right", bbox_to_anchor=(0.99, 1.0), ncol=len(names),
               frameon=False, fontsize=8, borderaxespad=0.2)
    title = "Objective measures (mean ± SEM); * Holm-corrected p < .05"
    fig.suptitle(title + ("  —  SYNTHETIC DATA" if synthetic else ""), fontsize=9, x=0.01,
                 y=1.0 - 4.0 / (72.0 * height), ha="left", va="top")
    return fig


def fig7(panels: list[dict], family: str, tasks: list[str], synthetic: bool = False) -> Figure:
    """Fig. 7: the correct and the learned trajectories (mean over participants) per task."""
    fig, axes = plt.subplots(1, len(panels), figsize=(3.6 * len(panels), 3.4), squeeze=False)
    _margins(fig)
    for ax, p in zip(axes[0], panels, strict=True):
        i, j = p["joints"]
        deg = 180.0 / math.pi
        curves = [("correct", p["correct"], dict(color="black", lw=2.0, ls="--"))]
        for k, (s, curve) in enumerate(p["learned"].items()):
            if curve is None:
                continue
            # strategies ending on the same trajectory (e.g. both keep θ0) share one line
            same = next((c for c in curves[1:] if np.allclose(c[1], curve, atol=1e-9)), None)
            if same is not None:
                same[0].append(labels.strategy(s))
            else:
                curves.append(([labels.strategy(s)], curve,
                               dict(color=labels.color(s, k), lw=1.4)))
        initial = p["initial"]
        curves = [(", ".join(n) + (" (initial)" if np.allclose(c, initial, atol=1e-9) else "")
                   if isinstance(n, list) else n, c, st) for n, c, st in curves]
        if p["kind"] == "path":
            for name, c, style in curves:
                ax.plot(c[:, i] * deg, c[:, j] * deg, label=name, **style)
            ax.set_xlabel(f"{labels.joint(family, i)} (deg)")
            ax.set_ylabel(f"{labels.joint(family, j)} (deg)")
            ax.set_aspect("equal", adjustable="datalim")
        else:
            q = p["moving"]  # the joint that moves, against time
            for name, c, style in curves:
                ax.plot(p["times"], c[:, q] * deg, label=name, **style)
            ax.set_xlabel("time after the ramp (s)")
            ax.set_ylabel(f"{labels.joint(family, q)} (deg)")
        ax.set_title(labels.task(p["task"], tasks))
    axes[0][0].legend(frameon=False, fontsize=7)
    title = ("Correct vs learned trajectories (mean over participants; a strategy that does "
             "not learn θ keeps the initial one)")
    fig.suptitle(title + ("  —  SYNTHETIC DATA" if synthetic else ""), fontsize=9)
    return fig


def table1_rows(results: StudyResults, protocol) -> list[dict]:
    """Table 1's rows: item text, α on the scale's first row, mean ± SD per strategy,
    post hoc p (LQR+L vs the k-th other strategy on the scale's k-th row)."""
    q = results.questionnaire
    items = results.items.set_index("item")
    alpha = q.reliability.set_index("scale")["alpha"]
    strategies = focus_first(results.strategies)
    by_id = {it.id: it for it in protocol.questionnaire}
    rows = []
    for scale, ids in scales_of(protocol).items():
        posthoc = list(q.posthoc[q.posthoc["scale"] == scale].itertuples())
        for k, item in enumerate(ids):
            it = by_id[item]
            cells = {s: (items.at[item, f"{s}_mean"], items.at[item, f"{s}_sd"])
                     if item in items.index else (None, None) for s in strategies}
            row = {"scale": scale, "item": item, "text": it.text, "reverse": it.reverse,
                   "alpha": alpha.get(scale) if k == 0 else None, "cells": cells,
                   "posthoc": None}
            if k < len(posthoc):
                ph = posthoc[k]
                row["posthoc"] = (f"{labels.strategy(ph.A)} vs {labels.strategy(ph.B)}: "
                                  + ("no test (identical differences)" if ph.note else
                                     f"{labels.p_text(ph.p_holm)}{labels.stars(ph.p_holm)}"))
            rows.append(row)
    return rows


def focus_first(strategies: list[str]) -> list[str]:
    """The proposed method first (Table 1's column order)."""
    return sorted(strategies, key=lambda s: s != stats.FOCUS)


def fmt_mean_sd(m, sd) -> str:
    if labels.missing(m):
        return "–"
    return labels.apa(m, 1) if labels.missing(sd) else f"{labels.apa(m, 1)} ± {labels.apa(sd, 2)}"


def table1(rows: list[dict], strategies: list[str], synthetic: bool = False) -> Figure:
    """Table 1 as a figure, booktabs style (the report also has it as an HTML table).

    Cells are placed as plain text in columns sized by their longest entry: matplotlib's
    Table measures every cell on every draw and costs seconds.
    """
    head = ["Questionnaire item", "Reliability", *[labels.strategy(s) for s in strategies],
            "Post hoc"]
    body = []
    for r in rows:
        text = r["text"] if len(r["text"]) <= 78 else r["text"][:75] + "..."
        alpha = "" if r["alpha"] is None else labels.apa(r["alpha"])
        body.append([("– " + text), alpha,
                     *[fmt_mean_sd(*r["cells"][s]) for s in strategies], r["posthoc"] or ""])
    widths = [max(len(str(c)) for c in col) + 3 for col in zip(head, *body, strict=True)]
    total = float(sum(widths))
    line_h = 0.24  # inches per row
    height = line_h * (len(body) + 1) + 0.6
    fig = plt.figure(figsize=(11, height))
    ax = fig.add_axes((0.01, 0.02, 0.98, (height - 0.45) / height))
    ax.set_axis_off()
    ax.set_xlim(0, 1)
    ax.set_ylim(len(body) + 0.9, -0.6)
    xs = np.concatenate([[0.0], np.cumsum(widths)[:-1]]) / total
    for k, (x, h) in enumerate(zip(xs, head, strict=True)):
        ax.text(x, 0, h, fontsize=7.5, fontweight="bold", va="center",
                ha="left" if k in (0, len(head) - 1) else "left")
    for i, row in enumerate(body, start=1):
        for x, c in zip(xs, row, strict=True):
            ax.text(x, i, c, fontsize=7, va="center", ha="left")
    for y, lw in ((-0.5, 1.2), (0.5, 0.6), (len(body) + 0.5, 1.2)):
        ax.axhline(y, color="black", lw=lw)
    for i, r in enumerate(rows, start=1):  # a thin rule between scales
        if i > 1 and r["alpha"] is not None:
            ax.axhline(i - 0.5, color="#bbbbbb", lw=0.4)
    title = "Table 1: 7-point questionnaire (mean ± SD of the raw answers; α per item pair)"
    fig.suptitle(title + ("  —  SYNTHETIC DATA" if synthetic else ""), fontsize=9,
                 y=1 - 0.08 / height, va="top")
    return fig


def _render_job(job: tuple[str, tuple]) -> dict[str, bytes]:
    name, args = job
    return render({"fig7": fig7, "fig8": fig8, "table1": table1}[name](*args))


def render_all(jobs: dict[str, tuple[str, tuple]]) -> dict[str, dict[str, bytes]]:
    """Build and render several figures: name -> (figure function name, its arguments).

    On a multi-core Linux machine the figures are drawn in forked processes at once (drawing
    is most of the report's time); elsewhere one after the other.
    """
    names = list(jobs)
    workers = fork_workers(len(names))
    if workers < 2:
        return {n: _render_job(jobs[n]) for n in names}
    with ProcessPoolExecutor(workers, mp_context=mp.get_context("fork")) as pool:
        return dict(zip(names, pool.map(_render_job, [jobs[n] for n in names]), strict=True))
