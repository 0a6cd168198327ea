"""A damaged study file (cut short, overwritten) is named as damaged and stops the analysis,
unless --skip-damaged; reading the folder leaves no -wal or -shm file in it (issue 11)."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from an_synthetic import write_study

from analysis.load import load_study
from lqrl.errors import InputError

ROOT = Path(__file__).resolve().parents[2]
SMALL = {"duration": 2.0, "fs": 100.0}


@pytest.fixture
def folder(tmp_path):
    """A good study of 3 participants beside a study cut short and a file of random bytes."""
    write_study(tmp_path / "good.sqlite", n=3, **SMALL)
    other = write_study(tmp_path / "other.sqlite", n=3, codes=["P07", "P08", "P09"], **SMALL)
    data = other.read_bytes()
    other.unlink()
    (tmp_path / "cut.sqlite").write_bytes(data[:len(data) // 2])
    noise = np.random.default_rng(0).integers(0, 256, 64 * 1024, dtype=np.uint8).tobytes()
    (tmp_path / "noise.sqlite").write_bytes(noise)
    return tmp_path


def _names(folder):
    return sorted(p.name for p in folder.iterdir())


def test_a_damaged_file_stops_the_analysis_and_is_named(folder):
    with pytest.raises(InputError) as err:
        load_study(folder)
    message = str(err.value)
    assert "damaged study files: cut.sqlite (" in message and "; noise.sqlite (not an SQLite" \
        in message and "--skip-damaged" in message and "\n" not in message
    assert _names(folder) == ["cut.sqlite", "good.sqlite", "noise.sqlite"]


def test_skip_damaged_analyses_the_others_and_says_which_were_skipped(folder):
    study = load_study(folder, skip_damaged=True)
    assert [f.name for f in study.files] == ["good.sqlite"]
    assert study.participants == ["P01", "P02", "P03"]
    damaged = [n for n in study.notes if "damaged" in n]
    assert [n.split(":")[0] for n in damaged] == ["cut.sqlite", "noise.sqlite"]
    assert _names(folder) == ["cut.sqlite", "good.sqlite", "noise.sqlite"]  # no -wal, -shm


def test_analyze_exits_2_on_a_damaged_file_and_0_with_skip_damaged(folder, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    cmd = [sys.executable, "-m", "app.cli.main", "analyze", str(folder), "--out", str(out)]
    refused = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert refused.returncode == 2 and refused.stderr.count("\n") == 1
    assert "damaged" in refused.stderr and "Traceback" not in refused.stderr
    assert list(out.iterdir()) == []
    skipped = subprocess.run(cmd + ["--skip-damaged"], cwd=ROOT, capture_output=True,
                             text=True, timeout=300)
    assert skipped.returncode == 0, skipped.stderr
    assert "cut.sqlite: damaged" in skipped.stdout and (out / "report.html").exists()
    assert _names(folder) == ["cut.sqlite", "good.sqlite", "noise.sqlite"]
