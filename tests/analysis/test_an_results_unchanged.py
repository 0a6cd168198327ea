"""results.json is the same as before the statistics returned DataFrames (others script
against its keys and values).

The reference, data/results_before_frames.json, was written by the analysis at commit a6241a4
(dicts and lists throughout): results.json of ``write_study(n=5, seed=1)`` (the ``study_dir``
fixture), and ``report.results_json`` of the branches that study does not take (no
interaction; two strategies with identical values; the questionnaire of ``_answers``).
"""

import contextlib
import io
import json
from pathlib import Path

import pytest
from test_an_stats import _answers, _study_like

from analysis import report, stats
from app.cli.main import main

REFERENCE = json.loads((Path(__file__).parent / "data" / "results_before_frames.json")
                       .read_text())


def _same(new, old, where="results.json"):
    """Equal keys in the same order, equal types, equal strings and flags, floats to 1e-12."""
    assert type(new) is type(old), f"{where}: {type(new).__name__} vs {type(old).__name__}"
    if isinstance(old, dict):
        assert list(new) == list(old), f"{where}: keys {list(new)} vs {list(old)}"
        for k in old:
            _same(new[k], old[k], f"{where}.{k}")
    elif isinstance(old, list):
        assert len(new) == len(old), f"{where}: {len(new)} items vs {len(old)}"
        for k, (a, b) in enumerate(zip(new, old, strict=True)):
            _same(a, b, f"{where}[{k}]")
    elif isinstance(old, float):
        assert new == pytest.approx(old, rel=1e-12, abs=1e-15), where
    else:
        assert new == old, where


def test_results_json_of_a_synthetic_study_is_unchanged(study_dir, tmp_path):
    out = tmp_path / "report"
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert main(["analyze", str(study_dir), "--out", str(out), "--json"]) == 0
    _same(json.loads((out / "results.json").read_text()), REFERENCE["study_results_json"])


def test_results_json_of_the_other_branches_is_unchanged():
    ties = _study_like(seed=2)
    ties.loc[ties.strategy == "deform", "cost"] = (
        ties.loc[ties.strategy == "share", "cost"].to_numpy())
    measures = {"no_interaction": _study_like(interaction=False), "ties": ties}
    q = stats.questionnaire(_answers(), {"learning": ["learned", "not_learned"]},
                            strategies=["share", "deform", "lqrl"])
    new = {"n_participants": 12, "excluded": [],
           "measures": {k: report.measure_json(stats.analyze_measure(d, "cost"))
                        for k, d in measures.items()},
           "questionnaire": report.questionnaire_json(q)}
    _same(json.loads(report.dumps(new)), REFERENCE["branches_results_json"])
