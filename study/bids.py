"""A study as a BIDS dataset (Motion-BIDS, BIDS >= 1.9): its layout, and reading it back.

``export --bids`` (``app.cli.export_bids``) writes it; ``analyze`` reads it through ``BidsStudy``,
which answers the same read calls as ``study.store.Store`` (protocol, participants, trials,
samples, answers), so the analysis of an exported dataset is the analysis of its study file.

The layout (docs/sharing.md says why each concept sits where it does):

- ``sub-<label>/motion/sub-<label>_task-<task>_tracksys-<robot>_acq-<strategy>_run-<n>_motion.tsv``
  one file per trial attempt (familiarisation and recorded, every status), ``<robot>`` the
  one it ran on (``openwrist``, ``twin``, ``linear``; ``unknown`` for a trial of a schema-1
  study file, which did not record it), its columns the codebook's samples table
  (``study.codebook.samples_table``), with ``_motion.json``, ``_channels.tsv`` and
  ``_events.tsv`` beside it. ``run`` numbers a participant's attempts of
  one task with one strategy in the order they ran;
- ``participants.tsv``: each participant's code and number, then the protocol's
  ``[[demographics]]`` (n/a: prefer not to say, or not asked);
- ``sub-<label>/sub-<label>_scans.tsv``: each motion file's trial (trial_id, kind, attempt,
  status, step, block, robot, …), the concepts BIDS has no entity for;
- ``sub-<label>/beh/sub-<label>_task-questionnaire_beh.tsv``: one row per strategy, one column
  per questionnaire item;
- ``code/lqrl-study/protocol.json``: the protocol the study ran (what ``analyze`` needs);
- ``derivatives/lqrl-study/``: the per-trial measures and the analysis (``export``), and
  ``report/`` in it, ``analyze``'s default report folder for a dataset (``REPORT``): inside a
  derivative dataset, the raw dataset stays valid.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

from hardware.control.samples import sample_dtype
from lqrl.errors import InputError
from study.codebook import SAMPLE_FLAGS, family_names, samples_table
from study.protocol import Protocol, protocol_from_json

DESCRIPTION = "dataset_description.json"
PROTOCOL = Path("code") / "lqrl-study" / "protocol.json"
#: the tracksys label of a trial whose robot was not recorded (a study file of schema 1)
UNKNOWN_ROBOT = "unknown"
QUESTIONNAIRE_TASK = "questionnaire"
DERIVATIVE = Path("derivatives") / "lqrl-study"
#: ``analyze``'s default report folder in a dataset
REPORT = DERIVATIVE / "report"


def is_bids(folder: str | Path) -> bool:
    """True for a folder holding a BIDS dataset (its dataset_description.json)."""
    return (Path(folder) / DESCRIPTION).is_file()


def label(text: str) -> str:
    """A BIDS label: letters and digits only."""
    return re.sub(r"[^A-Za-z0-9]", "", str(text))


def subject_labels(codes: list[str]) -> dict[str, str]:
    """code -> BIDS subject label: the code's letters and digits, or (when that leaves one
    empty or two alike) ``p<index>`` for all."""
    labels = {c: label(c) for c in codes}
    if all(labels.values()) and len(set(labels.values())) == len(labels):
        return labels
    return {c: f"p{k + 1:03d}" for k, c in enumerate(codes)}


def tracksys(robot: str | None) -> str:
    """The tracksys label of a trial run on ``robot`` (the store's ``trials.robot``)."""
    return label(robot) if isinstance(robot, str) and label(robot) else UNKNOWN_ROBOT


def motion_stem(sub: str, task: str, strategy: str, run: int, robot: str | None) -> str:
    """The entities of one trial's motion files (without their suffix)."""
    return (f"sub-{sub}_task-{label(task)}_tracksys-{tracksys(robot)}_acq-{label(strategy)}"
            f"_run-{run}")


def events_stem(sub: str, task: str, strategy: str, run: int) -> str:
    """The entities of one trial's events file: its motion file's but tracksys (BIDS gives
    events no tracksys entity)."""
    return f"sub-{sub}_task-{label(task)}_acq-{label(strategy)}_run-{run}"


def samples_from_frame(frame: pd.DataFrame, n_joints: int, n_params: int) -> np.ndarray:
    """A samples table (``study.codebook.samples_table``'s columns) back to the stored record
    (``hardware.control.samples.sample_dtype``); of the flags, the bits the table has a column
    for."""
    out = np.zeros(len(frame), sample_dtype(n_joints, n_params))
    joints, params = family_names(n_joints, n_params)
    out["t"] = frame["t"].to_numpy(float)
    for c in samples_table(joints, params)[1:-len(SAMPLE_FLAGS) - 1]:
        out[c.field][:, c.index] = frame[c.name].to_numpy(float)
    flags = np.zeros(len(frame), np.uint32)
    for name, bit, _ in SAMPLE_FLAGS:
        flags |= np.where(frame[name].to_numpy() != 0, bit, 0).astype(np.uint32)
    out["flags"] = flags
    out["late"] = frame["late_us"].to_numpy(float) / 1e6
    return out


def _tsv(path: Path) -> pd.DataFrame:
    return pd.read_csv(path, sep="\t", na_values=["n/a"], keep_default_na=False)


class BidsStudy:
    """A BIDS dataset written by ``export --bids``, read as a study file is (read-only)."""

    def __init__(self, folder: str | Path):
        self.path = Path(folder)
        try:
            self._protocol = protocol_from_json((self.path / PROTOCOL).read_text(),
                                                f"{self.path / PROTOCOL}")
            self._participants = _tsv(self.path / "participants.tsv")
            scans = [_tsv(p).assign(sub=p.parent.name[4:]) for p in
                     sorted(self.path.glob("sub-*/sub-*_scans.tsv"))]
        except (OSError, ValueError, KeyError) as exc:
            raise InputError(f"{self.path}: not a BIDS dataset written by lqrl-study export "
                             f"({exc})") from None
        self._codes = dict(zip(self._participants["participant_id"].str[4:],
                               self._participants["code"].astype(str), strict=True))
        self._scans = pd.concat(scans, ignore_index=True) if scans else pd.DataFrame(
            columns=["filename", "trial_id", "sub"])
        self._files = {int(r.trial_id): self.path / f"sub-{r.sub}" / r.filename
                       for r in self._scans.itertuples()}

    def close(self) -> None:
        """Nothing to close: each read opens its file."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def protocol(self) -> Protocol:
        return self._protocol

    def participants(self) -> pd.DataFrame:
        df = pd.DataFrame({"participant": self._participants["code"].astype(str),
                           "synthetic": self._participants["synthetic"].astype(bool)})
        for d in self._protocol.demographics:
            values = self._participants[d.name].astype(object)
            df[d.name] = values.where(values.notna(), None)
        return df

    def trials(self) -> pd.DataFrame:
        """One row per trial attempt (the columns the analysis reads)."""
        s = self._scans
        df = pd.DataFrame({
            "trial_id": s["trial_id"].astype(int), "participant": s["sub"].map(self._codes),
            "strategy": s["strategy"].astype(str), "task": s["task"].astype(str),
            "kind": s["kind"].astype(str), "attempt": s["attempt"].astype(int),
            "status": s["status"].astype(str), "synthetic": s["synthetic"].astype(bool),
            "n_samples": s["n_samples"].astype(int),
            "robot": s["robot"].astype(object).where(s["robot"].notna(), None)})
        return df

    def samples(self, trial_id: int) -> np.ndarray:
        path = self._files.get(int(trial_id))
        if path is None:
            raise InputError(f"{self.path}: no trial {trial_id}")
        channels = _tsv(path.with_name(path.name.replace("_motion.tsv", "_channels.tsv")))
        frame = pd.read_csv(path, sep="\t", header=None, names=list(channels["name"]),
                            dtype=float)
        n = sum(1 for name in channels["name"] if name.startswith("q_"))
        m = sum(1 for name in channels["name"] if name.startswith("theta_"))
        return samples_from_frame(frame, n, m)

    def answers(self) -> pd.DataFrame:
        items = {it.id: it for it in self._protocol.questionnaire}
        rows = []
        for path in sorted(self.path.glob(f"sub-*/beh/sub-*_task-{QUESTIONNAIRE_TASK}_beh.tsv")):
            code = self._codes[path.name.split("_")[0][4:]]
            beh = _tsv(path)
            synthetic = bool(self._participants.loc[
                self._participants["code"].astype(str) == code, "synthetic"].iloc[0])
            for r in beh.to_dict("records"):
                rows += [{"participant": code, "strategy": r["strategy"], "item": i,
                          "reverse": items[i].reverse, "value": int(r[i]),
                          "synthetic": synthetic, "topic": items[i].topic}
                         for i in items if i in r and not pd.isna(r[i])]
        return pd.DataFrame(rows, columns=["participant", "strategy", "item", "reverse", "value",
                                           "synthetic", "topic"])
