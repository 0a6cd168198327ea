"""``lqrl-study export`` to a place it cannot write (missing, read-only, full) is one line,
exit 2, and leaves nothing behind; a good export appears whole (issue 11). The read-only and
full places are real tmpfs mounts (root only; skipped elsewhere)."""

import os
import stat
import subprocess

import numpy as np
import pytest
from app_helpers import short_protocol

from app.cli.main import main
from hardware.robots.sim import LinearJoints
from person.models import ActualParticipant
from study.protocol import load_protocol
from study.session import InProcessRunner, SessionManager
from study.store import Store


@pytest.fixture
def data(tmp_path):
    """A study folder with one participant's first recorded trial (1 s at 1 kHz: ~0.5 MB of
    CSV) and the training trials before it."""
    protocol = load_protocol(short_protocol(tmp_path, duration=1.0))
    folder = tmp_path / "data"
    runner = InProcessRunner(lambda: LinearJoints(protocol.inertia, protocol.damping),
                             ActualParticipant(np.ones(3)))
    with Store(folder / "lqrl-study.sqlite", create=True, protocol=protocol,
               durable=False) as store:
        sm = SessionManager(store, runner)
        sm.register("P01")
        while sm.state != "recorded":  # the training trials first
            sm.run_trial(poll_interval=0)
        sm.run_trial(poll_interval=0)
    return folder


@pytest.fixture
def tmpfs(tmp_path):
    mounted = []

    def mount(name: str, options: str):
        where = tmp_path / name
        where.mkdir()
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(where)],
                           capture_output=True)
        if r.returncode != 0:
            pytest.skip("cannot mount a tmpfs here (needs root)")
        mounted.append(where)
        return where

    yield mount
    for where in mounted:
        subprocess.run(["umount", str(where)], check=True)


def _refused(capsys, argv) -> str:
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1
    return captured.err


def test_export_appears_whole_with_the_usual_permissions_and_replaces_an_old_one(data, capsys):
    assert main(["export", str(data)]) == 0
    export = data / "export"
    assert [p.name for p in export.iterdir()] == ["lqrl-study"]
    assert stat.S_IMODE(export.stat().st_mode) == 0o777 & ~_umask()
    assert main(["export", str(data)]) == 0  # its own earlier export: replaced
    (export / "lqrl-study" / "stale.csv").write_text("from before")
    assert main(["export", str(data)]) == 2  # a file it did not write: only with --force
    assert (export / "lqrl-study" / "stale.csv").exists()
    assert main(["export", str(data), "--force"]) == 0
    assert [p.name for p in export.iterdir()] == ["lqrl-study"]  # no temporary folders
    assert not (export / "lqrl-study" / "stale.csv").exists()
    assert (export / "lqrl-study" / "trials.csv").exists()
    assert "lqrl-study.sqlite -> " in capsys.readouterr().out
    assert len(list((export / "lqrl-study" / "samples").iterdir())) == 1


def test_export_to_a_missing_place_is_one_line(data, tmp_path, capsys):
    (tmp_path / "a-file").write_text("x")
    for out, says in [(tmp_path / "missing" / "out", "does not exist"),
                      (tmp_path / "a-file" / "out", "is a file"),
                      (tmp_path / "a-file", "is not a folder")]:
        assert says in _refused(capsys, ["export", str(data), "--out", str(out)])
    assert not (tmp_path / "missing").exists()


def test_export_to_a_read_only_place_leaves_nothing(data, tmpfs, capsys):
    place = tmpfs("ro", "ro,size=1m")
    err = _refused(capsys, ["export", str(data), "--out", str(place / "out")])
    assert "Read-only file system" in err and "nothing was written" in err
    assert list(place.iterdir()) == []


@pytest.mark.parametrize("inside", [True, False])
def test_export_to_a_full_place_leaves_nothing(data, tmpfs, capsys, inside):
    place = tmpfs("full", "size=64k")
    out = place if inside else place / "out"  # into the full folder itself, or a new one in it
    err = _refused(capsys, ["export", str(data), "--out", str(out)])
    assert "No space left on device" in err and "nothing was written" in err
    assert list(place.iterdir()) == []


def test_export_of_a_folder_with_a_damaged_study_is_refused(data, tmp_path, capsys):
    (data / "broken.sqlite").write_bytes(b"\x00" * 4096)
    err = _refused(capsys, ["export", str(data), "--out", str(tmp_path / "out")])
    assert "damaged study file: broken.sqlite" in err
    assert not (tmp_path / "out").exists()


def _umask() -> int:
    old = os.umask(0)
    os.umask(old)
    return old
