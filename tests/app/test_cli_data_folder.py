"""A data folder takes one writing process, and bad --data places or sizes are one line, exit 2:
what a person running two commands, or mistyping a path or a number, sees."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
from app_helpers import free_port

from study.folder_lock import LOCK_NAME, FolderLock

ROOT = Path(__file__).resolve().parents[2]



def _cli(*args):
    return subprocess.run([sys.executable, "-m", "app.cli.main", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


def _serve(data):
    return _cli("serve", "--data", str(data), "--console-port", str(free_port()),
                "--participant-port", str(free_port()))


def _one_line(r) -> str:
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
    return r.stderr


@pytest.mark.parametrize("command", [
    _serve,
    lambda data: _cli("simulate", "study", "--participants", "1", "--data", str(data)),
])
def test_a_folder_in_use_refuses_a_second_writer_naming_the_first(tmp_path, command):
    data = tmp_path / "data"
    with FolderLock.acquire(data, "lqrl-study serve"):
        err = _one_line(command(data))
        assert f"{data}/ is in use by lqrl-study serve (pid {os.getpid()}, since " in err
        assert "stop it or use another --data" in err
        assert sorted(p.name for p in data.iterdir()) == [LOCK_NAME]  # nothing else written


@pytest.mark.parametrize("where, says", [
    ("missing/data", "does not exist"),
    ("a-file/data", "is a file, not a folder"),
])
def test_serve_with_a_bad_data_parent_is_one_line_and_writes_nothing(tmp_path, where, says):
    (tmp_path / "a-file").write_text("not a folder")
    err = _one_line(_serve(tmp_path / where))
    assert "--data" in err and says in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]


def test_a_huge_participant_count_is_refused_with_the_bound(tmp_path):
    err = _one_line(_cli("simulate", "study", "--participants", "99999999999999999999",
                         "--data", str(tmp_path / "data")))
    assert "--participants" in err and "at most 1000" in err
    assert not (tmp_path / "data").exists()


def test_serve_on_a_read_only_place_is_one_line(tmp_path):
    place = tmp_path / "ro"
    place.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(place)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        err = _one_line(_serve(place))
        assert "--data" in err and "Read-only file system" in err
        err = _one_line(_serve(place / "data"))
        assert "cannot create it (Read-only file system)" in err
    finally:
        subprocess.run(["umount", str(place)], check=True)
