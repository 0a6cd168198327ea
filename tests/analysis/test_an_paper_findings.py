"""The study next to the paper (analysis.paper_findings): 18 findings and 3 interaction F."""

import math

import numpy as np
import pandas as pd
import pytest

from analysis import paper_findings, stats

TASKS, STRATEGIES = ["global", "local", "timing"], ["share", "deform", "lqrl"]


def _trials(effect, seed=0, n=12, noise=1.0) -> pd.DataFrame:
    """One row per participant × task × strategy; each measure is the person's level in the
    task, plus ``effect[(measure, task, strategy)]`` with its own noise where there is one (a
    strategy without an effect equals LQR+L exactly: no difference to find)."""
    rng = np.random.default_rng(seed)
    rows = []
    for p in range(n):
        for task in TASKS:
            level = {m: 50 + rng.normal(0, 1) for m in paper_findings.BETTER_SIGN}
            for s in STRATEGIES:
                values = {}
                for m in paper_findings.BETTER_SIGN:
                    e = effect.get((m, task, s), 0.0)
                    values[m] = level[m] + (e + rng.normal(0, noise) if e else 0.0)
                rows.append({"participant": f"P{p}", "task": task, "strategy": s, **values})
    return pd.DataFrame(rows)


def _analyse(trials):
    return {m: stats.analyze_measure(trials, m, "strategy", "task", "participant",
                                     factor_levels=STRATEGIES, by_levels=TASKS)
            for m in paper_findings.BETTER_SIGN}


def _like_the_paper(size=6.0):
    """LQR+L better (lower, or higher SPARC) where the paper found it, equal elsewhere."""
    effect = {}
    for (m, task, other), (paper, _) in paper_findings.PAPER_FINDINGS.items():
        if paper == "better":
            effect[(m, task, other)] = -paper_findings.BETTER_SIGN[m] * size
    return effect


def test_a_study_like_the_papers_reproduces_all_18_findings():
    cmp = paper_findings.compare(_analyse(_trials(_like_the_paper())))
    assert len(cmp.findings) == 18 and cmp.reproduced == 18 and cmp.reversed == 0
    assert all(i.significant for i in cmp.interactions)
    j = cmp.to_json()
    assert j["reproduced"] == 18 and j["of"] == 18 and len(j["interactions"]) == 3


def test_a_significant_opposite_result_is_reversed_and_a_missed_one_not_reproduced():
    effect = _like_the_paper()
    effect[("cost", "local", "share")] = -6.0  # Share lower cost: LQR+L significantly worse
    effect.pop(("smoothness", "global", "deform"))  # no difference where the paper had one
    cmp = paper_findings.compare(_analyse(_trials(effect)))
    by = {(f.measure, f.task, f.other): f for f in cmp.findings}
    assert by[("cost", "local", "share")].observed == "worse"
    assert by[("cost", "local", "share")].reversed
    assert by[("smoothness", "global", "deform")].observed == "n.s."
    assert not by[("smoothness", "global", "deform")].reproduced
    assert cmp.reproduced == 16 and cmp.reversed == 1


def test_smoothness_is_better_when_sparc_is_higher():
    effect = _like_the_paper()
    cmp = paper_findings.compare(_analyse(_trials(effect)))
    f = next(f for f in cmp.findings if f.measure == "smoothness" and f.task == "global")
    assert f.mean_lqrl > f.mean_other and f.observed == "better"


def test_without_an_interaction_there_are_no_simple_effects_to_compare():
    # LQR+L better by the same amount in every task: a main effect, no interaction
    effect = {(m, task, other): -paper_findings.BETTER_SIGN[m] * 6.0
              for m in paper_findings.BETTER_SIGN for task in TASKS
              for other in ("share", "deform")}
    cmp = paper_findings.compare(_analyse(_trials(effect)))
    assert not any(i.significant or i.reproduced for i in cmp.interactions)
    assert {f.observed for f in cmp.findings} == {"no simple effects"} and cmp.reproduced == 0


@pytest.mark.parametrize("F, ok", [(21.6, True), (10.9, True), (43.1, True), (10.7, False),
                                   (43.3, False)])
def test_an_interaction_f_is_reproduced_within_a_factor_of_two(F, ok):
    assert paper_findings.InteractionF("cost", 21.6, F, 1e-6).reproduced is ok
    assert paper_findings.InteractionF("cost", 21.6, 21.6, 0.2).reproduced is False


def test_the_comparison_needs_the_papers_strategies_and_tasks():
    assert paper_findings.applies(STRATEGIES, TASKS) is None
    assert "timing" in paper_findings.applies(STRATEGIES, ["global", "local"])


def test_analyze_paper_puts_the_comparison_in_results_json_the_report_and_the_terminal(
        study_dir, tmp_path, capsys):
    import json

    from app.cli.main import main

    out = tmp_path / "report"
    assert main(["analyze", str(study_dir), "--out", str(out), "--json", "--paper"]) == 0
    captured = capsys.readouterr()
    paper = json.loads(captured.out)["paper"]
    assert paper["of"] == 18 and len(paper["findings"]) == 18 and len(paper["interactions"]) == 3
    assert "next to the paper:" in captured.err
    assert json.loads((out / "results.json").read_text())["paper"] == paper
    assert "Next to the paper (Section 7.5)" in (out / "report.html").read_text()
    assert main(["analyze", str(study_dir), "--out", str(tmp_path / "plain"), "--json"]) == 0
    assert "paper" not in json.loads(capsys.readouterr().out)  # only when asked


def test_the_chance_of_an_F_within_the_factor_is_that_of_a_study_with_the_papers_effect():
    # 12 participants with the paper's effects: the non-central F of λ = 4 (F - 1)
    cost = paper_findings.InteractionF("cost", 21.6, 30.0, 1e-6)
    smooth = paper_findings.InteractionF("smoothness", 8.33, 30.0, 1e-6)
    (sig_c, within_c), (sig_s, within_s) = cost.chances(), smooth.chances()
    assert within_c == pytest.approx(0.975, abs=0.005) and sig_c > 0.999
    assert within_s == pytest.approx(0.906, abs=0.005) and 0.98 < sig_s < 1.0
    # more participants: a larger effect to detect, F further from the paper's 12-person F
    big = paper_findings.InteractionF("smoothness", 8.33, 30.0, 1e-6, df1=4, df2=4 * 47)
    assert big.chances()[0] > sig_s and big.chances()[1] < within_s
    assert all(math.isnan(c) for c in
               paper_findings.InteractionF("cost", 21.6, 1.0, 0.5, df1=0, df2=0).chances())
