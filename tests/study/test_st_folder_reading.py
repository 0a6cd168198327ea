"""Reading a data folder (issues 29.4, 29.7): what is not a regular file is named, never opened
(a FIFO would block the read forever); a folder that cannot be read says so; a folder of many
damaged files names a few and counts the rest, in one short line."""

import os

import pytest

from lqrl.errors import InputError
from study.store import NAMED_DAMAGED, find_studies, scan_folder


def test_a_fifo_named_like_a_study_is_refused_not_read(tmp_path):
    os.mkfifo(tmp_path / "pipe.sqlite")
    (tmp_path / "dir.sqlite").mkdir()
    scan = scan_folder(tmp_path)  # returns: nothing opened the FIFO
    assert {p.name: why for p, why in scan.damaged} == {
        "dir.sqlite": "not a regular file: a pipe, device or folder",
        "pipe.sqlite": "not a regular file: a pipe, device or folder"}
    with pytest.raises(InputError, match="pipe.sqlite .not a regular file"):
        find_studies(tmp_path)


def test_a_thousand_damaged_files_are_one_short_line(tmp_path):
    for k in range(1000):
        (tmp_path / f"broken-{k:04d}.sqlite").write_bytes(b"not a database")
    with pytest.raises(InputError) as err:
        find_studies(tmp_path)
    msg = str(err.value)
    assert "1000 damaged study files" in msg and f"and {1000 - NAMED_DAMAGED} more" in msg
    assert "broken-0000.sqlite" in msg and "broken-0999.sqlite" not in msg
    assert "\n" not in msg and len(msg) < 500


def test_one_damaged_file_is_named(tmp_path):
    (tmp_path / "junk.sqlite").write_bytes(b"x" * 200)
    with pytest.raises(InputError, match=r"a damaged study file: junk.sqlite \(not an SQLite"):
        find_studies(tmp_path)


def test_a_folder_that_cannot_be_read_says_so(tmp_path, monkeypatch):
    folder = tmp_path / "locked"
    folder.mkdir()

    def refuse(path):  # what mode 000 does to anyone but root (the tests may run as root)
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr(os, "scandir", refuse)
    with pytest.raises(InputError, match="locked: the folder cannot be read .Permission denied"):
        find_studies(folder)


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads a folder of mode 000")
def test_a_folder_of_mode_000_cannot_be_read(tmp_path):
    folder = tmp_path / "locked"
    folder.mkdir()
    folder.chmod(0)
    try:
        with pytest.raises(InputError, match="the folder cannot be read"):
            find_studies(folder)
    finally:
        folder.chmod(0o700)
