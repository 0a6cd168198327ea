"""One process per data folder: a second holder is refused naming the first; kill -9 of the
holder never blocks the next run; bad --data places are one-line errors that create nothing."""

import os
import signal
import subprocess
import sys

import pytest

from lqrl.errors import InputError
from study.folder_lock import LOCK_NAME, FolderLock

HOLD = ("import sys, time\n"
        "from study.folder_lock import FolderLock\n"
        "lock = FolderLock.acquire(sys.argv[1], 'lqrl-study serve')\n"
        "print('locked', flush=True)\n"
        "time.sleep(120)\n")


@pytest.fixture
def holder(tmp_path):
    """A child process holding the lock of tmp_path/data."""
    child = subprocess.Popen([sys.executable, "-c", HOLD, str(tmp_path / "data")],
                             stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline() == "locked\n"
        yield child
    finally:
        if child.poll() is None:
            child.kill()
        child.wait(timeout=10)
        child.stdout.close()


def test_a_second_process_is_refused_with_one_line_naming_the_holder(tmp_path, holder):
    with pytest.raises(InputError) as err:
        FolderLock.acquire(tmp_path / "data", "lqrl-study simulate study")
    message = str(err.value)
    assert "\n" not in message
    assert f"is in use by lqrl-study serve (pid {holder.pid}, since " in message
    assert "stop it or use another --data" in message


def test_kill_9_of_the_holder_does_not_block_the_next_run(tmp_path, holder):
    os.kill(holder.pid, signal.SIGKILL)
    holder.wait(timeout=10)
    assert (tmp_path / "data" / LOCK_NAME).exists()  # the stale file is still there
    with FolderLock.acquire(tmp_path / "data", "lqrl-study serve") as lock:
        assert lock.held and f'"pid": {os.getpid()}' in lock.path.read_text()
    assert not (tmp_path / "data" / LOCK_NAME).exists()


def test_the_lock_is_exclusive_within_one_process_too_and_free_again_after_release(tmp_path):
    first = FolderLock.acquire(tmp_path, "lqrl-study serve")
    with pytest.raises(InputError, match=f"pid {os.getpid()}"):
        FolderLock.acquire(tmp_path, "lqrl-study serve")
    first.release()
    FolderLock.acquire(tmp_path, "lqrl-study serve").release()
    assert list(tmp_path.iterdir()) == []


def test_release_removes_a_folder_it_created_but_never_one_with_data(tmp_path):
    FolderLock.acquire(tmp_path / "new", "lqrl-study serve").release()
    assert not (tmp_path / "new").exists()
    with FolderLock.acquire(tmp_path / "kept", "lqrl-study serve"):
        (tmp_path / "kept" / "lqrl-study.sqlite").write_bytes(b"")
    assert [p.name for p in (tmp_path / "kept").iterdir()] == ["lqrl-study.sqlite"]


@pytest.mark.parametrize("where, match", [
    ("missing/data", "its parent folder .* does not exist"),
    ("a-file/data", "a-file is a file, not a folder"),
    ("a-file", "is a file, not a folder"),
])
def test_bad_places_are_one_line_and_create_nothing(tmp_path, where, match):
    (tmp_path / "a-file").write_text("not a folder")
    before = sorted(p.name for p in tmp_path.iterdir())
    with pytest.raises(InputError, match=match) as err:
        FolderLock.acquire(tmp_path / where, "lqrl-study serve")
    assert "\n" not in str(err.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == before
