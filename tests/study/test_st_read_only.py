"""Reading a study (analysis, export) writes nothing beside it: no -wal or -shm file appears,
whether it was closed cleanly, is being written, or is a log copied without its index."""

import shutil

from study.session import SessionManager
from study.store import Store


def _names(folder):
    return sorted(p.name for p in folder.iterdir())


def test_a_closed_study_is_read_without_creating_wal_or_shm(study):
    path = study.path
    SessionManager(study).register("P01")
    study.close()
    before = (_names(path.parent), path.read_bytes())
    with Store(path, readonly=True) as ro:
        assert ro.participants()["participant"].tolist() == ["P01"]
    assert (_names(path.parent), path.read_bytes()) == before


def test_a_study_being_written_is_read_up_to_its_last_commit(study):
    SessionManager(study).register("P01")  # the writer stays open: its -wal and -shm exist
    before = _names(study.path.parent)
    with Store(study.path, readonly=True) as ro:
        assert ro.participants()["participant"].tolist() == ["P01"]
    assert _names(study.path.parent) == before


def test_a_log_copied_without_its_index_is_read_whole_and_left_as_it_was(study, tmp_path):
    SessionManager(study).register("P01")
    copy = tmp_path / "copied"
    copy.mkdir()
    shutil.copyfile(study.path, copy / "s.sqlite")  # as a crash (or a careless copy) leaves it
    shutil.copyfile(f"{study.path}-wal", copy / "s.sqlite-wal")
    before = {p: (copy / p).read_bytes() for p in _names(copy)}
    with Store(copy / "s.sqlite", readonly=True) as ro:  # P01 is only in the log
        assert ro.participants()["participant"].tolist() == ["P01"]
    assert {p: (copy / p).read_bytes() for p in _names(copy)} == before
