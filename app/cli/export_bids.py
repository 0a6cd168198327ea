"""``lqrl-study export DATA_DIR --bids OUT``: the study as one BIDS dataset (Motion-BIDS for the
robot's samples, beh for the questionnaire, a derivative dataset for the measures and the
analysis), which the official validator (``bids-validator-deno``) accepts without errors.

The layout is ``study.bids``'s; every column's description, unit and levels come from the
codebook (``study.codebook``). Every study file of DATA_DIR goes into the one dataset: they must
share a protocol and hold each participant once (as ``analyze`` requires). Written into a
temporary folder beside OUT and renamed into place (``app.cli.export.write_staged``): whole or
not at all. OUT must be new, empty, or an earlier export of lqrl-study left unchanged; anything
else needs ``--force`` (never a folder holding a study file).
"""

from __future__ import annotations

import importlib.metadata
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pandas as pd

from app.cli.export import samples_frame, staging, write_samples_tsv, write_staged
from lqrl.errors import InputError
from study import bids
from study.codebook import ROBOT_NAMES, Codebook, codebook, protocol_names
from study.output_files import OutputFolder
from study.store import Store, find_studies

BIDS_VERSION = "1.10.0"
#: the codebook's units in BIDS's own spelling (CMIXF-12, as the specification asks)
BIDS_UNITS = {"N·m": "N.m", "µs": "us"}
#: where the study ran: the study file does not record it (docs/sharing.md)
INSTITUTION = {"InstitutionName": "n/a", "InstitutionAddress": "n/a",
               "InstitutionalDepartmentName": "n/a"}
#: Motion-BIDS's channel types (each gets its ``<TYPE>ChannelCount`` in _motion.json)
MOTION_TYPES = ("ACCEL", "ANGACCEL", "GYRO", "JNTANG", "LATENCY", "MAGN", "MISC", "ORNT", "POS",
                "VEL")
#: the flag spans of the samples that become events (trial_type, flag column)
SPANS = (("ramp", "ramp"), ("interaction", "interacting"), ("ceded", "ceded"),
         ("safe_state", "safe"))
#: the stored events of a trial that become events (kind -> trial_type); the interaction and
#: safe-state edges are the spans above
POINTS = {"abort": "abort", "fault": "fault", "stalls": "stall", "crash": "crash"}
EVENT_TYPES = {"ramp": "the start-up ramp (gains rising, no learning, no interaction)",
               "interaction": "a bout of interaction: ‖u_h‖ above the interaction threshold",
               "ceded": "Share had ceded the robot to the person (its gains off)",
               "safe_state": "the robot held in its safe state (e-stop, fault)",
               "abort": "the trial was aborted (the reason in detail)",
               "fault": "a fault of the robot or the controller",
               "estop": "the experimenter pressed the e-stop",
               "stall": "the 1 kHz loop stalled (> 10 ms) during the trial (count in detail)",
               "crash": "the trial was cut off by a crash"}


def _units(unit: str | None) -> str:
    return "n/a" if unit is None else BIDS_UNITS.get(unit, unit)


def _json(data) -> str:
    return json.dumps(data, indent=2, ensure_ascii=False) + "\n"


def _write_tsv(df: pd.DataFrame, path: Path) -> None:
    df.to_csv(path, sep="\t", index=False, na_rep="n/a", lineterminator="\n")


def _sidecar(book: Codebook, table: str, columns: list[str]) -> dict:
    out = {}
    for name in columns:
        entry = book.column(table, name).entry()
        if "Units" in entry:
            entry["Units"] = _units(entry["Units"])
        out[name] = entry
    return out


def _version() -> str:
    try:
        return importlib.metadata.version("lqrl-study")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def spans(t: np.ndarray, on: np.ndarray) -> list[tuple[float, float]]:
    """(onset, duration) of each run of ``on`` over the ticks at times ``t`` (a run ends at the
    time of the tick after its last, or at the last tick)."""
    on = np.asarray(on, dtype=bool)
    if not on.any():
        return []
    edges = np.diff(np.concatenate([[0], on.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    out = []
    for a, b in zip(starts, ends, strict=True):
        end = t[b] if b < len(t) else t[-1]
        out.append((float(t[a]), float(end - t[a])))
    return out


def trial_events(frame: pd.DataFrame, stored: pd.DataFrame, estops: list[float]) -> pd.DataFrame:
    """A trial's events.tsv: the spans of its flags, its stored point events, the e-stops
    pressed while it ran (trial time)."""
    rows = []
    t = frame["t"].to_numpy()
    for kind, column in SPANS:
        rows += [(on, dur, kind, "") for on, dur in spans(t, frame[column].to_numpy() != 0)]
    for ev in stored.itertuples():
        if ev.kind in POINTS:
            at = ev.t if np.isfinite(ev.t) else (t[-1] if len(t) else 0.0)
            rows.append((float(at), 0.0, POINTS[ev.kind], ev.detail))
    rows += [(at, 0.0, "estop", "from the console") for at in estops]
    df = pd.DataFrame(rows, columns=["onset", "duration", "trial_type", "detail"])
    df["detail"] = df["detail"].replace("", "n/a")
    return df.sort_values(["onset", "trial_type"], kind="stable").reset_index(drop=True)


MAX_AUTHORS = 100
MAX_CREDIT = 200  # characters of one author, or of the license


def credits(authors: str | None, license_: str | None) -> tuple[list[str] | None, str | None]:
    """``--authors "A. One; B. Two"`` and ``--license ID`` → dataset_description's Authors and
    License (None: not given, the placeholders stay). InputError for an empty or unprintable
    name, or more than ``MAX_AUTHORS``."""
    names = None
    if authors is not None:
        names = [n.strip() for n in authors.split(";")]
        if not names or any(not n for n in names):
            raise InputError("--authors: names separated by ';', none empty "
                             '(e.g. --authors "A. Author; B. Author")')
        if len(names) > MAX_AUTHORS:
            raise InputError(f"--authors: at most {MAX_AUTHORS} names, got {len(names)}")
    for what, text in [("--license", license_), *(("--authors", n) for n in names or [])]:
        if text is None:
            continue
        if not text.strip() or not text.isprintable() or len(text) > MAX_CREDIT:
            raise InputError(f"{what}: plain text of 1 to {MAX_CREDIT} characters (a license "
                             "as its SPDX identifier, e.g. CC0-1.0), got "
                             f"{text[:40]!r}{'…' if len(text) > 40 else ''}")
    return names, (license_.strip() if license_ is not None else None)


class _Writer:
    """Fills one staged BIDS folder from the study files."""

    def __init__(self, root: Path, studies: list[Path], authors: list[str] | None = None,
                 license_: str | None = None):
        self.root, self.studies = root, studies
        self.authors, self.license = authors, license_
        self.presentation = {"SoftwareName": "lqrl-study participant display",
                             "SoftwareVersion": _version()}

    def write(self) -> dict:
        stores = [Store(p, readonly=True) for p in self.studies]
        try:
            return self._write(stores)
        finally:
            for s in stores:
                s.close()

    def _write(self, stores: list[Store]) -> dict:
        protocol = stores[0].protocol()
        for other in stores[1:]:
            if other.protocol().fingerprint != protocol.fingerprint:
                raise InputError(f"{stores[0].path.name} and {other.path.name} were run with "
                                 "different protocols; export each folder on its own")
        people = pd.concat([s.participants() for s in stores], ignore_index=True)
        if people["participant"].duplicated().any():
            code = people.loc[people["participant"].duplicated(), "participant"].iloc[0]
            raise InputError(f"participant {code!r} is in two study files; one participant's "
                             "data must be in one study file")
        attempts = [s.trials() for s in stores]
        if sum(len(a) for a in attempts) == 0:
            raise InputError(f"{', '.join(p.name for p in self.studies)}: no trials were run; "
                             "there is nothing to export")
        joints, params = protocol_names(protocol)
        self.book = codebook(protocol, joints, params)
        self.protocol = protocol
        self.subs = bids.subject_labels(list(people["participant"]))
        synthetic = bool(people["synthetic"].any())
        self._description(synthetic)
        self._participants(people)
        n_files, self.measures, self.tasks_run = 0, [], set()
        for store, trials in zip(stores, attempts, strict=True):
            n_files += self._motion(store, trials)
            self._questionnaire(store)
        (self.root / bids.PROTOCOL).parent.mkdir(parents=True)
        (self.root / bids.PROTOCOL).write_text(protocol.to_json() + "\n")
        self._task_sidecars()
        self._derivative(synthetic)
        return {"participants": len(people), "motion": n_files, "synthetic": synthetic}

    # -- the top level ------------------------------------------------------------------
    def _description(self, synthetic: bool) -> None:
        what = ("simulated participants (lqrl-study simulate study) on the OpenWrist's "
                "simulated twin, not people" if synthetic else "participants")
        desc = {
            "Name": f"lqrl-study: {self.protocol.name}" + (" (simulated participants)"
                                                          if synthetic else ""),
            "BIDSVersion": BIDS_VERSION,
            "DatasetType": "raw",
            "License": self.license or "n/a (to be chosen by the study's authors before sharing)",
            "Authors": self.authors or ["n/a (the study's authors)"],
            "Keywords": ["physical human-robot interaction", "LQR+L", "OpenWrist"]
            + (["simulated participants"] if synthetic else []),
            "GeneratedBy": [{"Name": "lqrl-study", "Version": _version(),
                             "Description": f"lqrl-study export --bids of a study of {what}"}],
        }
        (self.root / bids.DESCRIPTION).write_text(_json(desc))
        (self.root / "README.md").write_text(
            f"# {desc['Name']}\n\nA study of Losey & O'Malley's LQR+L (ACM THRI 2019, "
            f"Section 7) run with lqrl-study {_version()} under the protocol "
            f"'{self.protocol.name}', with {what}.\nEach trial's 1 kHz samples of the robot are "
            "in sub-*/motion (Motion-BIDS), each participant's questionnaire in sub-*/beh, "
            "the per-trial measures and the analysis in derivatives/lqrl-study, the protocol "
            "in code/lqrl-study/protocol.json. "
            + (f"Authors: {'; '.join(self.authors)}. " if self.authors else
               "Authors: to be filled in by the study's authors before sharing. ")
            + (f"License: {self.license}.\n" if self.license else
               "License: to be chosen by the study's authors before sharing.\n"))

    def _participants(self, people: pd.DataFrame) -> None:
        df = pd.DataFrame({"participant_id": [f"sub-{self.subs[c]}" for c in people["participant"]],
                           "code": people["participant"].astype(str),
                           "number": people["number"].astype(int),
                           "synthetic": people["synthetic"].astype(bool).map(str)})
        fields = [d.name for d in self.protocol.demographics]
        for name in fields:
            df[name] = people[name].to_numpy()
        _write_tsv(df, self.root / "participants.tsv")
        side = {"participant_id": {"Description": "the participant's BIDS label: their "
                                                  "pseudonymous code, letters and digits only"}}
        side |= _sidecar(self.book, "participants", ["number", "synthetic", *fields])
        side["code"] = self.book.column("participants", "participant").entry()
        (self.root / "participants.json").write_text(_json(side))

    def _task_sidecars(self) -> None:
        """Top-level sidecars inherited by every subject's files (BIDS inheritance)."""
        scans = {"filename": {"Description": "the trial's motion file"},
                 "acq_time": {"Description": "when the trial started (UTC)"}}
        scans |= _sidecar(self.book, "attempts", SCAN_COLUMNS)
        (self.root / "scans.json").write_text(_json(scans))
        events = {"onset": {"Description": "trial time of the event's start", "Units": "s"},
                  "duration": {"Description": "how long it lasted (0 for an instant)",
                               "Units": "s"},
                  "trial_type": {"Description": "what happened", "Levels": EVENT_TYPES},
                  "detail": {"Description": "the event's detail in words, as stored"},
                  "StimulusPresentation": self.presentation}
        for task in sorted(self.tasks_run):  # a sidecar without a data file is an error
            (self.root / f"task-{bids.label(task)}_events.json").write_text(_json(events))

    # -- the derivative dataset ----------------------------------------------------------
    def _measures(self, sub: str, row, stem: str, samples: np.ndarray) -> dict:
        """One recorded trial's measures, as ``analyze`` computes them (``analysis.metrics``)."""
        from analysis import metrics

        p = self.protocol
        m = metrics.trial_measures(samples, Q=p.Q, R=p.R, threshold=p.interaction_threshold,
                                   theta_star=p.tasks[row.task].theta_star)
        return {"participant_id": f"sub-{sub}", "strategy": row.strategy, "task": row.task,
                "attempt": int(row.attempt), "trial_id": int(row.trial_id), **m,
                "motion_file": f"sub-{sub}/motion/{stem}_motion.tsv"}

    def _derivative(self, synthetic: bool) -> None:
        """derivatives/lqrl-study: every complete recorded trial's measures, and the analysis
        (``analyze``'s results.json) when the study has enough participants for it."""
        from analysis import metrics

        root = self.root / bids.DERIVATIVE
        root.mkdir(parents=True)
        desc = {"Name": f"lqrl-study measures and analysis: {self.protocol.name}",
                "BIDSVersion": BIDS_VERSION, "DatasetType": "derivative",
                "GeneratedBy": [{"Name": "lqrl-study", "Version": _version(),
                                 "Description": "analysis.metrics (per-trial measures) and "
                                                "lqrl-study analyze (results.json)"}],
                "SourceDatasets": [{"URL": "../../"}]}
        (root / bids.DESCRIPTION).write_text(_json(desc))
        columns = ["participant_id", "strategy", "task", "attempt", "trial_id",
                   *metrics.MEASURES, "motion_file"]
        _write_tsv(pd.DataFrame(self.measures, columns=columns), root / "measures.tsv")
        side = {"participant_id": {"Description": "the participant's BIDS label"},
                "motion_file": {"Description": "the trial's motion file in the raw dataset"}}
        side |= _sidecar(self.book, "measures", columns[1:-1])
        (root / "measures.json").write_text(_json(side))
        note = self._analysis(root)
        (root / "README.md").write_text(
            "# lqrl-study: measures and analysis\n\nmeasures.tsv: the measures of every "
            "complete recorded trial (analysis.metrics: the total cost J of Eq. 2-3, the "
            "interaction time, SPARC smoothness, the final parameter error), described in "
            f"measures.json. {note}\n")

    def _analysis(self, root: Path) -> str:
        from analysis import pipeline, report
        from analysis.load import load_study

        try:
            study = load_study(self.root)
        except InputError as exc:
            return f"No analysis: {exc}."
        res = pipeline.analyze(study)
        (root / "results.json").write_text(report.dumps(report.results_json(res)) + "\n")
        return ("results.json: lqrl-study analyze's results (two-way repeated-measures ANOVAs, "
                "simple effects, post hoc tests, the questionnaire), as `lqrl-study analyze` "
                "gives them on the raw dataset or the study file.")

    # -- one participant ----------------------------------------------------------------
    def _motion(self, store: Store, trials: pd.DataFrame) -> int:
        events = store.events()
        estops = events[events["kind"] == "estop"]
        n_files = 0
        for code, mine in trials.groupby("participant", sort=False):
            sub = self.subs[code]
            folder = self.root / f"sub-{sub}" / "motion"
            folder.mkdir(parents=True)
            runs: dict[tuple[str, str], int] = {}
            scans = []
            for row in mine.sort_values(["step", "attempt"]).itertuples():
                key = (row.task, row.strategy)
                self.tasks_run.add(row.task)
                runs[key] = runs.get(key, 0) + 1
                stem = bids.motion_stem(sub, row.task, row.strategy, runs[key], row.robot)
                samples = store.samples(int(row.trial_id))
                frame = samples_frame(samples)
                self._trial_files(folder, stem, row, frame, events, estops,
                                  bids.events_stem(sub, row.task, row.strategy, runs[key]))
                if row.kind == "recorded" and row.status == "complete" and len(samples) >= 2:
                    self.measures.append(self._measures(sub, row, stem, samples))
                scans.append({"filename": f"motion/{stem}_motion.tsv",
                              "acq_time": row.started_at.strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3],
                              **{c: getattr(row, c) for c in SCAN_COLUMNS}})
                n_files += 1
            df = pd.DataFrame(scans)
            df["synthetic"] = df["synthetic"].map(str)
            _write_tsv(df, self.root / f"sub-{sub}" / f"sub-{sub}_scans.tsv")
        return n_files

    def _trial_files(self, folder: Path, stem: str, row, frame: pd.DataFrame,
                     events: pd.DataFrame, estops: pd.DataFrame, events_stem: str) -> None:
        write_samples_tsv(frame, folder / f"{stem}_motion.tsv")
        columns = {c.name: c for c in self.book.tables["samples"]}
        channels = pd.DataFrame([{
            "name": name, "component": "n/a", "type": columns[name].bids_type,
            "tracked_point": columns[name].tracked_point, "units": _units(columns[name].unit),
            "description": columns[name].description} for name in frame.columns])
        _write_tsv(channels, folder / f"{stem}_channels.tsv")
        task = self.protocol.tasks[row.task]
        strategy = self.book.column("attempts", "strategy").levels[row.strategy]
        duration = float(frame["t"].iloc[-1]) if len(frame) else 0.0
        types = channels["type"].value_counts()
        side = {
            "TaskName": row.task,
            "TaskDescription": (f"{'recorded' if task.recorded else 'familiarisation'} task "
                                f"'{row.task}': the robot starts on ξ(θ0) with θ0 = "
                                f"{list(task.theta0)} and the participant corrects it towards "
                                f"ξ(θ*), θ* = {list(task.theta_star)}; strategy "
                                f"{row.strategy} ({strategy})"),
            "SamplingFrequency": round(1.0 / self.protocol.dt, 6),
            "SamplingFrequencyEffective": (round((len(frame) - 1) / duration, 3)
                                           if duration > 0 else "n/a"),
            "TrackingSystemName": ROBOT_NAMES.get(row.robot, "not recorded (a study file of "
                                                             "schema 1): the OpenWrist or its "
                                                             "twin"),
            "Manufacturer": "Rice University MAHI Lab (OpenWrist)",
            "ManufacturersModelName": "OpenWrist",
            "DeviceSerialNumber": "n/a",
            **INSTITUTION,
            "Instructions": "Correct the robot: push it so that it follows the correct "
                            "trajectory shown on the display.",
            "StimulusPresentation": self.presentation,
            "SubjectArtefactDescription": "n/a",
            "MissingValues": "nan",
            "RecordingDuration": duration,
            "RecordingType": "continuous",
            "TrackedPointsCount": len(set(channels["tracked_point"]) - {"n/a"}),
            "MotionChannelCount": int(len(channels)),
            **{f"{t}ChannelCount": int(types.get(t, 0)) for t in MOTION_TYPES},
            "SoftwareVersions": f"lqrl-study {_version()}",
        }
        (folder / f"{stem}_motion.json").write_text(_json(side))
        mine = events[events["trial_id"] == row.trial_id]
        started, ended = row.started_at, row.ended_at
        pressed = estops[(estops["participant"] == row.participant) & (estops["wall"] >= started)
                         & ((estops["wall"] <= ended) if pd.notna(ended) else True)]
        at = [float((w - started).total_seconds()) for w in pressed["wall"]]
        _write_tsv(trial_events(frame, mine, at), folder / f"{events_stem}_events.tsv")

    def _questionnaire(self, store: Store) -> None:
        answers = store.answers()
        items = [it.id for it in self.protocol.questionnaire]
        if answers.empty or not items:
            return
        for code, mine in answers.groupby("participant", sort=False):
            sub = self.subs[code]
            wide = mine.pivot_table(index="strategy", columns="item", values="value",
                                    aggfunc="last", sort=False)
            when = mine.groupby("strategy", sort=False)["answered_at"].max()
            df = pd.DataFrame({"strategy": wide.index,
                               "answered_at": [when[s].strftime("%Y-%m-%dT%H:%M:%S")
                                               for s in wide.index]})
            for item in items:
                df[item] = [("n/a" if pd.isna(v) else str(int(v)))
                            for v in wide.get(item, pd.Series(index=wide.index, dtype=float))]
            folder = self.root / f"sub-{sub}" / "beh"
            folder.mkdir(parents=True, exist_ok=True)
            stem = f"sub-{sub}_task-{bids.QUESTIONNAIRE_TASK}_beh"
            _write_tsv(df, folder / f"{stem}.tsv")
        side = {"TaskName": bids.QUESTIONNAIRE_TASK, **INSTITUTION,
                "Instructions": "Rate how much you agree with each statement about the robot "
                                "you just worked with.",
                "TaskDescription": "the questionnaire after each strategy block (Table 1 of "
                                   "the paper): agreement with each statement",
                "strategy": self.book.column("answers", "strategy").entry(),
                "answered_at": self.book.column("answers", "answered_at").entry()}
        for it in self.protocol.questionnaire:
            lo, hi = it.scale
            levels = {str(v): str(v) for v in range(lo, hi + 1)}
            levels[str(lo)] = f"{lo}: {it.anchors[0]}"
            levels[str(hi)] = f"{hi}: {it.anchors[1]}"
            side[it.id] = {"LongName": it.text,
                           "Description": f"'{it.text}' ({it.topic}; "
                           + ("reverse-keyed: scored " f"{lo + hi} − value" if it.reverse
                              else "keyed as worded") + ")",
                           "Levels": levels, "ReverseKeyed": bool(it.reverse)}
        (self.root / f"task-{bids.QUESTIONNAIRE_TASK}_beh.json").write_text(_json(side))


SCAN_COLUMNS = ["trial_id", "strategy", "task", "kind", "attempt", "status", "step", "block",
                "n_samples", "synthetic", "robot"]


def _check_out(out: Path, force: bool) -> None:
    """OUT is new, an empty folder, an earlier export left unchanged, or (``force``) any folder
    without a study file in it."""
    if os.path.lexists(out) and (out.is_symlink() or not out.is_dir()):
        raise InputError(f"--bids {out}: is already there and is not a folder; choose another "
                         "--bids")
    OutputFolder(out, "--bids", "the BIDS dataset").check()
    if not out.exists() or not any(out.iterdir()):
        return
    OutputFolder(out, "--bids", force=force).check_replaceable()


def _replace(staged: Path, out: Path) -> None:
    """``staged`` becomes ``out`` (renames: whole or not at all)."""
    if out.exists():
        old = staged.with_name(staged.name + ".old")
        out.replace(old)
        staged.replace(out)
        shutil.rmtree(old, ignore_errors=True)
    else:
        staged.replace(out)


def export_bids(data: Path, out: Path, force: bool = False, authors: str | None = None,
                license_: str | None = None) -> str:
    """Every study of ``data`` as one BIDS dataset at ``out``; a one-line summary.
    ``authors`` ("A. One; B. Two") and ``license_`` (an SPDX identifier) fill
    dataset_description.json and the README; without them placeholders say they are due."""
    names, license_ = credits(authors, license_)
    studies = find_studies(data)
    _check_out(out, force)
    staged = staging(out.absolute().parent, "--bids", out)
    info: dict = {}

    def fill(root: Path) -> None:
        info.update(_Writer(root, studies, names, license_).write())
        OutputFolder(root).record_all()

    write_staged(staged, "--bids", out, fill, _replace)
    kind = "simulated participants" if info["synthetic"] else "participants"
    return (f"{', '.join(p.name for p in studies)} -> {out}/ (BIDS {BIDS_VERSION}: "
            f"{info['participants']} {kind}, {info['motion']} motion files, "
            "derivatives/lqrl-study)")
