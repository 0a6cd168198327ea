"""``lqrl-study export DATA_DIR [--out DIR]``: every study in a folder as tidy CSV.

For each study file ``<name>.sqlite`` the folder ``<out>/<name>/`` holds:
``trials.csv`` (one row per recorded trial, the complete attempt), ``attempts.csv`` (every attempt:
practice, aborted, incomplete), ``answers.csv`` (one row per questionnaire answer),
``participants.csv``, ``events.csv``, ``protocol.json`` and ``samples/trial_<id>.csv`` (one row
per 1 kHz tick of each recorded trial, one column per joint or parameter). Written to a
temporary folder first, so an export appears whole or not at all.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from hardware.samples import INTERACTING, RAMP, SAFE, SATURATED
from lqrl.errors import InputError
from study.store import Store, find_studies

WRIST_JOINTS = ("PS", "FE", "RU")
WRIST_PARAMS = ("a", "b", "c", "d", "e", "f", "g")


def samples_frame(samples: np.ndarray, joints=None, params=None) -> pd.DataFrame:
    """One row per tick; vector fields split into one column per joint (or parameter)."""
    n = samples["q"].shape[1]
    m = samples["theta"].shape[1]
    joints = joints or (WRIST_JOINTS if n == 3 else tuple(str(i) for i in range(n)))
    params = params or (WRIST_PARAMS if m == 7 else tuple(str(i) for i in range(m)))
    cols: dict[str, np.ndarray] = {"t": samples["t"]}
    for field in ("q", "qd", "u_h", "u_r"):
        for j, name in enumerate(joints):
            cols[f"{field}_{name}"] = samples[field][:, j]
    for field in ("xi", "xi_star"):
        for j, name in enumerate(joints):
            cols[f"{field}_q_{name}"] = samples[field][:, j]
        for j, name in enumerate(joints):
            cols[f"{field}_qd_{name}"] = samples[field][:, n + j]
    for i, name in enumerate(params):
        cols[f"theta_{name}"] = samples["theta"][:, i]
    flags = samples["flags"]
    cols["interacting"] = (flags & INTERACTING) != 0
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
    """Write one study's CSV folder ``out/<stem>``; returns it."""
    final = out / path.stem
    with Store(path, readonly=True) as store:
        out.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.stem}-", dir=out))
        try:
            attempts = store.trials()
            recorded = attempts[(attempts["kind"] == "recorded")
                                & (attempts["status"] == "complete")].copy()
            recorded["samples_file"] = [f"samples/trial_{int(i)}.csv"
                                        for i in recorded["trial_id"]]
            _iso(recorded).to_csv(tmp / "trials.csv", index=False)
            _iso(attempts).to_csv(tmp / "attempts.csv", index=False)
            _iso(store.answers()).to_csv(tmp / "answers.csv", index=False)
            _iso(store.participants()).to_csv(tmp / "participants.csv", index=False)
            _iso(store.events()).to_csv(tmp / "events.csv", index=False)
            (tmp / "protocol.json").write_text(store.protocol().to_json() + "\n")
            (tmp / "samples").mkdir()
            for trial_id in recorded["trial_id"]:
                write_samples_csv(samples_frame(store.samples(int(trial_id))),
                                  tmp / "samples" / f"trial_{int(trial_id)}.csv")
            if final.exists():
                old = final.with_name(final.name + ".old")
                shutil.rmtree(old, ignore_errors=True)
                final.replace(old)
                tmp.replace(final)
                shutil.rmtree(old, ignore_errors=True)
            else:
                tmp.replace(final)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    return final


def run(args) -> int:
    data = Path(args.data_dir)
    studies = find_studies(data)
    out = Path(args.out) if args.out else data / "export"
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a folder; choose another --out")
    for path in studies:
        folder = export_study(path, out)
        n = len(list((folder / "samples").glob("*.csv")))
        print(f"{path.name} -> {folder}/ (trials.csv, answers.csv, {n} sample files)")
    return 0
