"""The report and terminal polish of issue 23 (item 6): a post hoc pair with identical
differences has no t (not t = inf, and no scipy warning), the summary's tables are whole when
piped, and Fig. 8's title, subtitles and legend do not overlap."""

import json
import sqlite3

import numpy as np
import pandas as pd
import pytest
from an_synthetic import write_study
from test_an_stats import _study_like

from analysis import figures, pipeline, report, stats
from app.cli.main import main

SMALL = {"duration": 1.0, "fs": 100.0}


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_identical_differences_have_no_t_and_say_so():
    scores = pd.DataFrame({"participant": [f"P{k}" for k in range(4)] * 2,
                           "strategy": ["lqrl"] * 4 + ["share"] * 4,
                           "score": [5.0, 4.5, 6.0, 5.5, 3.5, 3.0, 4.5, 4.0]})
    (row,) = stats.paired_tests(scores, "score").to_dict(orient="records")
    assert np.isnan(row["T"]) and np.isnan(row["p"]) and np.isnan(row["p_holm"])
    assert not row["significant"] and row["effect_size"] == pytest.approx(2.3238, abs=1e-4)
    assert row["note"].startswith("identical differences: all 4 participants differ by +1.5")
    # the same answers from everyone: no variance anywhere, no effect size either
    same = scores.assign(score=np.repeat([5.0, 3.0], 4))
    (row,) = stats.paired_tests(same, "score").to_dict(orient="records")
    assert np.isnan(row["T"]) and np.isnan(row["effect_size"]) and row["note"]


def _identical_questionnaire(folder):
    """A small study whose "learning" scale gets the same answers from every participant."""
    write_study(folder / "s.sqlite", n=4, seed=3, **SMALL)
    con = sqlite3.connect(folder / "s.sqlite")
    con.execute("UPDATE answers SET value = CASE WHEN strategy = 'lqrl' THEN 6 ELSE 3 END "
                "WHERE item = 'learned'")
    con.execute("UPDATE answers SET value = CASE WHEN strategy = 'lqrl' THEN 2 ELSE 5 END "
                "WHERE item = 'not_learned'")
    con.commit()
    con.close()


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_analyze_reports_identical_answers_without_t_inf_or_warnings(tmp_path, capsys):
    _identical_questionnaire(tmp_path)
    assert main(["analyze", str(tmp_path), "--paper"]) == 0
    out, err = capsys.readouterr()
    assert "Warning" not in err
    posthoc = out[out.index("Questionnaire post hoc"):]
    assert "inf" not in posthoc  # the pair has no t: "–", and the note says why
    assert "learning, LQR+L vs Share: identical differences" in out
    q = json.loads((tmp_path / "report" / "results.json").read_text())["questionnaire"]
    (pair, *_) = q["learning"]["posthoc"]
    assert pair["T"] is None and pair["p"] is None and pair["note"].startswith("identical")
    assert all("note" not in p for p in q["speed"]["posthoc"])  # tested pairs: no note key
    html = (tmp_path / "report" / "report.html").read_text()
    assert "learning, LQR+L vs Share: identical differences" in html
    assert "no test (identical differences)" in html  # Table 1's post hoc cell


def test_the_summary_is_not_cut_when_piped(study_dir, tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("COLUMNS", raising=False)
    assert main(["analyze", str(study_dir), "--out", str(tmp_path / "r"), "--paper"]) == 0
    out = capsys.readouterr().out
    assert "…" not in out  # rich's ellipsis: a cell cut to fit 80 columns
    assert "interaction time" in out and "strategy × task F" in out


def _fig8_with_subtitles():
    df = _study_like(interaction=False)
    strategies, tasks = ["share", "deform", "lqrl"], ["global", "local", "timing"]
    measures = {m: stats.analyze_measure(df.rename(columns={"cost": m}), m,
                                         factor_levels=strategies, by_levels=tasks)
                for m in pipeline.ANOVA_MEASURES}
    desc = pipeline.descriptives(df.assign(final_parameter_error=0.0, interaction_time=df.cost,
                                           smoothness=-df.cost), strategies, tasks)
    return figures.fig8(desc, measures, strategies, tasks, synthetic=True)


def test_fig8_title_subtitles_and_legend_do_not_overlap():
    fig = _fig8_with_subtitles()
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    boxes = {"figure title": fig._suptitle.get_window_extent(renderer),
             "legend": fig.legends[0].get_window_extent(renderer)}
    for k, ax in enumerate(fig.axes):
        boxes[f"title {k}"] = ax.title.get_window_extent(renderer)
        (sub,) = [t for t in ax.texts if t.get_text().startswith("(all tasks)")]
        assert sub.get_text().count("\n") == 1  # one pair a line: LQR+L vs Share, vs Deform
        boxes[f"subtitle {k}"] = sub.get_window_extent(renderer)
        boxes[f"panel {k}"] = ax.get_window_extent(renderer)
    names = list(boxes)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            if a.startswith("panel") and b.startswith("panel"):
                continue
            assert not boxes[a].overlaps(boxes[b]), f"{a} overlaps {b}"
    assert fig.get_window_extent(renderer).contains(*boxes["legend"].p1 - 1)


def test_results_json_keeps_its_keys_where_every_test_is_made():
    q = stats.questionnaire(pd.DataFrame({
        "participant": ["P0", "P0", "P1", "P1", "P2", "P2"] * 2,
        "strategy": ["lqrl"] * 6 + ["share"] * 6,
        "item": ["learned", "not_learned"] * 6, "reverse": [False, True] * 6,
        "value": [6, 2, 5, 3, 7, 1, 3, 5, 3, 4, 2, 6]}),
        {"learning": ["learned", "not_learned"]}, strategies=["share", "lqrl"])
    (pair,) = report.questionnaire_json(q)["learning"]["posthoc"]
    assert list(pair) == list(stats.PAIRED_COLUMNS[:-1])  # no "note" key: as before
