"""The study's records in one SQLite file: participants, sessions, trials, samples, events, answers.

One file per study (default ``data/lqrl-study.sqlite``) in WAL mode with a recorded schema
version. Samples (1 kHz, ``hardware.control.samples.sample_dtype``) are stored as raw little-endian
record bytes, one BLOB per batch; each batch is its own transaction, so a crash loses at most
the batch not yet written (the session manager writes one at least every 100 ms) and never
corrupts the file. A trial is ``incomplete`` from its first sample until it is finished, so a
crash leaves it marked so, until the next ``serve`` marks it aborted (``abort_interrupted``).

Reading (the analysis and the app): ``trials()``, ``samples(trial_id)``, ``answers()``,
``events()``, ``participants()``, ``protocol()``. Writing: the session manager.

Schema versions: 1 had no demographics and did not record the robot; 2 adds the
``demographics`` table (a participant's answers to the protocol's ``[[demographics]]``, a
missing value for "prefer not to say") and ``trials.robot``. Opening a version-1 file to write
migrates it in one transaction (``MIGRATIONS``; its trials' robot stays unknown, its
participants have no demographics); reading one read-only reads it as it is.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import sqlite3
import stat
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hardware.control.samples import sample_dtype
from lqrl.errors import InputError, one_line
from study.protocol import PREFER_NOT, Protocol, load_protocol, protocol_from_json

if TYPE_CHECKING:  # the read API's tables (``_pandas``)
    import pandas as pd

SCHEMA_VERSION = 2
DEFAULT_PATH = Path("data") / "lqrl-study.sqlite"
APPLICATION_ID = 0x4C515231  # "LQR1": marks the file as an lqrl-study store
CODE_PATTERN = re.compile(r"^(?=.*[0-9])[A-Za-z0-9][A-Za-z0-9_-]{0,31}$")
TRIAL_STATUSES = ("complete", "aborted", "incomplete")
TRIAL_KINDS = ("practice", "recorded")
#: the reason given to a trial found ``incomplete`` by the next ``serve`` (``abort_interrupted``)
CRASH_REASON = "serve stopped unexpectedly (crash or kill)"

#: one row per participant and protocol field answered; value NULL: "prefer not to say"
_DEMOGRAPHICS = """
CREATE TABLE demographics (
    participant_id INTEGER NOT NULL REFERENCES participants,
    field TEXT NOT NULL,
    value TEXT,
    PRIMARY KEY (participant_id, field)
);
"""

_SCHEMA = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE participants (
    participant_id INTEGER PRIMARY KEY,
    code TEXT NOT NULL UNIQUE,
    number INTEGER NOT NULL UNIQUE,
    synthetic INTEGER NOT NULL DEFAULT 0,
    seed INTEGER,
    created_at REAL NOT NULL
);
CREATE TABLE sessions (
    session_id INTEGER PRIMARY KEY,
    participant_id INTEGER NOT NULL UNIQUE REFERENCES participants,
    strategy_order TEXT NOT NULL,
    task_order TEXT NOT NULL,
    n_steps INTEGER NOT NULL,
    status TEXT NOT NULL DEFAULT 'open' CHECK (status IN ('open', 'done')),
    started_at REAL NOT NULL,
    ended_at REAL
);
CREATE TABLE trials (
    trial_id INTEGER PRIMARY KEY,
    session_id INTEGER NOT NULL REFERENCES sessions,
    participant_id INTEGER NOT NULL REFERENCES participants,
    step INTEGER NOT NULL,
    block INTEGER NOT NULL,
    strategy TEXT NOT NULL,
    task TEXT NOT NULL,
    kind TEXT NOT NULL CHECK (kind IN ('practice', 'recorded')),
    attempt INTEGER NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('complete', 'aborted', 'incomplete')),
    started_at REAL NOT NULL,
    ended_at REAL,
    synthetic INTEGER NOT NULL DEFAULT 0,
    n_joints INTEGER NOT NULL,
    n_params INTEGER NOT NULL,
    n_samples INTEGER NOT NULL DEFAULT 0,
    rate_hz REAL, late_p50_us REAL, late_p99_us REAL, late_max_us REAL, missed INTEGER,
    spec TEXT NOT NULL,
    robot TEXT,
    UNIQUE (participant_id, step, attempt)
);
CREATE TABLE samples (
    trial_id INTEGER NOT NULL REFERENCES trials,
    batch INTEGER NOT NULL,
    n INTEGER NOT NULL,
    data BLOB NOT NULL,
    PRIMARY KEY (trial_id, batch)
);
CREATE TABLE events (
    event_id INTEGER PRIMARY KEY,
    participant_id INTEGER REFERENCES participants,
    trial_id INTEGER REFERENCES trials,
    t REAL,
    wall REAL NOT NULL,
    kind TEXT NOT NULL,
    detail TEXT NOT NULL DEFAULT ''
);
CREATE TABLE answers (
    answer_id INTEGER PRIMARY KEY,
    participant_id INTEGER NOT NULL REFERENCES participants,
    session_id INTEGER NOT NULL REFERENCES sessions,
    strategy TEXT NOT NULL,
    item TEXT NOT NULL,
    reverse INTEGER NOT NULL,
    value INTEGER NOT NULL,
    answered_at REAL NOT NULL,
    synthetic INTEGER NOT NULL DEFAULT 0,
    UNIQUE (participant_id, strategy, item)
);
CREATE INDEX events_trial ON events (trial_id);
""" + _DEMOGRAPHICS

#: version -> the SQL that takes a file of that version to the next
MIGRATIONS = {1: _DEMOGRAPHICS + "ALTER TABLE trials ADD COLUMN robot TEXT;"}


#: the page size of a file built whole (``scratch``): its sample BLOBs are whole seconds
#: (264 kB), which then span 5 pages instead of 65 (half the CPU to write). A recorded session
#: keeps SQLite's 4 KiB: its 100 ms commits (26 kB) take 0.3 ms instead of 0.9 ms with 64 KiB.
SCRATCH_PAGE_SIZE = 65536


def _flush_to_disk(path: Path) -> None:
    """Wait until the file at ``path`` is on the disk (``os.fsync``)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class DamagedStudy(InputError):
    """A file SQLite cannot read as a study (cut short, overwritten, its tables gone)."""


def _pandas():
    """pandas, for the read API's tables: imported when a table is first read (0.3 s), not
    by a process that only writes (a session's recording, a simulated study's writer)."""
    import pandas

    return pandas


def _utc(series: pd.Series) -> pd.Series:
    return _pandas().to_datetime(series, unit="s", utc=True)


class Store:
    """One study file. ``Store(path, create=True, protocol=p)`` makes a new study for protocol p
    (the paper's if None); opening an existing study with a ``protocol`` checks that it matches.
    ``readonly=True`` only reads (analysis, export), also from an archive in a read-only folder.

    Safe to share between threads (one lock around the connection).

    ``scratch=True`` is for a file that is built whole under a temporary name and only then
    becomes a study (``simulate study``): while it is open the rollback journal stays in memory
    instead of the write-ahead log, so each page is written once, not twice, and a commit does
    not wait for the disk (``synchronous = OFF``: a crash or a power cut leaves a file to
    delete, which its builder does); closing turns it into WAL like every study and then
    flushes it to the disk (``os.fsync``), so it is whole on the disk before its builder
    renames it into place; ``flush`` on the way (between simulated participants) leaves that
    last flush little to write. It is created with larger pages (``SCRATCH_PAGE_SIZE``).
    Measured (benchmarks/results/compiled_tick.md): one simulated participant's 85 MB,
    0.24 → 0.07 s.
    """

    def __init__(self, path: str | Path = DEFAULT_PATH, create: bool = False,
                 protocol: Protocol | None = None, durable: bool = True,
                 readonly: bool = False, scratch: bool = False, meta: dict | None = None):
        self.path = Path(path)
        self.readonly = readonly
        self.scratch = scratch and not readonly
        self._lock = threading.RLock()
        self._batches: dict[int, int] = {}
        self._copy: Path | None = None  # a read-only copy of a log without its index (below)
        exists = self.path.exists()
        if not exists and not create:
            raise InputError(f"{self.path}: no study file here; create one with "
                             "`lqrl-study serve` or `lqrl-study simulate study`")
        if exists and self.path.is_dir():
            raise InputError(f"{self.path}: is a folder, not a study file")
        if not exists:
            self._create(protocol if protocol is not None else load_protocol(), durable,
                         meta or {})
        else:
            try:
                self._open(durable)
                if protocol is not None and protocol.fingerprint != self._protocol.fingerprint:
                    raise InputError(
                        f"{self.path}: protocol {protocol.name!r} ({protocol.source}) does not "
                        f"match the study's stored protocol {self._protocol.name!r}; use the "
                        "same protocol or a new study file"
                    )
            except BaseException:
                self.close()  # and a read-only copy (``_connect_read_only``) with it
                raise

    # --- opening ---------------------------------------------------------------------------
    def _connect(self, mode: str, durable: bool) -> sqlite3.Connection:
        if mode == "ro":
            con = self._connect_read_only()
        else:
            con = sqlite3.connect(f"{self.path.resolve().as_uri()}?mode={mode}", uri=True,
                                  check_same_thread=False, timeout=10.0, isolation_level=None)
        con.execute("PRAGMA foreign_keys = ON")
        sync = "OFF" if self.scratch else "FULL" if durable else "NORMAL"
        con.execute(f"PRAGMA synchronous = {sync}")
        return con

    def _connect_read_only(self) -> sqlite3.Connection:
        """Read the study writing nothing, not even a -wal or -shm file beside it.

        A plain read-only connection to a WAL file creates both (and leaves them). So:
        no write-ahead log beside the file (it was closed cleanly): read it as it is
        (``immutable=1``: no locks, no -shm); a log with its index (-shm; a serve is running,
        or was killed): read through them; a log without its index (e.g. copied without it),
        or a folder where the index cannot be used: read a copy of both in a temporary folder,
        so the log's last commits are not missed. (A writer that starts while a reader uses
        ``immutable`` is not seen by it: serve and analyze on one folder at the same moment.)
        """
        wal, shm = Path(f"{self.path}-wal"), Path(f"{self.path}-shm")
        has_log = wal.exists() and wal.stat().st_size > 0
        if not has_log:
            return self._sqlite_ro(self.path, "&immutable=1")
        if shm.exists():
            try:
                con = self._sqlite_ro(self.path)
                con.execute("PRAGMA schema_version").fetchone()
                return con
            except sqlite3.OperationalError:
                con.close()
        self._copy = Path(tempfile.mkdtemp(prefix="lqrl-study-read-"))
        source = self._copy / self.path.name
        shutil.copyfile(self.path, source)
        shutil.copyfile(wal, f"{source}-wal")
        return self._sqlite_ro(source)

    @staticmethod
    def _sqlite_ro(path: Path, extra: str = "") -> sqlite3.Connection:
        return sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro{extra}", uri=True,
                               check_same_thread=False, timeout=10.0, isolation_level=None)

    def _create(self, protocol: Protocol, durable: bool, extra: dict[str, str]) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + ".creating")
        tmp.unlink(missing_ok=True)
        con = sqlite3.connect(tmp, isolation_level=None)
        try:
            if self.scratch:  # before the first table
                con.execute(f"PRAGMA page_size = {SCRATCH_PAGE_SIZE}")
            con.execute(f"PRAGMA application_id = {APPLICATION_ID}")
            con.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
            con.executescript("BEGIN;" + _SCHEMA + "COMMIT;")
            con.executemany(
                "INSERT INTO meta VALUES (?, ?)",
                [("schema_version", str(SCHEMA_VERSION)), ("protocol", protocol.to_json()),
                 ("protocol_fingerprint", protocol.fingerprint),
                 ("protocol_source", protocol.source), ("created_at", repr(time.time())),
                 *extra.items()],
            )
            con.execute("PRAGMA journal_mode = WAL")
        finally:
            con.close()
        tmp.replace(self.path)  # the study file appears whole or not at all
        self._open(durable)

    def _open(self, durable: bool) -> None:
        try:
            con = self._connect("ro" if self.readonly else "rw", durable)
            app_id = con.execute("PRAGMA application_id").fetchone()[0]
        except sqlite3.DatabaseError as exc:
            raise DamagedStudy(f"{self.path}: not a study file ({exc})") from None
        if app_id != APPLICATION_ID:
            con.close()
            raise InputError(f"{self.path}: not an lqrl-study study file")
        try:
            meta = dict(con.execute("SELECT key, value FROM meta"))
            version = int(meta["schema_version"])
        except (sqlite3.DatabaseError, KeyError, ValueError):
            con.close()
            raise DamagedStudy(f"{self.path}: study file is damaged (no schema version)") from None
        if version != SCHEMA_VERSION and not (version in MIGRATIONS and version < SCHEMA_VERSION):
            con.close()
            raise InputError(
                f"{self.path}: study schema version {version}; this lqrl-study reads versions "
                f"{min(MIGRATIONS)} to {SCHEMA_VERSION}"
            )
        if version < SCHEMA_VERSION and not self.readonly:
            version = self._migrate(con, version)
        self.schema_version = version
        self._protocol = protocol_from_json(meta["protocol"], f"{self.path} (stored protocol)")
        if self.scratch:
            con.execute("PRAGMA journal_mode = MEMORY")
        self._con = con

    @staticmethod
    def _migrate(con: sqlite3.Connection, version: int) -> int:
        """Bring an older file to ``SCHEMA_VERSION`` in one transaction (all or nothing); its
        meta keeps the version it was written with (``migrated_from``)."""
        con.execute("BEGIN IMMEDIATE")
        try:
            start = version
            while version < SCHEMA_VERSION:
                for statement in MIGRATIONS[version].split(";"):
                    if statement.strip():
                        con.execute(statement)
                version += 1
            con.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'", (str(version),))
            con.execute("INSERT OR IGNORE INTO meta VALUES ('migrated_from', ?)", (str(start),))
            con.execute(f"PRAGMA user_version = {version}")
            con.execute("COMMIT")
        except BaseException:
            con.execute("ROLLBACK")
            raise
        return version

    def close(self) -> None:
        with self._lock:
            if getattr(self, "_con", None) is not None:
                if self.scratch:
                    self._con.execute("PRAGMA journal_mode = WAL")
                self._con.close()
                self._con = None
                if self.scratch:  # its commits did not wait for the disk: all of it now
                    _flush_to_disk(self.path)
            if self._copy is not None:
                shutil.rmtree(self._copy, ignore_errors=True)
                self._copy = None

    def flush(self) -> None:
        """A scratch file: put what is committed on the disk now (``os.fsync``); else nothing,
        its commits wait for the disk themselves."""
        with self._lock:
            if self.scratch and self._con is not None:
                _flush_to_disk(self.path)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _q(self, sql: str, params=()):
        with self._lock:
            return self._con.execute(sql, params)

    def _write(self, statements):
        """Run (sql, params) pairs in one transaction."""
        with self._lock:
            con = self._con
            con.execute("BEGIN IMMEDIATE")
            try:
                cur = None
                for sql, params in statements:
                    cur = con.execute(sql, params)
                con.execute("COMMIT")
            except BaseException:
                con.execute("ROLLBACK")
                raise
            return cur

    # --- read API (contract) ---------------------------------------------------------------
    def protocol(self) -> Protocol:
        return self._protocol

    def integrity_check(self) -> str:
        return self._q("PRAGMA integrity_check").fetchone()[0]

    def participants(self) -> pd.DataFrame:
        """One row per participant; then one column per field of the protocol's
        ``[[demographics]]``: the choice, or None ("prefer not to say", or not asked: a
        simulated participant, a file of schema 1)."""
        df = self._df(
            "SELECT code AS participant, number, synthetic, seed, created_at, participant_id "
            "FROM participants ORDER BY number")
        df["synthetic"] = df["synthetic"].astype(bool)
        df["created_at"] = _utc(df["created_at"])
        fields = [d.name for d in self._protocol.demographics]
        if not fields:
            return df
        answers = (self._df("SELECT participant_id, field, value FROM demographics")
                   if self.schema_version >= 2 else
                   _pandas().DataFrame(columns=["participant_id", "field", "value"]))
        for name in fields:
            mine = answers.loc[answers["field"] == name].set_index("participant_id")["value"]
            values = df["participant_id"].map(mine).astype(object)
            df[name] = values.where(values.notna(), None)
        return df

    def count_trials(self) -> int:
        """How many trial attempts the file holds (``len(trials())``, without the table)."""
        return int(self._q("SELECT COUNT(*) FROM trials").fetchone()[0])

    def trials(self) -> pd.DataFrame:
        """One row per trial attempt (practice and recorded, every status)."""
        df = self._df(
            "SELECT t.trial_id, p.code AS participant, t.strategy, t.task, t.kind, t.attempt, "
            "t.status, t.started_at, t.ended_at, t.synthetic, t.rate_hz, t.late_p99_us, "
            "t.missed, t.late_p50_us, t.late_max_us, t.n_samples, t.step, t.block, "
            "t.session_id, p.number AS participant_number, "
            + ("t.robot " if self.schema_version >= 2 else "NULL AS robot ")
            + "FROM trials t JOIN participants p USING (participant_id) "
            "ORDER BY p.number, t.step, t.attempt")
        df["synthetic"] = df["synthetic"].astype(bool)
        for col in ("started_at", "ended_at"):
            df[col] = _utc(df[col])
        for col in ("rate_hz", "late_p99_us", "late_p50_us", "late_max_us", "missed"):
            df[col] = df[col].astype(float)
        return df

    def samples(self, trial_id: int) -> np.ndarray:
        """All samples of one trial as a structured array of ``sample_dtype(n, m)``."""
        with self._lock:
            row = self._con.execute(
                "SELECT n_joints, n_params FROM trials WHERE trial_id = ?", (int(trial_id),)
            ).fetchone()
            if row is None:
                raise InputError(f"{self.path}: no trial {trial_id}")
            blobs = [b for (b,) in self._con.execute(
                "SELECT data FROM samples WHERE trial_id = ? ORDER BY batch", (int(trial_id),))]
        dtype = sample_dtype(*row)
        return np.frombuffer(bytearray(b"".join(blobs)), dtype=dtype)

    def answers(self) -> pd.DataFrame:
        df = self._df(
            "SELECT p.code AS participant, a.strategy, a.item, a.reverse, a.value, "
            "a.answered_at, a.synthetic, a.session_id "
            "FROM answers a JOIN participants p USING (participant_id) "
            "ORDER BY p.number, a.answer_id")
        df["reverse"] = df["reverse"].astype(bool)
        df["synthetic"] = df["synthetic"].astype(bool)
        df["answered_at"] = _utc(df["answered_at"])
        topics = {it.id: it.topic for it in self._protocol.questionnaire}
        df["topic"] = df["item"].map(topics)
        return df

    def events(self, trial_id: int | None = None) -> pd.DataFrame:
        """Events (t = trial time in s, or NaN for events outside a trial), kind, detail."""
        sql = ("SELECT e.t, e.kind, e.detail, e.trial_id, p.code AS participant, e.wall "
               "FROM events e LEFT JOIN participants p USING (participant_id)")
        params: tuple = ()
        if trial_id is not None:
            sql += " WHERE e.trial_id = ?"
            params = (int(trial_id),)
        df = self._df(sql + " ORDER BY e.event_id", params)
        df["t"] = df["t"].astype(float)
        df["wall"] = _utc(df["wall"])
        return df

    def sessions(self) -> pd.DataFrame:
        df = self._df(
            "SELECT s.session_id, p.code AS participant, s.strategy_order, s.task_order, "
            "s.n_steps, s.status, s.started_at, s.ended_at "
            "FROM sessions s JOIN participants p USING (participant_id) ORDER BY p.number")
        for col in ("started_at", "ended_at"):
            df[col] = _utc(df[col])
        return df

    def _df(self, sql: str, params=()) -> pd.DataFrame:
        with self._lock:  # never read half of another thread's transaction on this connection
            return _pandas().read_sql_query(sql, self._con, params=params)

    # --- lookups ---------------------------------------------------------------------------
    def participant_id(self, code: str) -> int:
        row = self._q("SELECT participant_id FROM participants WHERE code = ?", (code,)).fetchone()
        if row is None:
            raise InputError(f"unknown participant {code!r}; register them first")
        return row[0]

    def participant_info(self, code: str) -> dict:
        row = self._q("SELECT participant_id, code, number, synthetic, seed FROM participants "
                      "WHERE code = ?", (code,)).fetchone()
        if row is None:
            raise InputError(f"unknown participant {code!r}; register them first")
        return dict(zip(("participant_id", "code", "number", "synthetic", "seed"), row,
                        strict=True))

    def session_of(self, participant_id: int) -> dict | None:
        row = self._q("SELECT session_id, strategy_order, task_order, n_steps, status "
                      "FROM sessions WHERE participant_id = ?", (participant_id,)).fetchone()
        if row is None:
            return None
        return {"session_id": row[0], "strategy_order": json.loads(row[1]),
                "task_order": json.loads(row[2]), "n_steps": row[3], "status": row[4]}

    def step_attempts(self, participant_id: int) -> dict[int, list[tuple[int, int, str]]]:
        """step -> [(trial_id, attempt, status), ...] for one participant."""
        out: dict[int, list] = {}
        for trial_id, step, attempt, status in self._q(
                "SELECT trial_id, step, attempt, status FROM trials WHERE participant_id = ? "
                "ORDER BY step, attempt", (participant_id,)):
            out.setdefault(step, []).append((trial_id, attempt, status))
        return out

    def answered(self, participant_id: int, strategy: str) -> set[str]:
        return {item for (item,) in self._q(
            "SELECT item FROM answers WHERE participant_id = ? AND strategy = ?",
            (participant_id, strategy))}

    def events_of(self, participant_id: int, kind: str) -> list[str]:
        """The details of one participant's events of one kind."""
        return [d for (d,) in self._q(
            "SELECT detail FROM events WHERE participant_id = ? AND kind = ? ORDER BY event_id",
            (participant_id, kind))]

    def next_number(self) -> int:
        return int(self._q("SELECT COALESCE(MAX(number), 0) + 1 FROM participants").fetchone()[0])

    # --- writing (the session manager) -----------------------------------------------------
    def add_participant(self, code: str, number: int | None = None, synthetic: bool = False,
                        seed: int | None = None,
                        demographics: dict[str, str | None] | None = None) -> int:
        """Register a pseudonymous participant; refuses a duplicate code or number.

        ``demographics``: field -> answer for the protocol's ``[[demographics]]`` fields, each
        one of the field's choices, or None / "prefer not to say" (stored as missing); a field
        left out is not stored (not asked)."""
        if not isinstance(code, str) or not CODE_PATTERN.match(code):
            raise InputError(
                f"participant code {code!r} is not a pseudonym: use letters, digits, '-' or '_' "
                "with at least one digit (e.g. P07), never a name"
            )
        answers = self._demographic_answers(demographics or {})
        with self._lock:
            if self._q("SELECT 1 FROM participants WHERE code = ?", (code,)).fetchone():
                raise InputError(f"participant {code!r} is already registered in {self.path}")
            number = self.next_number() if number is None else int(number)
            if number < 1:
                raise InputError(f"participant number must be >= 1, got {number}")
            if self._q("SELECT 1 FROM participants WHERE number = ?", (number,)).fetchone():
                raise InputError(f"participant number {number} is already taken in {self.path}")
            self._write([
                ("INSERT INTO participants (code, number, synthetic, seed, created_at) "
                 "VALUES (?, ?, ?, ?, ?)", (code, number, int(synthetic), seed, time.time())),
                *(("INSERT INTO demographics (participant_id, field, value) VALUES "
                   "((SELECT participant_id FROM participants WHERE code = ?), ?, ?)",
                   (code, name, value)) for name, value in answers.items())])
            return int(self._q("SELECT participant_id FROM participants WHERE code = ?",
                               (code,)).fetchone()[0])

    def _demographic_answers(self, given: dict) -> dict[str, str | None]:
        """``given`` checked against the protocol's fields: each value one of its choices, or
        None / ``PREFER_NOT`` (-> None); one line naming the field otherwise."""
        out: dict[str, str | None] = {}
        for name, value in given.items():
            field = self._protocol.demographic(name)
            if value is None or value == PREFER_NOT:
                out[name] = None
            elif isinstance(value, str) and value in field.choices:
                out[name] = value
            else:
                raise InputError(
                    f"{field.label} ({name}): {one_line(repr(value), 60)} is not one of its "
                    f"choices: {', '.join(field.choices)} or {PREFER_NOT}")
        return out

    def add_session(self, participant_id: int, strategy_order, task_order, n_steps: int) -> int:
        cur = self._write([(
            "INSERT INTO sessions (participant_id, strategy_order, task_order, n_steps, "
            "started_at) VALUES (?, ?, ?, ?, ?)",
            (participant_id, json.dumps(list(strategy_order)), json.dumps(list(task_order)),
             n_steps, time.time()))])
        return cur.lastrowid

    def finish_session(self, session_id: int) -> None:
        self._write([("UPDATE sessions SET status = 'done', ended_at = ? WHERE session_id = ?",
                      (time.time(), session_id))])

    def begin_trial(self, *, session_id: int, participant_id: int, step: int, block: int,
                    strategy: str, task: str, kind: str, spec_json: str, n_joints: int,
                    n_params: int, synthetic: bool = False,
                    robot: str | None = None) -> tuple[int, int]:
        """A new attempt of a plan step, status 'incomplete', run on ``robot`` (the runner's
        name for it: "twin", "openwrist", "linear"; None: not known). Returns (trial_id,
        attempt)."""
        if kind not in TRIAL_KINDS:
            raise InputError(f"trial kind must be one of {TRIAL_KINDS}, got {kind!r}")
        with self._lock:
            attempt = int(self._q(
                "SELECT COALESCE(MAX(attempt), 0) + 1 FROM trials WHERE participant_id = ? "
                "AND step = ?", (participant_id, step)).fetchone()[0])
            cur = self._write([(
                "INSERT INTO trials (session_id, participant_id, step, block, strategy, task, "
                "kind, attempt, status, started_at, synthetic, n_joints, n_params, spec, robot) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, ?, 'incomplete', ?, ?, ?, ?, ?, ?)",
                (session_id, participant_id, step, block, strategy, task, kind, attempt,
                 time.time(), int(synthetic), n_joints, n_params, spec_json, robot))])
            trial_id = cur.lastrowid
            self._batches[trial_id] = 0
            return trial_id, attempt

    def _batch_statements(self, trial_id: int, samples: np.ndarray, batch_size: int):
        dtype = sample_dtype(*self._q(
            "SELECT n_joints, n_params FROM trials WHERE trial_id = ?", (trial_id,)).fetchone())
        if samples.dtype != dtype:
            raise InputError(f"trial {trial_id}: samples have dtype {samples.dtype}, "
                             f"expected {dtype}")
        samples = np.ascontiguousarray(samples)
        if trial_id not in self._batches:
            self._batches[trial_id] = int(self._q(
                "SELECT COALESCE(MAX(batch), -1) + 1 FROM samples WHERE trial_id = ?",
                (trial_id,)).fetchone()[0])
        stmts = []
        for k in range(0, len(samples), batch_size):
            chunk = samples[k:k + batch_size]
            stmts.append(("INSERT INTO samples (trial_id, batch, n, data) VALUES (?, ?, ?, ?)",
                          # the chunk's own memory (contiguous): SQLite copies it once
                          (trial_id, self._batches[trial_id], len(chunk), chunk.data)))
            self._batches[trial_id] += 1
        stmts.append(("UPDATE trials SET n_samples = n_samples + ? WHERE trial_id = ?",
                      (len(samples), trial_id)))
        return stmts

    def append_samples(self, trial_id: int, samples: np.ndarray,
                       batch_size: int = 1_000_000) -> None:
        """Commit samples (one transaction; split into BLOBs of at most ``batch_size``)."""
        if len(samples) == 0:
            return
        with self._lock:
            self._write(self._batch_statements(trial_id, samples, batch_size))

    def finish_trial(self, trial_id: int, status: str, stats: dict | None = None,
                     events=()) -> None:
        """Close an attempt: 'complete' or 'aborted', the loop's timing stats, its events.

        ``events`` are (t, kind, detail) tuples of trial time.
        """
        if status not in ("complete", "aborted"):
            raise InputError(f"a trial finishes 'complete' or 'aborted', not {status!r}")
        stats = stats or {}
        pid = self._q("SELECT participant_id FROM trials WHERE trial_id = ?",
                      (trial_id,)).fetchone()[0]
        now = time.time()
        stmts = [(
            "UPDATE trials SET status = ?, ended_at = ?, rate_hz = ?, late_p50_us = ?, "
            "late_p99_us = ?, late_max_us = ?, missed = ? WHERE trial_id = ?",
            (status, now, stats.get("rate_hz"), stats.get("late_p50_us"),
             stats.get("late_p99_us"), stats.get("late_max_us"), stats.get("missed"),
             trial_id))]
        stmts += [("INSERT INTO events (participant_id, trial_id, t, wall, kind, detail) "
                   "VALUES (?, ?, ?, ?, ?, ?)", (pid, trial_id, t, now, kind, detail))
                  for t, kind, detail in events]
        self._write(stmts)
        self._batches.pop(trial_id, None)

    def abort_interrupted(self) -> list[dict]:
        """Mark the trials a crash or kill -9 cut off (still ``incomplete``) ``aborted``.

        For the folder's one writer only, when it opens the study (``serve``, which holds the
        folder lock, so an incomplete trial belongs to a process that is gone). Each such trial
        ends at the time of its last stored sample (its start + that sample's trial time; its
        start if it has none) and gets a ``crash`` event saying so; its step has no complete
        attempt, so the session's resume offers it again. Returns one dict per trial marked.
        """
        marked = []
        with self._lock:
            rows = self._q(
                "SELECT t.trial_id, t.participant_id, p.code, t.step, t.started_at, t.n_joints, "
                "t.n_params FROM trials t JOIN participants p USING (participant_id) "
                "WHERE t.status = 'incomplete' ORDER BY t.trial_id").fetchall()
            now = time.time()
            for trial_id, pid, code, step, started, n, m in rows:
                last = self._q("SELECT data FROM samples WHERE trial_id = ? "
                               "ORDER BY batch DESC LIMIT 1", (trial_id,)).fetchone()
                t_last = (float(np.frombuffer(last[0], dtype=sample_dtype(n, m))["t"][-1])
                          if last is not None and last[0] else None)
                ended = started + (t_last or 0.0)
                clock = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(ended))
                detail = (f"{CRASH_REASON}; last sample at t = {t_last:.3f} s ({clock})"
                          if t_last is not None else f"{CRASH_REASON}; no sample stored")
                self._write([
                    ("UPDATE trials SET status = 'aborted', ended_at = ? WHERE trial_id = ? "
                     "AND status = 'incomplete'", (ended, trial_id)),
                    ("INSERT INTO events (participant_id, trial_id, t, wall, kind, detail) "
                     "VALUES (?, ?, ?, ?, 'crash', ?)", (pid, trial_id, t_last, now, detail))])
                self._batches.pop(trial_id, None)
                marked.append({"trial_id": trial_id, "participant": code, "step": step,
                               "ended_at": ended, "detail": detail})
        return marked

    def add_event(self, kind: str, detail: str = "", *, participant_id: int | None = None,
                  trial_id: int | None = None, t: float | None = None) -> None:
        self._write([("INSERT INTO events (participant_id, trial_id, t, wall, kind, detail) "
                      "VALUES (?, ?, ?, ?, ?, ?)",
                      (participant_id, trial_id, t, time.time(), kind, detail))])

    def add_answers(self, participant_id: int, session_id: int, strategy: str,
                    answers: dict[str, int], synthetic: bool = False) -> None:
        """All answers of one questionnaire in one transaction; values checked by the caller."""
        now = time.time()
        items = {it.id: it for it in self._protocol.questionnaire}
        self._write([(
            "INSERT INTO answers (participant_id, session_id, strategy, item, reverse, value, "
            "answered_at, synthetic) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
            (participant_id, session_id, strategy, item, int(items[item].reverse), int(value),
             now, int(synthetic))) for item, value in answers.items()])


SQLITE_HEADER = b"SQLite format 3\x00"  # the first 16 bytes of every SQLite database
NAMED_DAMAGED = 3  # damaged files an error names; the rest are counted


@dataclass
class FolderScan:
    """The ``*.sqlite`` files of a data folder: studies, damaged studies, other files."""

    folder: Path
    studies: list[Path] = field(default_factory=list)
    #: (file, what is wrong): not SQLite at all (truncated to nothing, random bytes), or an
    #: lqrl-study file that SQLite cannot read or whose check fails
    damaged: list[tuple[Path, str]] = field(default_factory=list)
    #: SQLite files of other programs, left alone
    foreign: list[Path] = field(default_factory=list)

    def readable(self, skip_damaged: bool = False, how_to_skip: str = "") -> list[Path]:
        """The studies to read; an InputError naming the damaged files unless skipped."""
        if self.damaged and not skip_damaged:
            which = "; ".join(f"{p.name} ({why})" for p, why in self.damaged[:NAMED_DAMAGED])
            if len(self.damaged) > NAMED_DAMAGED:
                which += f"; and {len(self.damaged) - NAMED_DAMAGED} more"
            many = len(self.damaged) > 1
            raise InputError(
                f"{self.folder}: {len(self.damaged) if many else 'a'} damaged study "
                f"file{'s' if many else ''}: {which}; move {'them' if many else 'it'} out of "
                f"the folder or restore {'them' if many else 'it'} from a backup{how_to_skip}")
        if not self.studies:
            raise InputError(f"{self.folder}: not a study folder (no lqrl-study *.sqlite files "
                             "in it)")
        return self.studies


def _damage(path: Path) -> str | None:
    """What is wrong with a file that says it is a study (None: nothing SQLite can find)."""
    try:
        with Store(path, readonly=True) as store:
            result = store._q("PRAGMA quick_check").fetchone()[0]
    except DamagedStudy as exc:  # (another schema version is not damage: it propagates)
        return str(exc).removeprefix(f"{path}: ")
    except sqlite3.DatabaseError as exc:
        return f"unreadable ({exc})"
    return None if result == "ok" else f"fails SQLite's check ({result})"


def scan_folder(data_dir: str | Path) -> FolderScan:
    """Sort the ``*.sqlite`` files of a folder, reading them read-only (nothing is created)."""
    folder = Path(data_dir)
    if not folder.is_dir():
        raise InputError(f"{folder}: no such folder")
    try:
        names = sorted(entry.name for entry in os.scandir(folder))
    except OSError as exc:
        raise InputError(f"{folder}: the folder cannot be read ({exc.strerror})") from None
    scan = FolderScan(folder)
    for path in (folder / name for name in names if name.endswith(".sqlite")):
        try:  # a FIFO, device or folder of that name would block or fail the read below
            mode = os.stat(path).st_mode
        except OSError as exc:
            scan.damaged.append((path, f"cannot be read ({exc.strerror})"))
            continue
        if not stat.S_ISREG(mode):
            scan.damaged.append((path, "not a regular file: a pipe, device or folder"))
            continue
        try:
            with path.open("rb") as f:
                head = f.read(100)
        except OSError as exc:
            scan.damaged.append((path, f"cannot be read ({exc.strerror})"))
            continue
        if len(head) < 100 or not head.startswith(SQLITE_HEADER):
            scan.damaged.append((path, "not an SQLite file: empty, cut short or overwritten"))
        elif int.from_bytes(head[68:72], "big") != APPLICATION_ID:  # PRAGMA application_id
            scan.foreign.append(path)
        elif (why := _damage(path)) is not None:
            scan.damaged.append((path, why))
        else:
            scan.studies.append(path)
    return scan


def find_studies(data_dir: str | Path) -> list[Path]:
    """The study files (``*.sqlite``) in a folder, or an InputError if it holds none or a
    damaged one (``scan_folder`` to go on without the damaged ones)."""
    return scan_folder(data_dir).readable()
