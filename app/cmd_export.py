"""``lqrl-study export DATA_DIR [--out DIR]``: every study in a folder as tidy CSV.

For each study file ``<name>.sqlite`` the folder ``<out>/<name>/`` holds:
``trials.csv`` (one row per recorded trial, the complete attempt), ``attempts.csv`` (every attempt:
practice, aborted, incomplete), ``answers.csv`` (one row per questionnaire answer),
``participants.csv``, ``events.csv``, ``protocol.json`` and ``samples/trial_<id>.csv`` (one row
per 1 kHz tick of each recorded trial, one column per joint or parameter). Written to a
temporary folder on ``<out>``'s file system first and renamed into place, so it appears whole or
not at all; a place it cannot write (missing, read-only, full) is one line, exit 2. An existing
``<out>/<name>/`` is replaced only when it is an earlier export left unchanged (each folder keeps
the record of what it holds, ``study.output_files``), or with ``--force`` — never when a study
file is in it.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from hardware.samples import CEDED, INTERACTING, RAMP, SAFE, SATURATED
from lqrl.errors import InputError
from study.output_files import OutputFolder
from study.store import Store, find_studies

WRIST_JOINTS = ("PS", "FE", "RU")
WRIST_PARAMS = ("a", "b", "c", "d", "e", "f", "g")


def sample_columns(joints=WRIST_JOINTS, params=WRIST_PARAMS) -> list[tuple[str, str, int]]:
    """(label, field, index) of each vector entry of a sample, in the order of export's
    columns and of the LSL samples stream: q, q̇, u_h, u_r per joint; ξ(θ) and ξ(θ*) as q then
    q̇ per joint; θ per parameter."""
    n = len(joints)
    out = []
    for field in ("q", "qd", "u_h", "u_r"):
        out += [(f"{field}_{j}", field, k) for k, j in enumerate(joints)]
    for field in ("xi", "xi_star"):
        out += [(f"{field}_q_{j}", field, k) for k, j in enumerate(joints)]
        out += [(f"{field}_qd_{j}", field, n + k) for k, j in enumerate(joints)]
    return out + [(f"theta_{p}", "theta", i) for i, p in enumerate(params)]


def samples_frame(samples: np.ndarray, joints=None, params=None) -> pd.DataFrame:
    """One row per tick; vector fields split into one column per joint (or parameter)."""
    n = samples["q"].shape[1]
    m = samples["theta"].shape[1]
    joints = joints or (WRIST_JOINTS if n == 3 else tuple(str(i) for i in range(n)))
    params = params or (WRIST_PARAMS if m == 7 else tuple(str(i) for i in range(m)))
    cols: dict[str, np.ndarray] = {"t": samples["t"]}
    for label, field, k in sample_columns(joints, params):
        cols[label] = samples[field][:, k]
    flags = samples["flags"]
    cols["interacting"] = (flags & INTERACTING) != 0
    cols["ceded"] = (flags & CEDED) != 0  # Share had the robot in the person's hands
    cols["ramp"] = (flags & RAMP) != 0
    cols["safe"] = (flags & SAFE) != 0
    cols["saturated"] = (flags & SATURATED) != 0
    cols["late_us"] = samples["late"].astype(float) * 1e6
    return pd.DataFrame(cols)


def write_samples_csv(frame: pd.DataFrame, path: Path) -> None:
    """numpy's writer (3x pandas' here): 9 significant digits, flags as 0/1."""
    fmt = ["%d" if frame[c].dtype == bool else "%.9g" for c in frame.columns]
    data = np.column_stack([frame[c].to_numpy(dtype=float) for c in frame.columns])
    np.savetxt(path, data, fmt=fmt, delimiter=",", header=",".join(frame.columns), comments="")


def _iso(df: pd.DataFrame) -> pd.DataFrame:
    df = df.copy()
    for col in df.columns:
        if isinstance(df[col].dtype, pd.DatetimeTZDtype):
            df[col] = df[col].dt.strftime("%Y-%m-%dT%H:%M:%S.%fZ")
    return df


def export_study(path: Path, out: Path) -> Path:
    """Write one study's CSV folder ``out/<stem>`` (``out`` exists); returns it."""
    folder = out / path.stem
    with Store(path, readonly=True) as store:
        folder.mkdir()
        attempts = store.trials()
        recorded = attempts[(attempts["kind"] == "recorded")
                            & (attempts["status"] == "complete")].copy()
        recorded["samples_file"] = [f"samples/trial_{int(i)}.csv" for i in recorded["trial_id"]]
        _iso(recorded).to_csv(folder / "trials.csv", index=False)
        _iso(attempts).to_csv(folder / "attempts.csv", index=False)
        _iso(store.answers()).to_csv(folder / "answers.csv", index=False)
        _iso(store.participants()).to_csv(folder / "participants.csv", index=False)
        _iso(store.events()).to_csv(folder / "events.csv", index=False)
        (folder / "protocol.json").write_text(store.protocol().to_json() + "\n")
        (folder / "samples").mkdir()
        for trial_id in recorded["trial_id"]:
            write_samples_csv(samples_frame(store.samples(int(trial_id))),
                              folder / "samples" / f"trial_{int(trial_id)}.csv")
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
        previous = OutputFolder(final)
        if previous.contains_study_file():
            raise InputError(f"--out {out}: {name}/ holds a study file; it is never replaced: "
                             "move it away or choose another --out")
        if not (force or previous.owns_everything()):
            raise InputError(f"--out {out}: {name}/ is already there and holds files this "
                             "export did not write (or that changed since); move it away or "
                             "pass --force to replace it")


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


def export(data: Path, out: Path, force: bool = False) -> list[Path]:
    """Every study of ``data`` into ``out/<stem>/``; returns the folders written.

    Written into a temporary folder (in ``out``, or beside it) and renamed into place, so a
    failure (no space, no permission) leaves nothing behind: one InputError line instead.
    """
    studies = find_studies(data)
    _check_out(out, [path.stem for path in studies], force)
    # on the file system the export ends on (renames do not cross file systems)
    place = out if out.exists() else out.absolute().parent
    try:
        staged = Path(tempfile.mkdtemp(prefix=".exporting-", dir=place))  # new: nobody's but ours
        umask = os.umask(0)
        os.umask(umask)
        staged.chmod(0o777 & ~umask)  # mkdtemp's 0700 would become the export's own mode
    except OSError as exc:
        raise InputError(f"--out {out}: cannot write the export there ({exc.strerror}); "
                         "nothing was written") from None
    try:
        for path in studies:
            export_study(path, staged)
        _move_into(staged, out)
    except OSError as exc:
        shutil.rmtree(staged, ignore_errors=True)
        raise InputError(f"--out {out}: cannot write the export there ({exc.strerror}); "
                         "nothing was written") from None
    except BaseException:
        shutil.rmtree(staged, ignore_errors=True)
        raise
    return [out / path.stem for path in studies]


def run(args) -> int:
    data = Path(args.data_dir)
    out = Path(args.out) if args.out else data / "export"
    for folder in export(data, out, force=getattr(args, "force", False)):
        n = len(list((folder / "samples").glob("*.csv")))
        print(f"{folder.name}.sqlite -> {folder}/ (trials.csv, answers.csv, {n} sample files)")
    return 0
