"""``export --format parquet`` writes the tables with the CSV's columns and dtypes, and every
exported column (CSV, Parquet, LSL) is described by the one codebook (issue 26)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from app_helpers import short_protocol

from app.cli.main import main
from app.lab import lsl
from hardware.robots.sim import LinearJoints
from person.models import ActualParticipant
from study.codebook import SAMPLE_FLAGS, codebook, plot_label, sample_columns
from study.protocol import load_protocol
from study.session import InProcessRunner, SessionManager
from study.store import Store

TABLES = ("trials", "attempts", "answers", "participants", "events")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """One participant's familiarisation and first recorded trial, exported as CSV and as
    Parquet."""
    root = tmp_path_factory.mktemp("parquet")
    protocol = load_protocol(short_protocol(root, duration=1.0))
    runner = InProcessRunner(lambda: LinearJoints(protocol.inertia, protocol.damping),
                             ActualParticipant(np.ones(3)))
    with Store(root / "data" / "lqrl-study.sqlite", create=True, protocol=protocol,
               durable=False) as store:
        sm = SessionManager(store, runner)
        sm.register("P01")
        while sm.state != "recorded":
            sm.run_trial(poll_interval=0)
        sm.run_trial(poll_interval=0)
    assert main(["export", str(root / "data"), "--out", str(root / "csv")]) == 0
    assert main(["export", str(root / "data"), "--out", str(root / "pq", ),
                 "--format", "parquet"]) == 0
    return root / "csv" / "lqrl-study", root / "pq" / "lqrl-study"


def test_parquet_has_the_csvs_columns_and_dtypes(exported):
    csv, parquet = exported
    for name in TABLES:
        a = pd.read_csv(csv / f"{name}.csv")
        b = pd.read_parquet(parquet / f"{name}.parquet")
        if name == "trials":  # each names its own samples files
            b["samples_file"] = b["samples_file"].str.replace(".parquet", ".csv")
        pd.testing.assert_frame_equal(a, b, check_exact=False, rtol=1e-9)
    trials = pd.read_parquet(parquet / "trials.parquet")
    assert len(trials) == 1 and trials["samples_file"].iloc[0].endswith(".parquet")
    (sample_csv,) = (csv / "samples").iterdir()
    b = pd.read_parquet(parquet / "samples" / sample_csv.name.replace(".csv", ".parquet"))
    flags = {name for name, _, _ in SAMPLE_FLAGS}
    assert {c: str(t) for c, t in b.dtypes.items()} == {
        c: "int64" if c in flags else "float64" for c in b.columns}
    # the CSV's numbers, read as the codebook types them (a column of whole numbers, such as
    # a velocity that stays 0, would otherwise be guessed int64 from its text)
    a = pd.read_csv(sample_csv, dtype=dict(b.dtypes))
    assert list(a.columns) == list(b.columns)
    pd.testing.assert_frame_equal(a, b, check_exact=False, rtol=1e-8)  # CSV: 9 digits


def test_every_exported_column_is_in_the_codebook_with_a_description(exported):
    for folder, ext in zip(exported, ("csv", "parquet"), strict=True):
        book = json.loads((folder / "codebook.json").read_text())
        assert set(book) == {*TABLES, "samples"}
        frames = {n: (pd.read_csv if ext == "csv" else pd.read_parquet)(folder / f"{n}.{ext}")
                  for n in TABLES}
        frames["samples"] = (pd.read_csv if ext == "csv" else pd.read_parquet)(
            next((folder / "samples").iterdir()))
        for name, frame in frames.items():
            assert list(frame.columns) == list(book[name]), name
            for col, entry in book[name].items():
                assert entry["Description"], (name, col)
        assert book["samples"]["u_h_PS"]["Units"] == "N·m"
        assert book["trials"]["strategy"]["Levels"] == {"lqrl": book["trials"]["strategy"][
            "Levels"]["lqrl"]}
        assert book["samples"]["ceded"]["Levels"] == {"0": "no", "1": "yes"}
    meta = pq.read_schema(exported[1] / "trials.parquet").metadata
    assert json.loads(meta[b"lqrl-study.codebook"])["task"]["Levels"]


def test_the_lsl_channels_and_review_legends_are_the_codebooks(exported):
    names = [label for label, _, _ in lsl.channels()]
    assert names == ["t", *(label for label, _, _ in sample_columns()), "flags"]
    units = {label: unit for label, unit, _ in lsl.channels()}
    book = codebook(load_protocol()).to_json()["samples"]
    for label in names[:-1]:
        assert units[label] == book[label]["Units"]
    assert plot_label("u_h_FE") == "u_h_FE (N·m)"
