"""Demographics and the robot in what ``export`` writes (issue 26): participants.tsv/.json of
the BIDS dataset (with the validator's 0 errors), the tidy participants table in CSV and Parquet
with its codebook entries, ``tracksys-<robot>`` naming the robot each trial ran on, and a study
file of schema 1 (no demographics, no robot) exported as it is."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from app_helpers import short_protocol
from test_cli_export_bids import VALIDATOR, errors_and_unexplained, validate

from app.cli.main import main
from hardware.robots.sim import LinearJoints
from person.models import ActualParticipant
from study.protocol import load_protocol
from study.session import InProcessRunner, SessionManager
from study.store import Store

V1 = Path(__file__).parents[1] / "study" / "data" / "schema-1.sqlite"
ANSWERS = {"P01": {"age_range": "25-29", "sex": "female", "handedness": "right",
                   "hand_used": "right", "technical_background": "yes"},
           "P02": {"age_range": "18-24", "sex": "prefer not to say", "handedness": "left"}}


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """P01 (on the twin) and P02 (on the linear plant) registered with their answers, each with
    their first trial; exported as BIDS, CSV and Parquet."""
    root = tmp_path_factory.mktemp("demographics")
    protocol = load_protocol(short_protocol(root, duration=0.5, ramp=0.1))
    with Store(root / "data" / "lqrl-study.sqlite", create=True, protocol=protocol,
               durable=False) as store:
        for code, robot in (("P01", "twin"), ("P02", "linear")):
            runner = InProcessRunner(lambda: LinearJoints(protocol.inertia, protocol.damping),
                                     ActualParticipant(np.ones(3)))
            sm = SessionManager(store, runner, robot=robot)
            sm.register(code, demographics=ANSWERS[code])
            sm.run_trial(poll_interval=0)
    for argv in (["--bids", str(root / "bids")], ["--out", str(root / "csv")],
                 ["--out", str(root / "parquet"), "--format", "parquet"]):
        assert main(["export", str(root / "data"), *argv]) == 0
    return root


def test_participants_tsv_holds_the_answers_and_its_sidecar_their_levels(exported):
    people = pd.read_csv(exported / "bids" / "participants.tsv", sep="\t", dtype=str,
                         keep_default_na=False)
    assert list(people.columns[-5:]) == ["age_range", "sex", "handedness", "hand_used",
                                         "technical_background"]
    p1, p2 = people.to_dict("records")
    assert {k: p1[k] for k in ANSWERS["P01"]} == ANSWERS["P01"]
    assert (p2["sex"], p2["handedness"], p2["hand_used"]) == ("n/a", "left", "n/a")
    side = json.loads((exported / "bids" / "participants.json").read_text())
    assert side["sex"]["Levels"] == {"female": "female", "male": "male", "other": "other"}
    assert "Age range" in side["age_range"]["Description"]
    assert set(side) == set(people.columns)


@pytest.mark.skipif(not VALIDATOR.exists(), reason="needs bids-validator-deno (test extras)")
def test_the_dataset_with_demographics_and_robots_has_0_errors(exported):
    errors, unexplained = errors_and_unexplained(validate(exported / "bids"))
    assert errors == [] and unexplained == set()


def test_tracksys_names_the_robot_each_trial_ran_on(exported):
    for sub, robot in (("P01", "twin"), ("P02", "linear")):
        motion = sorted((exported / "bids" / f"sub-{sub}" / "motion").glob("*_motion.tsv"))
        assert motion and all(f"_tracksys-{robot}_" in p.name for p in motion)
        side = json.loads(motion[0].with_suffix(".json").read_text())
        assert ("twin" in side["TrackingSystemName"]) == (robot == "twin")
        scans = pd.read_csv(exported / "bids" / f"sub-{sub}" / f"sub-{sub}_scans.tsv", sep="\t")
        assert set(scans["robot"]) == {robot}
        events = sorted((exported / "bids" / f"sub-{sub}" / "motion").glob("*_events.tsv"))
        assert len(events) == len(motion) and all("tracksys" not in p.name for p in events)


def test_the_tidy_participants_table_and_its_codebook_entries(exported):
    csv = pd.read_csv(exported / "csv" / "lqrl-study" / "participants.csv")
    parquet = pq.read_table(exported / "parquet" / "lqrl-study" / "participants.parquet")
    for table in (csv, parquet.to_pandas()):
        assert table["sex"].tolist()[0] == "female" and pd.isna(table["sex"].tolist()[1])
        assert table["age_range"].tolist() == ["25-29", "18-24"]
    book = json.loads((exported / "csv" / "lqrl-study" / "codebook.json").read_text())
    assert set(book["participants"]) == set(csv.columns)
    assert book["participants"]["hand_used"]["Levels"] == {"right": "right", "left": "left"}
    assert set(book["attempts"]["robot"]["Levels"]) >= {"twin", "openwrist", "linear"}
    attempts = pd.read_csv(exported / "csv" / "lqrl-study" / "attempts.csv")
    assert attempts["robot"].tolist() == ["twin", "linear"]


def test_a_schema_1_study_file_exports_as_it_is_with_its_robot_unknown(tmp_path):
    (tmp_path / "data").mkdir()
    shutil.copyfile(V1, tmp_path / "data" / "old.sqlite")
    before = (tmp_path / "data" / "old.sqlite").read_bytes()
    assert main(["export", str(tmp_path / "data"), "--bids", str(tmp_path / "bids")]) == 0
    assert main(["export", str(tmp_path / "data"), "--out", str(tmp_path / "csv")]) == 0
    assert (tmp_path / "data" / "old.sqlite").read_bytes() == before  # read, not migrated
    motion = sorted((tmp_path / "bids").glob("sub-*/motion/*_motion.tsv"))
    assert motion and all("_tracksys-unknown_" in p.name for p in motion)
    people = pd.read_csv(tmp_path / "bids" / "participants.tsv", sep="\t")
    assert list(people.columns) == ["participant_id", "code", "number", "synthetic"]
    if VALIDATOR.exists():
        errors, unexplained = errors_and_unexplained(validate(tmp_path / "bids"))
        assert errors == [] and unexplained == set()
