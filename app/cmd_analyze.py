"""`lqrl-study analyze DATA_DIR [--out DIR] [--json]`: the paper's statistics, figures, tables.

Reads every study file in DATA_DIR, writes the report folder (default DATA_DIR/report/) and
prints a compact summary of every test (or, with --json, results.json on stdout).
"""

from __future__ import annotations

import sys
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from analysis import labels, pipeline, report, stats
from analysis.load import load_study


def _f(x, digits=2) -> str:
    return "–" if x is None else f"{x:.{digits}f}"


def _p(p) -> str:
    """Compact p for table cells: "<.001*", ".042*", ".310"."""
    if p is None:
        return "–"
    return ("<.001" if p < 0.001 else labels.apa(p, 3)) + labels.stars(p)


def _sig(p) -> str:
    text = _p(p)
    return f"[bold]{text}[/bold]" if p is not None and p < stats.ALPHA else text


def _anova_table(title: str, rows: list[dict]) -> Table:
    t = Table(title=title, title_justify="left", show_edge=False, pad_edge=False)
    for col in ("effect", "F", "df", "p", "ε GG", "p GG", "η²_G", "Mauchly W (p)"):
        t.add_column(col, justify="left" if col == "effect" else "right")
    for a in rows:
        mauchly = ("–" if a["mauchly_W"] is None
                   else f"{_f(a['mauchly_W'], 3)} ({_p(a['mauchly_p']).rstrip('*')})")
        t.add_row(a["effect"].replace(":", "×"), _f(a["F"]),
                  f"{_f(a['df1'], 0)}, {_f(a['df2'], 0)}", _p(a["p"]).rstrip("*"),
                  _f(a["eps"], 3), _sig(a["p_gg"]), _f(a["effect_size"], 3), mauchly)
    return t


def _follow_up_table(title: str, res: dict, tasks: list[str]) -> Table:
    pairs = []
    for r in res["posthoc"]:
        if (r["A"], r["B"]) not in pairs:
            pairs.append((r["A"], r["B"]))
    t = Table(title=title, title_justify="left", show_edge=False, pad_edge=False)
    t.add_column("task")
    if res["simple_effects"]:
        t.add_column("strategy F (df), p GG", justify="right")
        t.add_column("η²_G", justify="right")
    for a, b in pairs:
        t.add_column(f"{labels.strategy(a)}–{labels.strategy(b)} p Holm", justify="right")
    by_task = {se["task"]: se for se in res["simple_effects"]}
    for task in ([*tasks] if res["simple_effects"] else ["all"]):
        row = [task]
        if res["simple_effects"]:
            se = by_task[task]
            row += [f"{_f(se['F'])} ({_f(se['df1'], 0)}, {_f(se['df2'], 0)}), "
                    f"{_sig(se['p_gg'])}", _f(se["effect_size"], 3)]
        for a, b in pairs:
            r = next((r for r in res["posthoc"] if r["task"] == task and (r["A"], r["B"])
                      == (a, b)), None)
            row.append("–" if r is None else _sig(r["p_holm"]))
        t.add_row(*row)
    return t


def _questionnaire_table(q: dict) -> Table:
    t = Table(title="Questionnaire: one-way RM-ANOVA of each scale by strategy",
              title_justify="left", show_edge=False, pad_edge=False)
    for col in ("scale", "α [95% CI]", "F", "df", "p GG", "η²_G"):
        t.add_column(col, justify="left" if col == "scale" else "right")
    pairs = [(r["A"], r["B"]) for r in next(iter(q.values()))["posthoc"]]
    for a, b in pairs:
        t.add_column(f"{labels.strategy(a)}–{labels.strategy(b)} p Holm", justify="right")
    for scale, r in q.items():
        a = r["anova"]
        lo, hi = r["alpha_ci"]
        t.add_row(scale, f"{_f(r['alpha'])} [{_f(lo)}, {_f(hi)}]", _f(a["F"]),
                  f"{_f(a['df1'], 0)}, {_f(a['df2'], 0)}", _sig(a["p_gg"]),
                  _f(a["effect_size"], 3),
                  *[_sig(ph["p_holm"]) for ph in r["posthoc"]])
    return t


def summary(console: Console, study, res: dict, written: dict[str, Path],
            brief: bool = False) -> None:
    """The terminal summary; ``brief``: only the warnings and where the report is."""
    if study.synthetic:
        console.print("[bold yellow]SYNTHETIC DATA[/bold yellow]: a simulated study — these "
                      "numbers test the pipeline, they are not evidence about people.")
    console.print(f"{res['n_participants']} participants in the objective analysis, "
                  f"{res['n_questionnaire']} in the questionnaire analysis "
                  f"({', '.join(f.name for f in study.files)}).")
    for e in res["excluded"]:
        console.print(f"[yellow]excluded[/yellow] {e['participant']} ({e['analysis']}): "
                      f"{e['reason']}")
    for n in res["notes"]:
        console.print(f"[dim]note: {n}[/dim]")
    if brief:
        console.print(f"report: {written['report.html']}")
        return
    console.print(f"[dim]simple effects: {stats.SIMPLE_EFFECTS_METHOD}; * = p < .05[/dim]")
    for m in pipeline.ANOVA_MEASURES:
        r = res["measures"][m]
        name = labels.MEASURE[m]
        console.print()
        console.print(_anova_table(f"{name}: two-way RM-ANOVA (strategy × task)", r["anova"]))
        title = ("simple effects and paired t-tests per task" if r["simple_effects"]
                 else "no significant interaction: paired t-tests over all tasks")
        console.print(_follow_up_table(f"{name}: {title}", r, study.tasks))
    if res["questionnaire"]:
        console.print()
        console.print(_questionnaire_table(res["questionnaire"]))
    console.print()
    console.print(f"report: {written['report.html']}  (figures, trials.csv, answers.csv, "
                  "results.json beside it)")


def run(args) -> int:
    data_dir = Path(args.data_dir)
    out = Path(args.out) if args.out else data_dir / "report"
    # with --json, stdout carries only the JSON; everything for people goes to stderr
    console = Console(stderr=bool(args.json), highlight=False)
    status = Console(stderr=True)
    with Progress(TextColumn("reading trials"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), console=status, transient=True,
                  disable=not status.is_terminal) as bar:
        task = bar.add_task("trials", total=None)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        study = load_study(data_dir, progress=progress)
    res = pipeline.analyze(study)
    written = report.write_report(study, res, out)
    if args.json:
        sys.stdout.write(report.dumps(report.results_json(res)) + "\n")
        sys.stdout.flush()
    summary(console, study, res, written, brief=bool(args.json))
    return 0
