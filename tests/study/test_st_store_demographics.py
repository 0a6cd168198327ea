"""Schema 2: demographics with the participant, the robot with each trial, and the migration of
a file written by schema 1 (``data/schema-1.sqlite``: made by lqrl-study at commit fcd062b, the
last to write schema 1, from the tiny protocol without demographics: P01 with two complete
trials on the linear plant, S02 simulated)."""

import shutil
import sqlite3
from pathlib import Path

import pytest

from lqrl.errors import InputError
from study.session import SessionManager
from study.store import SCHEMA_VERSION, Store

V1 = Path(__file__).with_name("data") / "schema-1.sqlite"


def test_answers_are_stored_with_the_participant_and_read_one_column_per_field(study):
    study.add_participant("P01", demographics={"age_range": "25-29", "sex": "female",
                                               "handedness": "prefer not to say"})
    study.add_participant("P02", demographics={"sex": None, "hand_used": "left"})
    study.add_participant("S03", synthetic=True)
    people = study.participants().set_index("participant")
    fields = [d.name for d in study.protocol().demographics]
    assert list(people.columns[-len(fields):]) == fields
    assert people.loc["P01", "age_range"] == "25-29" and people.loc["P01", "sex"] == "female"
    assert people.loc["P01", "handedness"] is None  # prefer not to say: missing
    assert people.loc["P02", "sex"] is None and people.loc["P02", "hand_used"] == "left"
    assert people.loc["S03", fields].isna().all()
    rows = study._q("SELECT field, value FROM demographics d JOIN participants p "
                    "USING (participant_id) WHERE code = 'P01' ORDER BY field").fetchall()
    assert rows == [("age_range", "25-29"), ("handedness", None), ("sex", "female")]


@pytest.mark.parametrize("answers, what", [
    ({"sex": "f"}, "Sex (sex): 'f' is not one of its choices: female, male, other or prefer"),
    ({"age_range": 27}, "Age range (age_range): 27 is not one of its choices"),
    ({"name": "Ada"}, "unknown demographic field 'name'"),
    ({"sex": "x\ny"}, "'x\\ny' is not one of"),
])
def test_an_answer_that_is_not_a_choice_is_refused_and_nothing_is_stored(study, answers, what):
    with pytest.raises(InputError) as err:
        study.add_participant("P01", demographics=answers)
    assert what in str(err.value) and "\n" not in str(err.value)
    assert study.participants().empty
    assert study._q("SELECT COUNT(*) FROM demographics").fetchone()[0] == 0


def test_register_passes_the_answers_and_each_trial_records_its_robot(study, runner):
    sm = SessionManager(study, runner, robot="twin")
    sm.register("P07", demographics={"sex": "male"})
    sm.start_trial()
    sm.poll()
    assert study.participants()["sex"].tolist() == ["male"]
    assert study.trials()["robot"].tolist() == ["twin"]
    told = SessionManager(study, synthetic=True, robot="linear")
    told.register("S08")
    told.start_trial()
    assert study.trials()["robot"].tolist() == ["twin", "linear"]


def test_a_schema_1_file_is_read_as_it_is_read_only(tmp_path):
    path = tmp_path / "old.sqlite"
    shutil.copyfile(V1, path)
    before = path.read_bytes()
    with Store(path, readonly=True) as old:
        assert old.schema_version == 1 and old.protocol().demographics == ()
        assert old.trials()["robot"].isna().all() and len(old.trials()) == 2
        assert list(old.participants()["participant"]) == ["P01", "S02"]
    assert path.read_bytes() == before


def test_opening_a_schema_1_file_to_write_migrates_it_and_keeps_everything(tmp_path):
    path = tmp_path / "old.sqlite"
    shutil.copyfile(V1, path)
    with Store(path, readonly=True) as old:
        trials, people = old.trials(), old.participants()
        samples = [old.samples(t) for t in trials["trial_id"]]
    with Store(path) as store:
        assert store.schema_version == SCHEMA_VERSION
        assert store.trials().drop(columns="robot").equals(trials.drop(columns="robot"))
        assert store.participants().equals(people)
        for t, s in zip(trials["trial_id"], samples, strict=True):
            assert store.samples(t).tobytes() == s.tobytes()
        sm = SessionManager(store, synthetic=True, robot="twin")  # and it takes new trials
        sm.register("S03")
        sm.start_trial()
        assert store.trials()["robot"].fillna("unknown").tolist() == ["unknown", "unknown",
                                                                        "twin"]
    con = sqlite3.connect(path)
    meta = dict(con.execute("SELECT key, value FROM meta"))
    assert (meta["schema_version"], meta["migrated_from"]) == (str(SCHEMA_VERSION), "1")
    assert con.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
    assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    con.close()
    with Store(path) as again:  # once
        assert again.schema_version == SCHEMA_VERSION


def test_a_failed_migration_leaves_the_file_at_schema_1(tmp_path):
    path = tmp_path / "old.sqlite"
    shutil.copyfile(V1, path)
    con = sqlite3.connect(path)
    con.execute("CREATE TABLE demographics (x)")  # the migration's table is taken: it fails
    con.commit()
    con.close()
    with pytest.raises(sqlite3.OperationalError, match="already exists"):
        Store(path)
    con = sqlite3.connect(path)
    assert dict(con.execute("SELECT key, value FROM meta"))["schema_version"] == "1"
    assert "robot" not in [r[1] for r in con.execute("PRAGMA table_info(trials)")]
    con.close()
