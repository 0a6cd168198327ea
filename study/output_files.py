"""Files the commands write: created, or replaced only when lqrl-study wrote them itself.

One mistyped output path must never cost a study. The rules, for every command:

- **A study file is never replaced or deleted** by an output writer, ``--force`` or not: any
  SQLite database (recognised by its header, not by its name) and the ``-wal``/``-shm`` files
  beside one.
- **An output folder keeps a record of what lqrl-study wrote in it**, ``.lqrl-study-outputs.json``:
  each file's inode, size, mode and modification time as it was written. A file at an output's
  path is replaced (or, when a later run no longer makes it, removed) only when that record says
  lqrl-study wrote it and it is unchanged since; anything else (a file of the user's, one they
  edited or made read-only, a symlink, a folder, a FIFO) is refused with one line naming it,
  before anything is written, unless the user passed ``--force`` — and even then no study file,
  folder or non-regular file is touched (a symlink is replaced as a link, never followed).
- **A file that must not exist yet** (the console's token file) is created exclusively
  (``CreatedFile``) and removed on stop only if it is still the very file written then.

Each output is written whole or not at all: a temporary file beside it, renamed into place.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import stat
import tempfile
from collections.abc import Iterable
from pathlib import Path

from lqrl.errors import InputError

RECORD_NAME = ".lqrl-study-outputs.json"
SQLITE_HEADER = b"SQLite format 3\x00"


def is_study_file(path: Path) -> bool:
    """True for an SQLite database at ``path`` (a regular file, not followed through a link),
    or the write-ahead log or shared memory file of one."""
    path = Path(path)
    for suffix in ("-wal", "-shm", "-journal"):
        if path.name.endswith(suffix) and is_study_file(path.with_name(path.name[:-len(suffix)])):
            return True
    try:
        st = os.lstat(path)
        if not stat.S_ISREG(st.st_mode):
            return False  # never open a FIFO or device to read a header: it could block
        with open(path, "rb") as f:
            return f.read(len(SQLITE_HEADER)) == SQLITE_HEADER
    except OSError:
        return False


def _signature(st: os.stat_result) -> list[int]:
    return [st.st_dev, st.st_ino, st.st_size, st.st_mode, st.st_mtime_ns]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _write_whole(path: Path, data: bytes) -> os.stat_result:
    """``data`` at ``path`` whole or not at all (a temporary file beside it, renamed); the
    written file's stat."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; an output is shared as usual
        os.replace(tmp, path)
        return os.lstat(path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


class OutputFolder:
    """A folder that named output files are written into (``--out`` of a command).

    ``check(names)`` refuses, before any work, a place that cannot hold them: ``path`` is not a
    folder, cannot be made or written, or one of ``names`` is taken by something lqrl-study did
    not write there (see the module docstring; ``force`` lifts that for the user's own regular
    files). ``write(files)`` writes each whole and records it.
    """

    def __init__(self, path: str | Path, option: str = "--out", what: str = "the outputs",
                 force: bool = False):
        self.path, self.option, self.what, self.force = Path(path), option, what, force

    # -- the record -------------------------------------------------------------------------
    def _record(self) -> dict[str, list[int]]:
        try:
            raw = json.loads((self.path / RECORD_NAME).read_text())
            return {str(k): [int(x) for x in v] for k, v in raw.items()}
        except (OSError, ValueError, TypeError, AttributeError):
            return {}  # none yet, or unreadable: nothing here counts as ours

    def _save_record(self, record: dict[str, list[int]]) -> None:
        _write_whole(self.path / RECORD_NAME, (json.dumps(record, sort_keys=True) + "\n").encode())

    def owns(self, name: str, record: dict[str, list[int]] | None = None) -> bool:
        """True when ``name`` is a regular file lqrl-study wrote here and nobody changed since."""
        record = self._record() if record is None else record
        try:
            st = os.lstat(self.path / name)
        except OSError:
            return False
        return stat.S_ISREG(st.st_mode) and record.get(name) == _signature(st)

    # -- checks ----------------------------------------------------------------------------
    def _refuse(self, text: str) -> InputError:
        return InputError(f"{self.option} {self.path}: {text}")

    def check(self, names: Iterable[str] = ()) -> None:
        """InputError (one line) unless ``names`` can be written here; writes nothing."""
        if self.path.is_symlink() and not self.path.is_dir():
            raise self._refuse("is a symlink to something that is not a folder; choose "
                               f"another {self.option}")
        if self.path.exists() and not self.path.is_dir():
            what = "a study file" if is_study_file(self.path) else "a file"
            raise self._refuse(f"is {what}, not a folder; choose another {self.option}")
        place = self.path
        while not place.exists():  # the folder is made on write: its first existing ancestor
            if place.parent == place:
                break
            place = place.parent
        if not place.is_dir():
            raise self._refuse(f"{place} is not a folder; choose another {self.option}")
        if not os.access(place, os.W_OK | os.X_OK):
            raise self._refuse(f"cannot write {self.what} in {place} (permission denied); "
                               f"choose another {self.option}")
        taken = [n for n in names if self._blocked(n)]
        if taken:
            shown = ", ".join(taken[:5]) + (f" and {len(taken) - 5} more" if len(taken) > 5 else "")
            hint = ("lqrl-study never replaces a study file, a folder or a link's target"
                    if self.force else
                    "lqrl-study did not write it, or it changed since; move it away or pass "
                    "--force to replace it")
            verb = "is" if len(taken) == 1 else "are"
            raise self._refuse(f"{shown} {verb} already there and not replaceable ({hint})")

    def _blocked(self, name: str) -> bool:
        path = self.path / name
        try:
            st = os.lstat(path)
        except FileNotFoundError:
            return False
        except OSError:
            return True
        if is_study_file(path) or not (stat.S_ISREG(st.st_mode) or stat.S_ISLNK(st.st_mode)):
            return True
        return not (self.force or self.owns(name))

    # -- writing ---------------------------------------------------------------------------
    def write(self, files: dict[str, bytes]) -> dict[str, Path]:
        """Write ``files`` (name -> bytes), each whole, after ``check`` of all of them.

        InputError when the folder cannot be made or written (nothing is written then, beyond
        the files already in place when the disk fills up mid-way). Returns the paths by name.
        """
        self.check(files)
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            record = self._record()
            for name, data in files.items():
                record[name] = _signature(_write_whole(self.path / name, data))
                self._save_record(record)  # after each file: a crash leaves nothing unowned
        except OSError as exc:
            raise self._refuse(f"cannot write {self.what} here ({exc.strerror or exc}); "
                               f"choose another {self.option}") from None
        return {name: self.path / name for name in files}

    def record_all(self) -> None:
        """Record every regular file below this folder (written by this run) as lqrl-study's."""
        record = {}
        for path in sorted(self.path.rglob("*")):
            if path.name != RECORD_NAME and path.is_file() and not path.is_symlink():
                record[path.relative_to(self.path).as_posix()] = _signature(os.lstat(path))
        self._save_record(record)

    def owns_everything(self) -> bool:
        """True when every entry below this folder is a file lqrl-study wrote, unchanged (so
        the whole folder may be replaced by a new run)."""
        record = self._record()
        if not record:
            return False
        for path in self.path.rglob("*"):
            rel = path.relative_to(self.path).as_posix()
            if rel == RECORD_NAME or (path.is_dir() and not path.is_symlink()):
                continue
            if not self.owns(rel, record):
                return False
        return True

    def check_replaceable(self, label: str = "") -> None:
        """InputError (one line) unless this existing folder may be replaced whole by a new
        run: it holds no study file, and every file in it is lqrl-study's, unchanged (or
        ``force``). ``label`` names the folder inside ``path`` in the message."""
        if self.contains_study_file():
            raise self._refuse(f"{label}holds a study file; it is never replaced: move it away "
                               f"or choose another {self.option}")
        if not (self.force or self.owns_everything()):
            raise self._refuse(f"{label}is already there and holds files lqrl-study did not "
                               "write (or that changed since); move it away or pass --force "
                               "to replace it")

    def contains_study_file(self) -> bool:
        return any(is_study_file(p) for p in self.path.rglob("*"))

    def remove_stale(self, keep: Iterable[str]) -> None:
        """Remove the files an earlier run wrote here that this run did not (``keep``), where
        they are still unchanged; anything else is left alone."""
        record, keep = self._record(), set(keep)
        stale = [n for n in record if n not in keep]
        if not stale:
            return
        for name in stale:
            if self.owns(name, record):
                with contextlib.suppress(FileNotFoundError):
                    (self.path / name).unlink()
            del record[name]
        self._save_record(record)


class CreatedFile:
    """A file that must not exist yet: created exclusively, removed only if still ours.

    ``reserve(path, option)`` refuses (InputError, one line) a path where anything already is —
    a file, a symlink (dangling or not), a folder — or whose folder is missing or not
    writable, and creates a private temporary file beside it (``O_CREAT | O_EXCL |
    O_NOFOLLOW``, mode 0600) that proves it can be written. ``publish(data)`` fills it and links
    it to ``path`` (``link`` refuses an existing path, so nothing is ever overwritten; a reader
    sees the whole content or no file). ``remove()`` unlinks ``path`` only when it is still the
    same inode holding the same bytes, and returns a sentence otherwise.
    """

    def __init__(self, path: Path, option: str, tmp: Path, fd: int):
        self.path, self.option = path, option
        self._tmp: Path | None = tmp
        self._fd: int | None = fd
        self._published: tuple[int, int, bytes] | None = None

    @classmethod
    def reserve(cls, path: str | Path, option: str) -> CreatedFile:
        path = Path(path)
        if os.path.lexists(path):
            kind = ("a symlink" if path.is_symlink() else "a folder" if path.is_dir()
                    else "a study file" if is_study_file(path) else "a file")
            raise InputError(f"{option} {path}: {kind} is already there; it is never "
                             "overwritten: name a path that does not exist yet")
        if not path.parent.is_dir():
            raise InputError(f"{option} {path}: folder {path.parent} does not exist")
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
        except OSError as exc:
            raise InputError(f"{option} {path}: cannot write it ({exc.strerror})") from None
        return cls(path, option, tmp, fd)

    def publish(self, data: bytes) -> None:
        assert self._fd is not None and self._tmp is not None, "published twice"
        try:
            os.write(self._fd, data)
            os.fsync(self._fd)
            os.close(self._fd)
            self._fd = None
            os.link(self._tmp, self.path, follow_symlinks=False)
        except OSError as exc:
            self._discard()
            if exc.errno == errno.EEXIST:
                raise InputError(f"{self.option} {self.path}: something was put there while "
                                 "serve started; it was left alone") from None
            raise InputError(f"{self.option} {self.path}: cannot write it "
                             f"({exc.strerror})") from None
        st = os.lstat(self.path)
        self._published = (st.st_dev, st.st_ino, data)
        self._discard()

    def _discard(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        if self._tmp is not None:
            self._tmp.unlink(missing_ok=True)
            self._tmp = None

    def remove(self) -> str | None:
        """Remove the published file if it is still ours; a sentence when it was left alone."""
        self._discard()
        if self._published is None:
            return None
        dev, ino, data = self._published
        self._published = None
        try:
            st = os.lstat(self.path)
            same = (stat.S_ISREG(st.st_mode) and (st.st_dev, st.st_ino) == (dev, ino)
                    and self.path.read_bytes() == data)
        except FileNotFoundError:
            return None
        except OSError:
            same = False
        if not same:
            return (f"{self.option} {self.path}: no longer the file serve wrote; "
                    "left it alone")
        self.path.unlink()
        return None
