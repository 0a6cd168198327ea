"""The study file: what it refuses to open, what it records, and that opening writes nothing."""

import sqlite3

import pytest
from st_helpers import tiny_dict, to_toml

from app.cli.main import main
from lqrl.errors import InputError
from study.store import SCHEMA_VERSION, Store, find_studies, scan_folder


def test_a_new_study_is_wal_with_a_schema_version_and_its_protocol(study, tiny_protocol):
    con = sqlite3.connect(study.path)
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert con.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
    con.close()
    assert study.schema_version == SCHEMA_VERSION
    assert study.protocol().fingerprint == tiny_protocol.fingerprint
    assert find_studies(study.path.parent) == [study.path]


def test_other_files_are_not_studies_and_are_left_alone(tmp_path):
    other = tmp_path / "other.sqlite"
    con = sqlite3.connect(other)
    con.execute("CREATE TABLE t (x)")
    con.commit()
    con.close()
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"\x00" * 100)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    for path, match in [(other, "not an lqrl-study"), (junk, "not a study file"),
                        (tmp_path / "none.sqlite", "no study file"), (tmp_path, "folder")]:
        with pytest.raises(InputError, match=match):
            Store(path)
    with pytest.raises(InputError, match=r"damaged study file: junk.sqlite \(not an SQLite"):
        find_studies(tmp_path)
    scan = scan_folder(tmp_path)
    assert scan.foreign == [other] and scan.studies == []
    with pytest.raises(InputError, match="not a study folder"):
        scan.readable(skip_damaged=True)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


def test_a_study_of_another_schema_version_is_refused(study):
    study._write([("UPDATE meta SET value = '99' WHERE key = 'schema_version'", ())])
    path = study.path
    study.close()
    with pytest.raises(InputError, match="schema version 99"):
        Store(path)


def test_simulate_with_a_bad_protocol_is_exit_2_and_writes_nothing(tmp_path, capsys):
    raw = tiny_dict()
    raw["tasks"]["global"]["theta0"] = [0.1]
    bad = tmp_path / "bad.toml"
    bad.write_text(to_toml(raw))
    data = tmp_path / "data"
    assert main(["simulate", "study", "--participants", "1", "--protocol", str(bad),
                 "--data", str(data)]) == 2
    err = capsys.readouterr().err.strip()
    assert "bad.toml" in err and "tasks.global.theta0" in err and "\n" not in err
    assert not data.exists()


def test_a_trial_started_twice_adds_no_attempt(study):
    from study.session import SessionManager

    sm = SessionManager(study)
    sm.register("P20")
    sm.start_trial()
    with pytest.raises(InputError, match="already running"):
        sm.start_trial()
    assert len(study.trials()) == 1


def test_a_study_opened_read_only_reads_and_never_writes(study):
    path = study.path
    study.close()
    before = path.read_bytes()
    with Store(path, readonly=True) as ro:
        assert ro.schema_version == SCHEMA_VERSION
        ro.trials()
        with pytest.raises(sqlite3.OperationalError, match="readonly"):
            ro._con.execute("INSERT INTO meta VALUES ('x', 'y')")
    assert path.read_bytes() == before


def test_a_scratch_file_commits_without_waiting_for_the_disk_and_is_flushed_at_close(
        tmp_path, tiny_protocol, monkeypatch):
    import os

    import study.store as store_module

    flushed = []
    real_fsync = os.fsync

    def fsync(fd):
        flushed.append(os.readlink(f"/proc/self/fd/{fd}") if os.path.exists("/proc/self/fd")
                       else fd)
        real_fsync(fd)

    monkeypatch.setattr(store_module.os, "fsync", fsync)
    path = tmp_path / "built.sqlite.partial"
    store = Store(path, create=True, protocol=tiny_protocol, durable=False, scratch=True)
    assert store._con.execute("PRAGMA synchronous").fetchone()[0] == 0  # OFF
    assert store._con.execute("PRAGMA journal_mode").fetchone()[0] == "memory"
    assert not flushed
    store.flush()  # on the way
    assert len(flushed) == 1 and str(flushed[0]).endswith("built.sqlite.partial")
    store.close()
    assert len(flushed) == 2 and str(flushed[1]).endswith("built.sqlite.partial")
    with Store(path, durable=True) as reopened:  # an ordinary study from then on
        assert reopened._con.execute("PRAGMA synchronous").fetchone()[0] == 2  # FULL
        assert reopened.integrity_check() == "ok"
        reopened.flush()  # its commits waited for the disk themselves
    assert len(flushed) == 2
