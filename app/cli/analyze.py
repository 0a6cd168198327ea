"""`lqrl-study analyze DATA_DIR [--out DIR] [--json] [--skip-damaged] [--paper]`: the paper's
statistics, figures, tables (--paper: and the study next to the paper's findings).

Reads every study file in DATA_DIR (read-only: no -wal or -shm files appear there), writes the
report folder (default DATA_DIR/report/; for a BIDS dataset
DATA_DIR/derivatives/lqrl-study/report/, where the dataset stays valid) and prints a compact
summary of every test (or, with --json, results.json on stdout). A damaged study file stops
it (exit 2) unless --skip-damaged.
"""

from __future__ import annotations

import importlib
import os
import sys
from pathlib import Path

import pandas as pd
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from analysis import labels
from analysis.load import load_study
from study import bids

#: the summary's width when not printed to a terminal: its widest table fits
PIPED_WIDTH = 250


def _f(x, digits=2) -> str:
    return "–" if labels.missing(x) else f"{x:.{digits}f}"


def _p(p) -> str:
    """Compact p for table cells: "<.001*", ".042*", ".310"."""
    if labels.missing(p):
        return "–"
    return ("<.001" if p < 0.001 else labels.apa(p, 3)) + labels.stars(p)


def _sig(p) -> str:
    text = _p(p)
    return f"[bold]{text}[/bold]" if labels.stars(p) else text


def _anova_table(title: str, table: pd.DataFrame) -> Table:
    """An ANOVA table (``stats.ANOVA_COLUMNS``), one line per effect."""
    t = Table(title=title, title_justify="left", show_edge=False, pad_edge=False)
    for col in ("effect", "F", "df", "p", "ε GG", "p GG", "η²_G", "Mauchly W (p)"):
        t.add_column(col, justify="left" if col == "effect" else "right")
    for a in table.itertuples(index=False):
        mauchly = ("–" if labels.missing(a.mauchly_W)
                   else f"{_f(a.mauchly_W, 3)} ({_p(a.mauchly_p).rstrip('*')})")
        t.add_row(a.effect.replace(":", "×"), _f(a.F), f"{_f(a.df1, 0)}, {_f(a.df2, 0)}",
                  _p(a.p).rstrip("*"), _f(a.eps, 3), _sig(a.p_gg), _f(a.effect_size, 3),
                  mauchly)
    return t


def _simple_effects_table(title: str, table: pd.DataFrame) -> Table:
    """Simple main effects (``stats.ANOVA_COLUMNS`` led by the task), one line per task."""
    t = Table(title=title, title_justify="left", show_edge=False, pad_edge=False)
    for col in ("task", "F", "df", "p", "ε GG", "p GG", "η²_G"):
        t.add_column(col, justify="left" if col == "task" else "right")
    for se in table.itertuples(index=False):
        t.add_row(se.task, _f(se.F), f"{_f(se.df1, 0)}, {_f(se.df2, 0)}",
                  _p(se.p).rstrip("*"), _f(se.eps, 3), _sig(se.p_gg), _f(se.effect_size, 3))
    return t


def _posthoc_table(title: str, table: pd.DataFrame, by: str) -> Table:
    """Paired t-tests (``stats.PAIRED_COLUMNS`` led by ``by``), one line per pair."""
    t = Table(title=title, title_justify="left", show_edge=False, pad_edge=False)
    for col in (by, "comparison", "mean A", "mean B", "t", "df", "p", "p Holm", "d_av"):
        t.add_column(col, justify="left" if col in (by, "comparison") else "right")
    for r in table.itertuples(index=False):
        t.add_row(str(getattr(r, by)), f"{labels.strategy(r.A)} vs {labels.strategy(r.B)}",
                  _f(r.mean_A, 3), _f(r.mean_B, 3), _f(r.T), _f(r.dof, 0),
                  _p(r.p).rstrip("*"), _sig(r.p_holm), _f(r.effect_size))
    return t


def _questionnaire_table(q) -> Table:
    """Reliability and the one-way RM-ANOVA per scale (``stats.QuestionnaireAnalysis``)."""
    t = Table(title="Questionnaire: Cronbach's α per item pair, one-way RM-ANOVA of each scale "
              "by strategy", title_justify="left", show_edge=False, pad_edge=False)
    for col in ("scale", "α [95% CI]", "F", "df", "p", "ε GG", "p GG", "η²_G"):
        t.add_column(col, justify="left" if col == "scale" else "right")
    for r, a in zip(q.reliability.itertuples(index=False), q.anova.itertuples(index=False),
                    strict=True):
        t.add_row(r.scale, f"{_f(r.alpha)} [{_f(r.alpha_lo)}, {_f(r.alpha_hi)}]", _f(a.F),
                  f"{_f(a.df1, 0)}, {_f(a.df2, 0)}", _p(a.p).rstrip("*"), _f(a.eps, 3),
                  _sig(a.p_gg), _f(a.effect_size, 3))
    return t


def _paper_table(cmp) -> Table:
    """The study next to the paper (``analysis.paper_findings.PaperComparison``)."""
    t = Table(title=f"Next to the paper (Section 7.5): {cmp.reproduced} of {len(cmp.findings)} "
              f"findings reproduced, {cmp.reversed} reversed with significance",
              title_justify="left", show_edge=False, pad_edge=False)
    for col in ("measure", "task", "comparison", "paper", "here", "LQR+L", "other", "p Holm",
                "reproduced"):
        t.add_column(col, justify="right" if col in ("LQR+L", "other", "p Holm") else "left")
    for f in cmp.findings:
        mark = "yes" if f.reproduced else ("[bold red]REVERSED[/bold red]" if f.reversed
                                           else "[yellow]no[/yellow]")
        t.add_row(labels.MEASURE_SHORT[f.measure], f.task, f"vs {labels.strategy(f.other)}",
                  f.paper, f.observed, _f(f.mean_lqrl, 3), _f(f.mean_other, 3),
                  _sig(f.p_holm), mark)
    for i in cmp.interactions:
        t.add_row(labels.MEASURE_SHORT[i.measure], "all", "strategy × task F",
                  _f(i.paper_F), _f(i.F), "", "", _sig(i.p_gg),
                  "yes" if i.reproduced else "[yellow]no[/yellow]")
    return t


def _print_notes(console: Console, posthoc: pd.DataFrame, by: str) -> None:
    """The pairs of a post hoc table that have no test, and why (their t is "–")."""
    from analysis import report

    for n in report.posthoc_notes(posthoc, by):
        console.print(f"[dim]note: {n}[/dim]")


def output_console(stderr: bool) -> Console:
    """The summary's console: a terminal's own width; piped or redirected, wide enough that no
    table is cut (rich would otherwise wrap and truncate at 80 columns), without styles."""
    console = Console(stderr=stderr, highlight=False)
    if not console.is_terminal and "COLUMNS" not in os.environ:
        console = Console(stderr=stderr, highlight=False, width=PIPED_WIDTH)
    return console


def summary(console: Console, study, res, written: dict[str, Path],
            brief: bool = False) -> None:
    """The terminal summary of ``pipeline.analyze``'s results; ``brief``: only the warnings
    and where the report is."""
    from analysis import pipeline, stats

    if study.synthetic:
        console.print("[bold yellow]SYNTHETIC DATA[/bold yellow]: a simulated study — these "
                      "numbers test the pipeline, they are not evidence about people.")
    console.print(f"{res.n_participants} participants in the objective analysis, "
                  f"{res.n_questionnaire} in the questionnaire analysis "
                  f"({', '.join(f.name for f in study.files)}).")
    for e in res.excluded:
        console.print(f"[yellow]excluded[/yellow] {e['participant']} ({e['analysis']}): "
                      f"{e['reason']}")
    for n in res.notes:
        console.print(f"[dim]note: {n}[/dim]")
    if brief:
        if res.paper is not None:
            console.print(f"next to the paper: {res.paper.reproduced} of "
                          f"{len(res.paper.findings)} findings reproduced, "
                          f"{res.paper.reversed} reversed; interaction F "
                          + ", ".join(f"{i.F:.1f} (paper {i.paper_F:g})"
                                      for i in res.paper.interactions))
        console.print(f"report: {written['report.html']}")
        return
    console.print(f"[dim]simple effects: {stats.SIMPLE_EFFECTS_METHOD}; * = p < .05[/dim]")
    for m in pipeline.ANOVA_MEASURES:
        r = res.measures[m]
        name = labels.MEASURE[m]
        console.print()
        console.print(_anova_table(f"{name}: two-way RM-ANOVA (strategy × task)", r.anova))
        if len(r.simple_effects):
            console.print(_simple_effects_table(f"{name}: simple main effects of strategy",
                                                r.simple_effects))
            title = f"{name}: paired t-tests within each task, Holm-corrected per task"
        else:
            title = (f"{name}: no significant interaction — paired t-tests of the strategies "
                     "over all tasks, Holm-corrected")
        console.print(_posthoc_table(title, r.posthoc, "task"))
        _print_notes(console, r.posthoc, "task")
    if res.paper is not None:
        console.print()
        console.print(_paper_table(res.paper))
    if res.questionnaire is not None:
        console.print()
        console.print(_questionnaire_table(res.questionnaire))
        console.print(_posthoc_table("Questionnaire post hoc: paired t-tests, Holm-corrected "
                                     "within each scale", res.questionnaire.posthoc, "scale"))
        _print_notes(console, res.questionnaire.posthoc, "scale")
    console.print()
    console.print(f"report: {written['report.html']}  (figures, trials.csv, answers.csv, "
                  "results.json beside it)")


def _warm_imports() -> None:
    """Import the statistics and figure modules (pingouin, statsmodels, matplotlib: seconds)
    while the worker processes read the trials (``load_study``'s ``while_waiting``)."""
    for name in ("analysis.pipeline", "analysis.report"):
        importlib.import_module(name)


def run(args) -> int:
    data_dir = Path(args.data_dir)
    out = Path(args.out) if args.out else data_dir / (bids.REPORT if bids.is_bids(data_dir)
                                                      else "report")
    force = getattr(args, "force", False)
    # with --json, stdout carries only the JSON; everything for people goes to stderr
    console = output_console(stderr=bool(args.json))
    status = Console(stderr=True)
    with Progress(TextColumn("reading trials"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), console=status, transient=True,
                  disable=not status.is_terminal) as bar:
        task = bar.add_task("trials", total=None)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        study = load_study(data_dir, progress=progress, while_waiting=_warm_imports,
                           skip_damaged=args.skip_damaged)
    from analysis import pipeline, report

    report.report_folder(out, force)  # checked before the statistics and figures are made
    res = pipeline.analyze(study, paper=bool(getattr(args, "paper", False)))
    written = report.write_report(study, res, out, force)
    if args.json:
        sys.stdout.write(report.dumps(report.results_json(res)) + "\n")
        sys.stdout.flush()
    summary(console, study, res, written, brief=bool(args.json))
    return 0
