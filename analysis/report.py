"""The report folder: report.html (self-contained), figures (PNG + SVG), trials.csv,
answers.csv and results.json.

Everything is computed in memory first and each file is written whole (temp file + rename), so a
failure never leaves a half-written report.
"""

from __future__ import annotations

import datetime as _dt
import html
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pingouin as pg

from analysis import figures, labels, metrics, paper_findings, pipeline, stats
from analysis.load import StudyData
from study.output_files import OutputFolder

ANOVA_KEYS = ("effect", "F", "df1", "df2", "p", "p_gg", "eps", "effect_size")
#: every file a report folder can hold
OUTPUTS = {f"{fig}.{fmt}" for fig in ("fig7", "fig8", "table1") for fmt in ("png", "svg")} | {
    "trials.csv", "answers.csv", "results.json", "report.html"}


def _records(frame: pd.DataFrame) -> list[dict]:
    return frame.to_dict(orient="records")


def _posthoc_records(frame: pd.DataFrame) -> list[dict]:
    """Post hoc rows; "note" only on a row that has one (a pair with no test: T and p null),
    so results.json is unchanged wherever every test could be made."""
    return [{k: v for k, v in r.items() if k != "note" or v} for r in _records(frame)]


def posthoc_notes(table: pd.DataFrame, by: str) -> list[str]:
    """One line per post hoc pair that has no test (``stats.paired_tests``'s note), naming it."""
    return [f"{getattr(r, by)}, {labels.strategy(r.A)} vs {labels.strategy(r.B)}: {r.note}"
            for r in table.itertuples(index=False) if r.note]


def measure_json(m: stats.MeasureAnalysis) -> dict:
    """One measure's part of results.json: anova rows with ANOVA_KEYS, every column of the
    simple effects and post hoc tables (a post hoc "note" only where a test is missing)."""
    return {"anova": _records(m.anova[list(ANOVA_KEYS)]),
            "simple_effects": _records(m.simple_effects),
            "posthoc": _posthoc_records(m.posthoc)}


def questionnaire_json(q: stats.QuestionnaireAnalysis) -> dict:
    """The questionnaire's part of results.json: per scale alpha, alpha_ci, anova, posthoc."""
    out = {}
    for rel, anova in zip(q.reliability.itertuples(index=False), _records(q.anova), strict=True):
        posthoc = q.posthoc[q.posthoc["scale"] == rel.scale].drop(columns="scale")
        out[rel.scale] = {"alpha": rel.alpha, "alpha_ci": [rel.alpha_lo, rel.alpha_hi],
                          "anova": {k: anova[k] for k in ANOVA_KEYS},
                          "posthoc": _posthoc_records(posthoc)}
    return out


def results_json(res: pipeline.StudyResults) -> dict:
    """results.json: exactly the keys the issue specifies (anova rows: ANOVA_KEYS), and
    "paper" (``paper_findings.PaperComparison.to_json``) when the analysis made the paper
    comparison."""
    out = {
        "n_participants": res.n_participants,
        "excluded": res.excluded,
        "measures": {m: measure_json(r) for m, r in res.measures.items()},
        "questionnaire": {} if res.questionnaire is None else questionnaire_json(res.questionnaire),
    }
    if res.paper is not None:
        out["paper"] = res.paper.to_json()
    return out


def participants_text(study: StudyData) -> str:
    """Who took part: how many in the objective analysis, and the counts of each answer to
    each of the protocol's demographic fields (its choices in order, then "not stated":
    prefer not to say, or not asked), or that none were recorded."""
    used = study.people[study.people["participant"].isin(study.participants)]
    kind = "simulated participants" if study.synthetic else "participants"
    head = f"Participants: {len(used)} {kind} in the objective analysis"
    fields = [d for d in study.protocol.demographics if d.name in used]
    if not fields or used[[d.name for d in fields]].isna().all(axis=None):
        return f"{head}; demographics not recorded. "
    parts = []
    for d in fields:
        counts = used[d.name].value_counts()
        stated = [f"{c} ({counts[c]})" for c in d.choices if c in counts]
        missing = int(used[d.name].isna().sum())
        parts.append(f"{d.label.lower()}: " + ", ".join(
            stated + ([f"not stated ({missing})"] if missing else [])))
    return f"{head}; " + "; ".join(parts) + ". "


def methods_text(study: StudyData) -> str:
    """The methods paragraph (plain text), naming every choice the numbers depend on."""
    p = study.protocol
    others = [labels.strategy(s) for s in study.strategies if s != stats.FOCUS]
    vs = " and ".join(f"{labels.strategy(stats.FOCUS)} vs {o}" for o in others)
    return participants_text(study) + (
        f"Measures, per recorded trial: the total cost J (Eq. 2 with the loss of Eq. 3), the "
        f"trapezoidal integral over the whole {p.duration:g} s trial (start-up ramp included) of "
        f"‖x − ξ(θ*)‖²_Q + ‖u_r‖²_R with x = [q; q̇] and the protocol's Q and R; the interaction "
        f"time, the time during which the participant's torque ‖u_h‖ exceeded the protocol's "
        f"interaction threshold of {p.interaction_threshold:g} N·m; the movement smoothness, "
        f"the spectral arc length (SPARC; Balasubramanian et al. 2015; padlevel 4, cut-off 10 "
        f"Hz, amplitude threshold 0.05) of the robot's joint-space speed ‖q̇‖; and the final "
        f"parameter error ‖θ − θ*‖. Of each participant's attempts the last complete recorded "
        f"one per strategy × task was used; participants without a complete trial in every "
        f"condition were excluded listwise (listed below). "
        f"Statistics (pingouin {pg.__version__}): each measure was analysed with a two-way "
        f"repeated-measures ANOVA (strategy × task) with Mauchly's test of sphericity and the "
        f"Greenhouse-Geisser (GG) correction; an effect counts as significant when its "
        f"GG-corrected p < .05; effect sizes are generalised η² (η²_G), partial η² beside them. "
        f"Where the strategy × task interaction was significant, the simple main effects of "
        f"strategy were tested with {stats.SIMPLE_EFFECTS_METHOD}, followed by paired t-tests "
        f"between the strategies within each task, Holm-corrected within the task (effect size "
        f"Cohen's d_av); where it was not, the paired t-tests compared the strategies' means "
        f"over the tasks. Questionnaire: the reverse-worded item of each pair was reverse-coded "
        f"(8 − x); each pair's reliability is Cronbach's α with its 95% confidence interval over "
        f"all participant × strategy responses; the pair's mean is the scale score, analysed "
        f"with a one-way repeated-measures ANOVA by strategy (GG-corrected) and post hoc paired "
        f"t-tests {vs}, Holm-corrected within each scale."
    )


def _tidy_trials(study: StudyData) -> pd.DataFrame:
    return study.trials[["participant", "strategy", "task", *metrics.MEASURES]].copy()


def _tidy_answers(study: StudyData) -> pd.DataFrame:
    a = study.answers
    if a.empty:
        return pd.DataFrame(columns=["participant", "strategy", "item", "scale", "reverse",
                                     "value", "scored"])
    return pd.DataFrame({
        "participant": a["participant"], "strategy": a["strategy"], "item": a["item"],
        "scale": a["topic"], "reverse": a["reverse"].astype(bool), "value": a["value"],
        "scored": stats.reverse_code(a["value"], a["reverse"], a["low"], a["high"]),
    })


def _json_default(o):
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return None if not np.isfinite(o) else float(o)
    if isinstance(o, np.bool_):
        return bool(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _clean(obj):
    """NaN and ±inf -> None (JSON has no NaN), recursively."""
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def dumps(obj) -> str:
    return json.dumps(_clean(obj), indent=2, default=_json_default, allow_nan=False)


# --- HTML -------------------------------------------------------------------------------------

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;max-width:1180px;margin:2em auto;
padding:0 1em;color:#222;line-height:1.45}
h1{font-size:1.5em}h2{font-size:1.2em;margin-top:2em;border-bottom:1px solid #ccc}
h3{font-size:1.02em}table{border-collapse:collapse;margin:.6em 0 1.2em;font-size:.88em}
th,td{border-bottom:1px solid #ddd;padding:.25em .6em;text-align:right}
th{background:#f4f4f4}td.l,th.l{text-align:left}.sig{font-weight:600}
.banner{background:#fff3cd;border:2px solid #c99a00;padding:.8em 1em;font-weight:600;
margin:1em 0}.note{color:#555;font-size:.9em}figure{margin:1em 0}figure svg{width:100%;
height:auto}figcaption{font-size:.88em;color:#444}
"""


def _e(x) -> str:
    return html.escape(str(x))


def _f(x, digits=2) -> str:
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "–"
    return f"{x:.{digits}f}"


def _p(p) -> str:
    return "–" if labels.missing(p) else labels.p_text(p).replace("p ", "", 1)


def _table(head: list[str], rows: list[list], left: int = 1, sig_col: int | None = None,
           sig: list[bool] | None = None) -> str:
    h = "".join(f'<th class="l">{_e(c)}</th>' if i < left else f"<th>{_e(c)}</th>"
                for i, c in enumerate(head))
    body = []
    for k, r in enumerate(rows):
        cells = []
        for i, c in enumerate(r):
            cls = ["l"] if i < left else []
            if sig and sig[k] and i == sig_col:
                cls.append("sig")
            attr = f' class="{" ".join(cls)}"' if cls else ""
            cells.append(f"<td{attr}>{_e(c)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><thead><tr>{h}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _anova_rows(table: pd.DataFrame) -> list[list]:
    """The cells of an ANOVA table (``stats.ANOVA_COLUMNS``), one list per effect."""
    return [[a.effect.replace(":", " × "), _f(a.F), f"{_f(a.df1, 0)}, {_f(a.df2, 0)}", _p(a.p),
             _f(a.eps, 3), f"{_f(a.df1_gg)}, {_f(a.df2_gg)}", _p(a.p_gg) + labels.stars(a.p_gg),
             _f(a.mauchly_W, 3), _p(a.mauchly_p), _f(a.effect_size, 3), _f(a.np2, 3)]
            for a in table.itertuples(index=False)]


_ANOVA_HEAD = ["Effect", "F", "df", "p", "ε (GG)", "df (GG)", "p (GG)", "Mauchly W",
               "Mauchly p", "η²_G", "η²_p"]


def _posthoc_rows(table: pd.DataFrame, tasks: list[str]) -> list[list]:
    """The cells of a post hoc table (``stats.PAIRED_COLUMNS`` led by the task)."""
    return [[labels.task(r.task, tasks) if r.task != "all" else "all tasks",
             f"{labels.strategy(r.A)} vs {labels.strategy(r.B)}", _f(r.mean_A, 3),
             _f(r.mean_B, 3), _f(r.T), _f(r.dof, 0), _p(r.p),
             _p(r.p_holm) + labels.stars(r.p_holm), _f(r.effect_size)]
            for r in table.itertuples(index=False)]


def _mean_sem_rows(desc: pd.DataFrame, measure: str, tasks, strategies) -> list[list]:
    """"mean ± SEM" per task (rows) × strategy (columns) of one measure."""
    d = desc[desc["measure"] == measure]
    cell = {(t, s): (mu, se) for t, s, mu, se in
            d[["task", "strategy", "mean", "sem"]].itertuples(index=False, name=None)}
    return [[labels.task(t, tasks)] + [f"{_f(cell[(t, s)][0], 3)} ± {_f(cell[(t, s)][1], 3)}"
                                       for s in strategies] for t in tasks]


def inline_svg(data: bytes) -> str:
    text = data.decode("utf-8")
    start = text.find("<svg")
    return text[start:] if start >= 0 else text


def _paper_html(cmp: paper_findings.PaperComparison, tasks: list[str]) -> str:
    """The study next to the paper (Section 7.5): the 18 findings, the 3 interaction F."""
    rows = [[labels.MEASURE[f.measure], labels.task(f.task, tasks),
             f"LQR+L vs {labels.strategy(f.other)}", f"{f.paper} (p {f.paper_p})", f.observed,
             _f(f.mean_lqrl, 3), _f(f.mean_other, 3), _p(f.p_holm),
             "yes" if f.reproduced else ("REVERSED" if f.reversed else "no")]
            for f in cmp.findings]
    head = ["Measure", "Task", "Comparison", "Paper", "This study", "mean LQR+L", "mean other",
            "p (Holm)", "Reproduced"]
    f_rows = [[labels.MEASURE[i.measure], _f(i.paper_F), _f(i.F), _p(i.p_gg),
               "yes" if i.reproduced else "no", _f(i.chances()[1], 2)] for i in cmp.interactions]
    return "\n".join([
        "<h2>Next to the paper (Section 7.5)</h2>",
        f"<p>{cmp.reproduced} of {len(cmp.findings)} pairwise findings reproduced, "
        f"{cmp.reversed} reversed with significance; "
        f"{sum(i.reproduced for i in cmp.interactions)} of {len(cmp.interactions)} interaction "
        f"effects significant with F within a factor of {paper_findings.F_FACTOR:g} of the "
        "paper's.</p>",
        "<p class='note'>A finding is reproduced when the Holm-corrected paired t-test within "
        "the task has the paper's outcome: LQR+L significantly better, or no significant "
        "difference where the paper found none.</p>",
        _table(head, rows, left=3),
        "<p class='note'>Strategy × task interaction, F(4, 44) in the paper, p &lt; .001. "
        "Chance: how often a study of this size would have its F within the factor if its "
        "population effect were exactly the paper's (non-central F): a miss is that "
        "surprising.</p>",
        _table(["Measure", "paper F", "F", "p (GG)", "Reproduced", "Chance"], f_rows),
    ])


def build_html(study: StudyData, res: pipeline.StudyResults, figs: dict[str, dict[str, bytes]],
               table1_rows: list[dict]) -> str:
    p = study.protocol
    when = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
             f"<title>lqrl-study analysis — {_e(p.name)}</title><style>{_CSS}</style></head><body>"]
    parts.append(f"<h1>LQR+L user study: analysis of protocol “{_e(p.name)}”</h1>")
    if study.synthetic:
        parts.append("<div class='banner'>SYNTHETIC DATA: this study was simulated (its store "
                     "marks the participants, trials or answers as synthetic). The numbers "
                     "below test the pipeline; they are not evidence about people.</div>")
    parts.append(
        f"<p>{res.n_participants} participants in the objective analysis "
        f"({_e(', '.join(res.participants))}); {res.n_questionnaire} in the "
        f"questionnaire analysis. Study files: {_e(', '.join(f.name for f in study.files))}. "
        f"Generated {when} by lqrl-study.</p>")
    parts.append(f"<h2>Methods</h2><p>{_e(methods_text(study))}</p>")

    parts.append("<h2>Exclusions and notes</h2>")
    if res.excluded:
        parts.append(_table(["Participant", "Analysis", "Reason"],
                            [[e["participant"], e["analysis"], e["reason"]]
                             for e in res.excluded], left=3))
    else:
        parts.append("<p>No participant was excluded.</p>")
    for n in res.notes:
        parts.append(f"<p class='note'>{_e(n)}</p>")

    parts.append("<h2>Objective measures (Fig. 8)</h2>")
    parts.append(f"<figure>{inline_svg(figs['fig8']['svg'])}<figcaption>Fig. 8: mean ± SEM over "
                 "participants; * marks pairs whose Holm-corrected paired t-test has p &lt; .05 "
                 "(within the task).</figcaption></figure>")
    strategies, tasks = study.strategies, study.tasks
    for m in pipeline.ANOVA_MEASURES:
        r = res.measures[m]
        parts.append(f"<h3>{_e(labels.MEASURE[m])}</h3>")
        parts.append("<p class='note'>Mean ± SEM over participants</p>")
        parts.append(_table(["Task", *[labels.strategy(s) for s in strategies]],
                            _mean_sem_rows(res.descriptives, m, tasks, strategies)))
        parts.append("<p class='note'>Two-way repeated-measures ANOVA</p>")
        parts.append(_table(_ANOVA_HEAD, _anova_rows(r.anova)))
        if len(r.simple_effects):
            parts.append("<p class='note'>Simple main effects of strategy within each task "
                         f"({_e(stats.SIMPLE_EFFECTS_METHOD)})</p>")
            rows = [[labels.task(task, tasks)] + row for task, row in
                    zip(r.simple_effects["task"], _anova_rows(r.simple_effects), strict=True)]
            parts.append(_table(["Task", *_ANOVA_HEAD], rows, left=2))
        else:
            parts.append("<p class='note'>The strategy × task interaction is not significant "
                         "(GG-corrected): no simple effects; the post hoc tests compare the "
                         "strategies over all tasks.</p>")
        parts.append("<p class='note'>Post hoc: paired t-tests, Holm-corrected</p>")
        head = ["Task", "Comparison", "mean A", "mean B", "t", "df", "p", "p (Holm)", "d_av"]
        parts.append(_table(head, _posthoc_rows(r.posthoc, tasks), left=2))
        parts += [f"<p class='note'>{_e(n)}</p>" for n in posthoc_notes(r.posthoc, "task")]
    parts.append("<h3>Final parameter error ‖θ − θ*‖ (descriptive)</h3>")
    parts.append(_table(["Task", *[labels.strategy(s) for s in strategies]],
                        _mean_sem_rows(res.descriptives, "final_parameter_error", tasks,
                                       strategies)))
    if res.paper is not None:
        parts.append(_paper_html(res.paper, tasks))
    parts.append("<h2>Learned trajectories (Fig. 7)</h2>")
    parts.append(f"<figure>{inline_svg(figs['fig7']['svg'])}<figcaption>Fig. 7: the correct "
                 "trajectory and, per strategy, the trajectory the robot ends the trial with, "
                 "ξ(θ_final, t), averaged over participants. Strategies that do not learn θ "
                 "(Share, Deform) keep the initial trajectory.</figcaption></figure>")

    parts.append("<h2>Questionnaire (Table 1)</h2>")
    q = res.questionnaire
    if q is not None:
        rows, sig = [], []
        for rel, a in zip(q.reliability.itertuples(index=False),
                          q.anova.itertuples(index=False), strict=True):
            row = [rel.scale, _f(rel.alpha), f"[{_f(rel.alpha_lo)}, {_f(rel.alpha_hi)}]",
                   _f(a.F), f"{_f(a.df1, 0)}, {_f(a.df2, 0)}", _p(a.p), _f(a.eps, 3),
                   _p(a.p_gg) + labels.stars(a.p_gg), _f(a.effect_size, 3)]
            for p_holm in q.posthoc.loc[q.posthoc["scale"] == rel.scale, "p_holm"]:
                row.append(_p(p_holm) + labels.stars(p_holm))
            rows.append(row)
            sig.append(bool(a.p_gg < stats.ALPHA))  # NaN (undefined): not significant
        others = [labels.strategy(s) for s in strategies if s != stats.FOCUS]
        head = ["Scale", "Cronbach's α", "95% CI", "F", "df", "p", "ε (GG)", "p (GG)",
                "η²_G", *[f"LQR+L vs {o} (Holm)" for o in others]]
        parts.append(_table(head, rows, sig_col=7, sig=sig))
        parts += [f"<p class='note'>{_e(n)}</p>" for n in posthoc_notes(q.posthoc, "scale")]
        order = figures.focus_first(strategies)
        t_rows = [[("– " + r["text"]), "" if r["alpha"] is None else labels.apa(r["alpha"]),
                   *[figures.fmt_mean_sd(*r["cells"][s]) for s in order], r["posthoc"] or ""]
                  for r in table1_rows]
        parts.append(_table(["Questionnaire item", "Reliability",
                             *[labels.strategy(s) for s in order], "Post hoc"], t_rows, left=1))
        parts.append("<p class='note'>Mean ± SD of the raw answers (1–7, higher = agreement); "
                     "reliability: Cronbach's α of the (reverse-coded) pair; post hoc: "
                     "Holm-corrected paired t-tests of the scale score.</p>")
        parts.append(f"<figure>{inline_svg(figs['table1']['svg'])}</figure>")
    else:
        parts.append("<p>Not analysed (see the notes above).</p>")
    parts.append("</body></html>")
    return "\n".join(parts)


def report_folder(out_dir: str | Path, force: bool = False) -> OutputFolder:
    """The report's folder, checked (``study.output_files``): InputError, one line, when it
    cannot be written or a report file's name is taken by something an earlier report did not
    write (``force``: anything but a study file, a folder or a non-regular file)."""
    folder = OutputFolder(out_dir, what="the report", force=force)
    folder.check(sorted(OUTPUTS))
    return folder


def write_report(study: StudyData, res: pipeline.StudyResults,
                 out_dir: str | Path, force: bool = False) -> dict[str, Path]:
    """Write the whole report folder; returns the written files by name.

    Raises InputError when the folder cannot be written (nothing is written then).
    """
    folder = report_folder(out_dir, force)
    panels = pipeline.trajectories(study)
    t1_rows = figures.table1_rows(res, study.protocol) if res.questionnaire is not None else []
    jobs = {"fig7": ("fig7", (panels, study.protocol.family, study.tasks, study.synthetic)),
            "fig8": ("fig8", (res.descriptives, res.measures, res.strategies, res.tasks,
                              study.synthetic))}
    if t1_rows:
        jobs["table1"] = ("table1", (t1_rows, figures.focus_first(study.strategies),
                                     study.synthetic))
    built = figures.render_all(jobs)
    files: dict[str, bytes] = {}
    for name, formats in built.items():
        for fmt, data in formats.items():
            files[f"{name}.{fmt}"] = data
    files["trials.csv"] = _tidy_trials(study).to_csv(index=False).encode()
    files["answers.csv"] = _tidy_answers(study).to_csv(index=False).encode()
    files["results.json"] = (dumps(results_json(res)) + "\n").encode()
    files["report.html"] = build_html(study, res, built, t1_rows).encode()
    written = folder.write(files)
    folder.remove_stale(files)  # a previous run's file this run does not make, if unchanged
    return written
