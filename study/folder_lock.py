"""One process per study folder: an exclusive ``flock`` on ``DATA/.lqrl-study.lock``.

``serve`` and ``simulate study`` write into their ``--data`` folder; two of them on one folder
would record the same participant's step twice (and, on the OpenWrist, put two controllers on
one robot). Each takes the folder's lock for its whole run; a second one is refused with one
line naming the holder, whose pid, command and start time are in the lock file (written once
the lock is held). The kernel drops the lock when its holder dies, also by kill -9, so a stale
lock file never blocks the next run: only a live holder does.

The lock file is removed on release (while still locked); an acquirer that locked a file that
has since been removed or replaced tries again on the file now at the path, so two processes
can never each hold a lock on a different inode of the same name. ``analyze`` and ``export``
only read (read-only connections) and take no lock.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import time
from pathlib import Path

from lqrl.errors import InputError
from study.output_files import is_study_file

LOCK_NAME = ".lqrl-study.lock"


def _holder(path: Path) -> str:
    """Who holds the lock, from its file: 'lqrl-study serve (pid 1234, since 15:02)'."""
    for _ in range(20):  # the holder writes its details just after it locks: wait a little
        try:
            info = json.loads(path.read_text())
            since = time.localtime(float(info["started"]))
            stamp = time.strftime("%H:%M" if since[:3] == time.localtime()[:3]
                                  else "%Y-%m-%d %H:%M", since)
            return f"{info['command']} (pid {int(info['pid'])}, since {stamp})"
        except (OSError, ValueError, KeyError, TypeError):
            time.sleep(0.01)
    return "another lqrl-study process"


class FolderLock:
    """The exclusive lock of one data folder, held from ``acquire`` to ``release``.

    ``FolderLock.acquire(folder, "lqrl-study serve")`` creates the folder if needed (its
    parent must exist) and raises InputError, one line, if another live process holds it.
    ``release()`` also removes a folder that acquire created and that nothing else was put in.
    """

    def __init__(self, folder: Path, fd: int, created: bool):
        self.folder, self.path = folder, folder / LOCK_NAME
        self._fd: int | None = fd
        self._created = created

    @classmethod
    def acquire(cls, folder: str | Path, command: str) -> FolderLock:
        folder = Path(folder)
        created = _make_folder(folder)
        path = folder / LOCK_NAME
        try:
            while True:
                if is_study_file(path):  # it is truncated below: never a study file
                    raise InputError(f"--data {folder}: {LOCK_NAME} is a study file; move it "
                                     "away (lqrl-study keeps its lock there)")
                try:  # never through a symlink: it could point at anyone's file
                    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
                except OSError as exc:
                    if exc.errno == errno.ELOOP:
                        raise InputError(f"--data {folder}: {LOCK_NAME} is a symlink; remove "
                                         "it (lqrl-study keeps its lock file there)") from None
                    raise InputError(f"--data {folder}: cannot write there ({exc.strerror}); "
                                     "use a folder you may write to") from None
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError as exc:
                    os.close(fd)
                    if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
                        raise InputError(f"--data {folder}: cannot lock {LOCK_NAME} "
                                         f"({exc.strerror})") from None
                    raise InputError(f"{folder}/ is in use by {_holder(path)}; stop it or use "
                                     "another --data") from None
                if _same_file(fd, path):
                    break
                os.close(fd)  # its holder removed it as we locked it: lock the new one
        except BaseException:
            if created:
                _remove_if_empty(folder)
            raise
        info = {"pid": os.getpid(), "command": command, "started": time.time()}
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(info) + "\n").encode(), 0)
        return cls(folder, fd, created)

    @property
    def held(self) -> bool:
        return self._fd is not None

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            self.path.unlink(missing_ok=True)  # while still locked (see the module's docstring)
        finally:
            os.close(self._fd)
            self._fd = None
        if self._created:
            _remove_if_empty(self.folder)

    def __enter__(self) -> FolderLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def _make_folder(folder: Path) -> bool:
    """Create ``folder`` (not its parents); True if it did. One-line errors for bad places."""
    parent = folder.absolute().parent
    if folder.exists():
        if not folder.is_dir():
            raise InputError(f"--data {folder}: is a file, not a folder")
        return False
    if not parent.exists():
        raise InputError(f"--data {folder}: its parent folder {parent} does not exist; "
                         "create it first or choose another --data")
    if not parent.is_dir():
        raise InputError(f"--data {folder}: {parent} is a file, not a folder")
    try:
        folder.mkdir()
    except FileExistsError:  # made by another process just now
        return False
    except OSError as exc:
        raise InputError(f"--data {folder}: cannot create it ({exc.strerror})") from None
    return True


def _same_file(fd: int, path: Path) -> bool:
    try:
        st = path.stat()
    except FileNotFoundError:
        return False
    here = os.fstat(fd)
    return (st.st_dev, st.st_ino) == (here.st_dev, here.st_ino)


def _remove_if_empty(folder: Path) -> None:
    try:
        folder.rmdir()
    except OSError:
        pass  # not empty (it holds data) or already gone: either way it stays as it is
