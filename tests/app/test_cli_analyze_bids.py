"""``analyze`` on a BIDS dataset writes its report into the dataset's derivative
(derivatives/lqrl-study/report/), not into the raw dataset's root, so the dataset stays valid
(issue 26); ``--out`` still puts it anywhere."""

from __future__ import annotations

import json

from test_cli_export_bids import (  # noqa: F401 - the fixtures
    VALIDATOR,
    errors_and_unexplained,
    simulated,
    validate,
)

from app.cli.main import main
from study import bids


def test_the_default_report_goes_into_the_derivative_and_the_dataset_stays_valid(
        simulated, capsys):  # noqa: F811
    dataset = simulated / "bids"
    before = sorted(p.name for p in dataset.iterdir())
    assert main(["analyze", str(dataset), "--json"]) == 0
    results = json.loads(capsys.readouterr().out)
    report = dataset / bids.REPORT
    assert json.loads((report / "results.json").read_text()) == results
    assert (report / "report.html").is_file()
    assert sorted(p.name for p in dataset.iterdir()) == before  # nothing new at the root
    if VALIDATOR.exists():
        errors, unexplained = errors_and_unexplained(validate(dataset))
        assert errors == [] and unexplained == set()
    assert main(["analyze", str(dataset), "--json"]) == 0  # and again, over its own report


def test_out_still_puts_the_report_anywhere(simulated, tmp_path, capsys):  # noqa: F811
    assert main(["analyze", str(simulated / "bids"), "--out", str(tmp_path / "r")]) == 0
    assert (tmp_path / "r" / "results.json").is_file()


def test_a_study_folder_keeps_its_report_folder(simulated, capsys):  # noqa: F811
    assert main(["analyze", str(simulated / "data")]) == 0
    assert (simulated / "data" / "report" / "results.json").is_file()
