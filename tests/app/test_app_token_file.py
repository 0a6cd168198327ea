"""``serve --console-token-file`` never overwrites a file and removes only the one it wrote.

A study file, the data folder's own study file or lock, a symlink (dangling or to a study file)
or a folder at the path is refused before anything starts, and left as it was; on stop, a
token file that something else has replaced is left alone and the terminal says so.
"""

import argparse
import os
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest
from app_helpers import ThreadProcess, free_port, short_protocol

from app.cli.serve import Served
from lqrl.errors import InputError

ROOT = Path(__file__).resolve().parents[2]


def _study_file(path: Path) -> bytes:
    con = sqlite3.connect(path)
    con.execute("CREATE TABLE trials (x)")
    con.commit()
    con.close()
    return path.read_bytes()


def _args(data: Path, token_file: Path, protocol: Path) -> argparse.Namespace:
    return argparse.Namespace(robot="twin", data=str(data), protocol=str(protocol),
                              console_port=free_port(), participant_port=free_port(),
                              participant_host="127.0.0.1", console_token_file=str(token_file))


def test_a_study_file_at_the_token_path_is_one_line_exit_2_and_kept_whole(tmp_path):
    study = tmp_path / "simulated-study-seed1.sqlite"
    data = _study_file(study)
    r = subprocess.run([sys.executable, "-m", "app.cli.main", "serve",
                        "--data", str(tmp_path / "d"),
                        "--console-port", str(free_port()), "--participant-port", str(free_port()),
                        "--console-token-file", str(study)],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "a study file is already there" in r.stderr and "never overwritten" in r.stderr
    assert study.read_bytes() == data
    assert not (tmp_path / "d").exists()  # nothing started: no data folder, no study file


@pytest.mark.parametrize("what", ["study file", "symlink to a study file", "dangling symlink",
                                  "folder", "in the data folder", "the data folder's lock"])
def test_anything_at_the_token_path_or_in_the_data_folder_is_refused_before_start(tmp_path,
                                                                                 what):
    data = tmp_path / "data"
    data.mkdir()
    path = tmp_path / "console.json"
    if what == "study file":
        _study_file(path)
    elif what == "symlink to a study file":
        _study_file(tmp_path / "s.sqlite")
        path.symlink_to(tmp_path / "s.sqlite")
    elif what == "dangling symlink":
        path.symlink_to(tmp_path / "nowhere.json")
    elif what == "folder":
        path.mkdir()
    elif what == "in the data folder":
        path = data / "console.json"
    else:
        path = data / ".lqrl-study.lock"
    protocol = short_protocol(tmp_path)
    before = sorted((p.name, os.path.islink(p)) for p in tmp_path.rglob("*"))
    made: list[ThreadProcess] = []
    with pytest.raises(InputError, match="--console-token-file"):
        Served(_args(data, path, protocol), lambda: made.append(1))
    assert made == []  # no controller was started
    assert sorted((p.name, os.path.islink(p)) for p in tmp_path.rglob("*")) == before


def test_on_stop_serve_removes_its_own_token_file_and_leaves_a_replaced_one(tmp_path, capsys):
    protocol = short_protocol(tmp_path)
    path = tmp_path / "console.json"
    served = Served(_args(tmp_path / "d1", path, protocol), ThreadProcess)
    assert served.token in path.read_text()
    served.close()
    assert not path.exists()

    served = Served(_args(tmp_path / "d2", path, protocol), ThreadProcess)
    path.unlink()
    data = _study_file(path)  # someone put a study file there while serve ran
    served.close()
    assert path.read_bytes() == data
    err = capsys.readouterr().err
    assert "no longer the file serve wrote; left it alone" in err
    assert not list(tmp_path.glob(".console.json*"))  # no temporary file left either
