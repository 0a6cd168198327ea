"""``lqrl-study export DATA_DIR [--out DIR] [--format {csv,parquet}] [--bids OUT]``: every
study in a folder as tidy tables, or as one BIDS dataset.

For each study file ``<name>.sqlite`` the folder ``<out>/<name>/`` holds:
``trials.csv`` (one row per recorded trial, the complete attempt), ``attempts.csv`` (every attempt:
practice, aborted, incomplete), ``answers.csv`` (one row per questionnaire answer),
``participants.csv``, ``events.csv``, ``protocol.json``, ``codebook.json`` (every column's
meaning, unit and levels: ``study.codebook``) and ``samples/trial_<id>.csv`` (one row per 1 kHz
tick of each recorded trial, one column per joint or parameter). ``--format parquet`` writes the
same tables as ``.parquet`` files, with the columns and dtypes a CSV reader gets from the CSV.
``--bids OUT`` writes the BIDS dataset instead (``app.cli.export_bids``).

Written to a temporary folder on ``<out>``'s file system first and renamed into place, so it
appears whole or not at all; a place it cannot write (missing, read-only, full) is one line,
exit 2. An existing ``<out>/<name>/`` is replaced only when it is an earlier export left
unchanged (each folder keeps the record of what it holds, ``study.output_files``), or with
``--force`` — never when a study file is in it.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from lqrl.errors import InputError
from study.codebook import SAMPLE_FLAGS, codebook, family_names, protocol_names, samples_table
from study.output_files import OutputFolder
from study.store import Store, find_studies


def samples_frame(samples: np.ndarray) -> pd.DataFrame:
    """One row per tick, the columns of ``study.codebook.samples_table``: vector fields split
    into one column per joint (or parameter), float64; each flag of ``SAMPLE_FLAGS`` as 0/1
    (int64); the tick's lateness in µs."""
    joints, params = family_names(samples["q"].shape[1], samples["theta"].shape[1])
    cols: dict[str, np.ndarray] = {"t": np.asarray(samples["t"], dtype=float)}
    for c in samples_table(joints, params)[1:-len(SAMPLE_FLAGS) - 1]:
        cols[c.name] = np.asarray(samples[c.field][:, c.index], dtype=float)
    flags = samples["flags"]
    for name, bit, _ in SAMPLE_FLAGS:
        cols[name] = ((flags & bit) != 0).astype(np.int64)
    cols["late_us"] = samples["late"].astype(float) * 1e6
    return pd.DataFrame(cols)


def write_samples_csv(frame: pd.DataFrame, path: Path) -> None:
    """numpy's writer (3x pandas' here): 9 significant digits, flags as 0/1."""
    fmt = ["%d" if frame[c].dtype.kind in "iub" else "%.9g" for c in frame.columns]
    data = np.column_stack([frame[c].to_numpy(dtype=float) for c in frame.columns])
    np.savetxt(path, data, fmt=fmt, delimiter=",", header=",".join(frame.columns), comments="")


def write_samples_tsv(frame: pd.DataFrame, path: Path) -> None:
    """BIDS motion data: tab-separated, no header, flags as 0/1 and every other value in the
    shortest text that parses back to the same float64 (pyarrow's CSV writer: 35 000 rows of
    37 columns in 0.14 s, where numpy's ``%.17g`` took 0.63 s, measured here)."""
    import pyarrow as pa
    import pyarrow.csv as pa_csv

    columns = {c: frame[c].to_numpy(dtype=None if frame[c].dtype.kind in "iub" else float)
               for c in frame.columns}
    pa_csv.write_csv(pa.table(columns), str(path), pa_csv.WriteOptions(
        include_header=False, delimiter="\t", quoting_style="none"))


def write_parquet(frame: pd.DataFrame, path: Path, book: dict | None = None) -> None:
    """``frame`` as Parquet (pyarrow), each column's codebook entry in the file's metadata."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(frame, preserve_index=False)
    if book:
        meta = dict(table.schema.metadata or {})
        meta[b"lqrl-study.codebook"] = json.dumps(book, ensure_ascii=False).encode()
        table = table.replace_schema_metadata(meta)
    pq.write_table(table, path)


def _iso(df: pd.DataFrame) -> pd.DataFrame:
    df = df.copy()
    for col in df.columns:
        if isinstance(df[col].dtype, pd.DatetimeTZDtype):
            df[col] = df[col].dt.strftime("%Y-%m-%dT%H:%M:%S.%fZ")
    return df


def _table_writer(fmt: str, folder: Path, book: dict) -> Callable[[str, pd.DataFrame], None]:
    """Writes a tidy table as ``<name>.csv``, or as ``<name>.parquet`` typed as a CSV reader
    types that CSV (the same columns and dtypes)."""
    def write(name: str, df: pd.DataFrame) -> None:
        text = _iso(df).to_csv(index=False)
        if fmt == "csv":
            (folder / f"{name}.csv").write_text(text)
        else:
            write_parquet(pd.read_csv(io.StringIO(text)), folder / f"{name}.parquet",
                          book.get(name))
    return write


def export_study(path: Path, out: Path, fmt: str = "csv") -> Path:
    """Write one study's folder ``out/<stem>`` (``out`` exists) in ``fmt``; returns it."""
    folder = out / path.stem
    with Store(path, readonly=True) as store:
        folder.mkdir()
        attempts = store.trials()
        if attempts.empty:
            raise InputError(f"{path}: no trials were run; there is nothing to export")
        recorded = attempts[(attempts["kind"] == "recorded")
                            & (attempts["status"] == "complete")].copy()
        recorded["samples_file"] = [f"samples/trial_{int(i)}.{fmt}" for i in recorded["trial_id"]]
        book = codebook(store.protocol(), *protocol_names(store.protocol())).to_json()
        del book["measures"]  # analyze's, not export's
        write = _table_writer(fmt, folder, book)
        write("trials", recorded)
        write("attempts", attempts)
        write("answers", store.answers())
        write("participants", store.participants())
        write("events", store.events())
        (folder / "protocol.json").write_text(store.protocol().to_json() + "\n")
        (folder / "codebook.json").write_text(json.dumps(book, indent=1, ensure_ascii=False)
                                              + "\n")
        (folder / "samples").mkdir()
        for trial_id in recorded["trial_id"]:
            frame = samples_frame(store.samples(int(trial_id)))
            target = folder / "samples" / f"trial_{int(trial_id)}.{fmt}"
            if fmt == "csv":
                write_samples_csv(frame, target)
            else:
                write_parquet(frame, target, book["samples"])
    OutputFolder(folder).record_all()  # what a later export may replace
    return folder


def _check_out(out: Path, names: list[str], force: bool) -> None:
    """``--out`` is a folder, or a new one in a folder that exists, and each study's folder in
    it is free, an earlier export left unchanged, or (``force``) anything but a folder holding
    a study file."""
    parent = out.absolute().parent
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: exists and is not a folder; choose another --out")
    if not out.exists() and not parent.is_dir():
        what = "is a file, not a folder" if parent.exists() else "does not exist"
        raise InputError(f"--out {out}: its parent {parent} {what}; create it first or choose "
                         "another --out")
    for name in names:
        final = out / name
        if not os.path.lexists(final):
            continue
        if final.is_symlink() or not final.is_dir():
            raise InputError(f"--out {out}: {name} is already there and is not an export "
                             "folder; move it away or choose another --out")
        OutputFolder(final, force=force).check_replaceable()


def _move_into(staged: Path, out: Path) -> None:
    """Put the staged export in place: ``staged`` becomes ``out``, or each of its study folders
    replaces the one of the same name in an existing ``out`` (checked by ``_check_out``;
    renames: whole or not at all)."""
    if not out.exists():
        staged.replace(out)
        return
    for folder in sorted(staged.iterdir()):
        final = out / folder.name
        old = staged / f".{folder.name}.old"
        if final.exists():
            final.replace(old)
        folder.replace(final)
        shutil.rmtree(old, ignore_errors=True)
    staged.rmdir()


def staging(place: Path, option: str, out: Path) -> Path:
    """A new temporary folder in ``place`` (on the file system the export ends on: renames do
    not cross file systems) with the mode a new folder gets; one line if it cannot be made."""
    try:
        staged = Path(tempfile.mkdtemp(prefix=".exporting-", dir=place))  # new: nobody's but ours
        umask = os.umask(0)
        os.umask(umask)
        staged.chmod(0o777 & ~umask)  # mkdtemp's 0700 would become the export's own mode
    except OSError as exc:
        raise InputError(f"{option} {out}: cannot write the export there ({exc.strerror}); "
                         "nothing was written") from None
    return staged


def write_staged(staged: Path, option: str, out: Path, fill: Callable[[Path], None],
                 move: Callable[[Path, Path], None]) -> None:
    """``fill(staged)`` then ``move(staged, out)``; on any failure the staged folder is removed
    (nothing half-written is left), an OSError becoming one InputError line."""
    try:
        fill(staged)
        move(staged, out)
    except OSError as exc:
        shutil.rmtree(staged, ignore_errors=True)
        raise InputError(f"{option} {out}: cannot write the export there ({exc.strerror}); "
                         "nothing was written") from None
    except BaseException:
        shutil.rmtree(staged, ignore_errors=True)
        raise


def export(data: Path, out: Path, force: bool = False, fmt: str = "csv") -> list[Path]:
    """Every study of ``data`` into ``out/<stem>/`` as ``fmt``; returns the folders written.

    Written into a temporary folder (in ``out``, or beside it) and renamed into place, so a
    failure (no space, no permission) leaves nothing behind: one InputError line instead.
    """
    studies = find_studies(data)
    _check_out(out, [path.stem for path in studies], force)
    staged = staging(out if out.exists() else out.absolute().parent, "--out", out)

    def fill(folder: Path) -> None:
        for path in studies:
            export_study(path, folder, fmt)

    write_staged(staged, "--out", out, fill, _move_into)
    return [out / path.stem for path in studies]


def run(args) -> int:
    data = Path(args.data_dir)
    force = getattr(args, "force", False)
    if getattr(args, "bids", None):
        from app.cli.export_bids import export_bids

        if args.out:
            raise InputError("--bids and --out: give one (--bids writes the BIDS dataset only)")
        summary = export_bids(data, Path(args.bids), force=force,
                              authors=getattr(args, "authors", None),
                              license_=getattr(args, "license", None))
        print(summary)
        return 0
    for flag in ("authors", "license"):
        if getattr(args, flag, None) is not None:
            raise InputError(f"--{flag} is for --bids (dataset_description.json); the CSV "
                             "and Parquet exports have no such field")
    fmt = getattr(args, "format", None) or "csv"
    out = Path(args.out) if args.out else data / "export"
    for folder in export(data, out, force=force, fmt=fmt):
        n = len(list((folder / "samples").glob(f"*.{fmt}")))
        print(f"{folder.name}.sqlite -> {folder}/ (trials.{fmt}, answers.{fmt}, codebook.json, "
              f"{n} sample files)")
    return 0
