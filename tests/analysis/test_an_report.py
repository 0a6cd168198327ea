"""From a study folder to the report: what the analyst gets, and how bad folders are refused."""

import contextlib
import io
import json
import sqlite3

import numpy as np
import pandas as pd
import pytest
from an_synthetic import synthetic_trial, write_study

from analysis import figures, pipeline, report
from analysis.load import load_study
from app.cli.main import main
from lqrl.errors import InputError
from study.store import Store

SMALL = {"duration": 2.0, "fs": 100.0}


def test_loads_every_recorded_condition_with_its_measures(study_dir):
    study = load_study(study_dir)
    assert study.participants == ["P01", "P02", "P03", "P04", "P05"]
    assert len(study.trials) == 5 * 9 and study.excluded == [] and study.synthetic
    assert set(study.tasks) == {"global", "local", "timing"}
    means = study.trials.groupby("strategy")["final_parameter_error"].mean()
    assert means["lqrl"] < means["deform"] < means["share"]  # the fake data's structure
    assert len(study.answers) == 5 * 3 * 8


def test_missing_trials_exclude_the_participant_listwise_and_say_so(tmp_path):
    write_study(tmp_path / "s.sqlite", n=4, skip={("P02", "deform", "timing")}, **SMALL)
    study = load_study(tmp_path)
    assert "P02" not in study.participants and len(study.participants) == 3
    (ex,) = study.excluded
    assert ex["participant"] == "P02" and ex["analysis"] == "objective"
    assert "deform/timing" in ex["reason"]
    assert "P02" in study.questionnaire_participants  # answered everything: kept there
    res = pipeline.analyze(study)
    assert report.results_json(res)["excluded"] == [ex]


def test_a_redone_trial_replaces_its_aborted_attempt(tmp_path):
    path = write_study(tmp_path / "s.sqlite", n=3, skip={("P01", "lqrl", "local")}, **SMALL)
    with Store(path) as store:
        old = store.trials().query("participant == 'P01' and strategy == 'lqrl' and "
                                   "task == 'local'").iloc[0]
        pid = store.participant_id("P01")
        tid, attempt = store.begin_trial(
            session_id=int(old.session_id), participant_id=pid, step=int(old.step), block=0,
            strategy="lqrl", task="local", kind="recorded", spec_json="{}", n_joints=3,
            n_params=7, synthetic=True)
        s = synthetic_trial(store.protocol(), "lqrl", "local", np.random.default_rng(9), **SMALL)
        store.append_samples(tid, s)
        store.finish_trial(tid, "complete")
    study = load_study(tmp_path)
    assert study.excluded == []
    used = study.trials.query("participant == 'P01' and strategy == 'lqrl' and task == 'local'")
    assert used["attempt"].tolist() == [attempt] == [2]
    assert any("1 aborted" in n for n in study.notes)


def test_the_same_participant_in_two_files_is_refused(tmp_path):
    write_study(tmp_path / "a.sqlite", n=2, **SMALL)
    write_study(tmp_path / "b.sqlite", n=2, codes=["P02", "P09"], **SMALL)
    with pytest.raises(InputError, match=r"'P02' is in both a.sqlite and b.sqlite"):
        load_study(tmp_path)


def test_two_files_with_different_participants_are_pooled(tmp_path):
    write_study(tmp_path / "a.sqlite", n=2, **SMALL)
    write_study(tmp_path / "b.sqlite", n=2, codes=["P07", "P08"], seed=3, **SMALL)
    study = load_study(tmp_path)
    assert study.participants == ["P01", "P02", "P07", "P08"]


def test_bad_folders_get_one_clear_message(tmp_path):
    with pytest.raises(InputError, match="not a study folder"):
        load_study(tmp_path)  # empty
    (tmp_path / "notes.sqlite").write_text("not a database")
    (tmp_path / "data.csv").write_text("a,b\n1,2\n")
    with pytest.raises(InputError, match="damaged study file: notes.sqlite"):
        load_study(tmp_path)  # a *.sqlite that is not SQLite (issue 11)
    with pytest.raises(InputError, match="not a study folder"):
        load_study(tmp_path, skip_damaged=True)
    with pytest.raises(InputError, match="no such folder"):
        load_study(tmp_path / "missing")


def test_another_schema_version_is_refused(tmp_path):
    path = write_study(tmp_path / "s.sqlite", n=2, **SMALL)
    con = sqlite3.connect(path)
    con.execute("UPDATE meta SET value = '99' WHERE key = 'schema_version'")
    con.commit()
    con.close()
    with pytest.raises(InputError, match="schema version 99"):
        load_study(tmp_path)


def test_a_single_participant_cannot_be_analysed(tmp_path):
    write_study(tmp_path / "s.sqlite", n=1, **SMALL)
    with pytest.raises(InputError, match=r"1 participant with complete recorded trials \(P01\)"):
        load_study(tmp_path)


def test_two_participants_are_too_few_for_the_sphericity_test(tmp_path):
    write_study(tmp_path / "s.sqlite", n=2, **SMALL)
    with pytest.raises(InputError, match="needs at least 3"):
        load_study(tmp_path)


def _run(argv, capsys):
    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.fixture(scope="module")
def analyzed(study_dir, tmp_path_factory):
    """One `analyze --json` run over the shared synthetic study: (rc, stdout, stderr, out)."""
    out = tmp_path_factory.mktemp("rep") / "report"
    so, se = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(so), contextlib.redirect_stderr(se):
        rc = main(["analyze", str(study_dir), "--out", str(out), "--json"])
    return rc, so.getvalue(), se.getvalue(), out


def test_analyze_writes_the_report_folder_and_json(analyzed):
    rc, stdout, _, out = analyzed
    assert rc == 0
    res = json.loads(stdout)
    assert set(res) == {"n_participants", "excluded", "measures", "questionnaire"}
    assert res["n_participants"] == 5
    assert set(res["measures"]) == {"cost", "interaction_time", "smoothness"}
    for m in res["measures"].values():
        assert set(m) == {"anova", "simple_effects", "posthoc"}
        assert [a["effect"] for a in m["anova"]] == ["strategy", "task", "strategy:task"]
        assert all(set(a) == set(report.ANOVA_KEYS) for a in m["anova"])
    assert set(res["questionnaire"]) == {"learning", "predictability", "speed", "effort"}
    for q in res["questionnaire"].values():
        assert set(q) == {"alpha", "alpha_ci", "anova", "posthoc"}
        assert len(q["alpha_ci"]) == 2 and set(q["anova"]) == set(report.ANOVA_KEYS)
        assert [(p["A"], p["B"]) for p in q["posthoc"]] == [("lqrl", "share"), ("lqrl", "deform")]
    assert json.loads((out / "results.json").read_text()) == res
    for name in ("fig7", "fig8", "table1"):
        assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert "<svg" in (out / f"{name}.svg").read_text()
    trials = pd.read_csv(out / "trials.csv")
    assert list(trials.columns) == ["participant", "strategy", "task", "cost",
                                    "interaction_time", "smoothness", "final_parameter_error"]
    assert len(trials) == 45
    answers = pd.read_csv(out / "answers.csv")
    assert len(answers) == 120
    flipped = answers[answers["reverse"]]
    assert (flipped["scored"] == 8 - flipped["value"]).all()


def test_the_report_is_self_contained_and_says_the_data_are_synthetic(analyzed):
    _, _, stderr, out = analyzed
    assert "SYNTHETIC DATA" in stderr and "report.html" in stderr
    html = (out / "report.html").read_text()
    assert "SYNTHETIC DATA" in html
    assert html.count("<svg") >= 3  # the figures are inline
    for external in ("<script src", "<link", "src=\"http", "src='http", "<img src=\"fig"):
        assert external not in html
    assert "one-way repeated-measures ANOVAs of strategy within each task" in html
    assert "Cronbach" in html and "Holm" in html and "Mauchly" in html


def test_real_participants_data_are_not_called_synthetic(tmp_path, capsys):
    write_study(tmp_path / "s.sqlite", n=3, synthetic=False, **SMALL)
    rc, stdout, _ = _run(["analyze", str(tmp_path)], capsys)
    assert rc == 0 and "SYNTHETIC" not in stdout
    assert "Total cost: two-way RM-ANOVA" in stdout and "Questionnaire" in stdout
    assert "SYNTHETIC" not in (tmp_path / "report" / "report.html").read_text()


@pytest.mark.parametrize("case", ["empty", "single", "out_is_a_file"])
def test_bad_data_exit_2_with_one_line_and_no_report(tmp_path, capsys, case):
    data = tmp_path / "data"
    data.mkdir()
    out = tmp_path / "rep"
    if case == "single":
        write_study(data / "s.sqlite", n=1, **SMALL)
    if case == "out_is_a_file":
        write_study(data / "s.sqlite", n=3, **SMALL)
        out.write_text("x")
    rc, stdout, stderr = _run(["analyze", str(data), "--out", str(out)], capsys)
    assert rc == 2
    assert len(stderr.strip().splitlines()) == 1 and "Traceback" not in stderr
    assert stderr.startswith("lqrl-study: error: ")
    assert not (out.is_dir() and any(out.iterdir()))


def test_fig8_marks_exactly_the_significant_pairs(study_dir):
    study = load_study(study_dir)
    res = pipeline.analyze(study)
    fig = figures.fig8(res.descriptives, res.measures, res.strategies, res.tasks)
    for ax, m in zip(fig.axes, pipeline.ANOVA_MEASURES, strict=True):
        stars = [t for t in ax.texts if t.get_text() == "*"]
        posthoc = res.measures[m].posthoc
        expected = int(posthoc.loc[posthoc["task"] != "all", "significant"].sum())
        assert expected > 0 and len(stars) == expected


def test_parallel_and_serial_measures_agree(study_dir, monkeypatch):
    from analysis import load
    parallel = load_study(study_dir).trials  # 45 trials: over the worker processes
    monkeypatch.setattr(load, "PARALLEL_FROM", 10_000)
    serial = load_study(study_dir).trials
    pd.testing.assert_frame_equal(parallel, serial)


def test_fig8_without_an_interaction_marks_the_overall_comparisons():
    from test_an_stats import _study_like

    df = _study_like(interaction=False)
    strategies, tasks = ["share", "deform", "lqrl"], ["global", "local", "timing"]
    measures = {m: pipeline.stats.analyze_measure(df.rename(columns={"cost": m}), m,
                                                  factor_levels=strategies, by_levels=tasks)
                for m in pipeline.ANOVA_MEASURES}
    desc = pipeline.descriptives(df.assign(final_parameter_error=0.0, interaction_time=df.cost,
                                           smoothness=df.cost), strategies, tasks)
    fig = figures.fig8(desc, measures, strategies, tasks)
    for ax in fig.axes:
        assert not [t for t in ax.texts if t.get_text() == "*"]  # no per-task brackets
        (note,) = [t.get_text() for t in ax.texts if t.get_text().startswith("(all tasks)")]
        assert "LQR+L vs Share*" in note


def test_a_rerun_without_questionnaire_removes_the_old_table(tmp_path, capsys):
    write_study(tmp_path / "s.sqlite", n=3, **SMALL)
    assert _run(["analyze", str(tmp_path)], capsys)[0] == 0
    assert (tmp_path / "report" / "table1.png").exists()
    con = sqlite3.connect(tmp_path / "s.sqlite")  # the same study without its answers
    con.execute("DELETE FROM answers")
    con.commit()
    con.close()
    rc, stdout, _ = _run(["analyze", str(tmp_path)], capsys)
    assert rc == 0 and "questionnaire not analysed" in stdout
    assert not (tmp_path / "report" / "table1.png").exists()
    assert json.loads((tmp_path / "report" / "results.json").read_text())["questionnaire"] == {}


def test_descriptives_are_one_tidy_row_per_measure_task_and_strategy():
    from test_an_stats import _study_like

    df = _study_like()
    for m in ("interaction_time", "smoothness", "final_parameter_error"):
        df[m] = df["cost"] * 2
    strategies, tasks = ["lqrl", "share", "deform"], ["timing", "global", "local"]
    d = pipeline.descriptives(df, strategies, tasks)
    assert list(d.columns) == ["measure", "task", "strategy", "mean", "sd", "sem", "n"]
    assert len(d) == 4 * 3 * 3
    assert d[["task", "strategy"]].iloc[:3].values.tolist() == [
        ["timing", "lqrl"], ["timing", "share"], ["timing", "deform"]]
    row = d[(d.measure == "smoothness") & (d.task == "local") & (d.strategy == "share")].iloc[0]
    cell = df[(df.task == "local") & (df.strategy == "share")]["smoothness"]
    assert row["mean"] == pytest.approx(cell.mean()) and row["sd"] == pytest.approx(cell.std())
    assert row["sem"] == pytest.approx(cell.std() / np.sqrt(12)) and row["n"] == 12
