"""From a data folder to the analysis's tidy tables, read through ``study.store`` only — or
from a BIDS dataset written by ``export --bids`` (a folder with a dataset_description.json),
read through ``study.bids.BidsStudy``, which answers the same calls.

Every study file in the folder is read; they must share one protocol, and a participant may
appear in one file only. Of each participant's recorded trials the last complete attempt per
strategy × task is used. A participant without a complete trial for every condition is excluded
from the objective analysis, one without every questionnaire answer from the questionnaire
analysis: listwise, and listed with the reason (never silently).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from analysis import metrics
from hardware.control.trial import build_family
from lqrl.errors import InputError
from lqrl.trajectories import Trajectory
from study.bids import BidsStudy, is_bids
from study.protocol import Protocol
from study.store import Store, scan_folder

#: trials per worker task, and the study size from which the measures run in parallel
CHUNK = 6
PARALLEL_FROM = 40
MAX_WORKERS = 2
MIN_PARTICIPANTS = 3  # Mauchly's test needs n - 1 >= 2


@dataclass
class StudyData:
    """What the statistics, figures and report work from."""

    files: list[Path]
    protocol: Protocol
    family: Trajectory
    strategies: list[str]
    tasks: list[str]
    #: one row per used recorded trial: participant, strategy, task, the measures,
    #: theta_final (tuple), file, trial_id, attempt
    trials: pd.DataFrame
    #: one row per answer of the participants in the questionnaire analysis
    answers: pd.DataFrame
    #: [{"participant", "analysis": "objective"|"questionnaire", "reason"}]
    excluded: list[dict] = field(default_factory=list)
    synthetic: bool = False
    notes: list[str] = field(default_factory=list)
    #: one row per participant of the study files: participant, synthetic, then the
    #: protocol's demographic fields (None: prefer not to say, or not asked)
    people: pd.DataFrame = field(default_factory=pd.DataFrame)

    @property
    def participants(self) -> list[str]:
        return list(pd.unique(self.trials["participant"]))

    @property
    def questionnaire_participants(self) -> list[str]:
        return list(pd.unique(self.answers["participant"])) if len(self.answers) else []


def _open(path: Path) -> Store | BidsStudy:
    """A study file, or a BIDS dataset's folder, opened read-only."""
    return BidsStudy(path) if path.is_dir() else Store(path, readonly=True)


def _open_all(files: list[Path]) -> list[Store | BidsStudy]:
    stores = []
    try:
        for path in files:
            stores.append(_open(path))
    except InputError:
        for s in stores:
            s.close()
        raise
    return stores


def _check_same_protocol(stores: list[Store]) -> Protocol:
    first = stores[0]
    for other in stores[1:]:
        if other.protocol().fingerprint != first.protocol().fingerprint:
            raise InputError(
                f"{first.path.name} and {other.path.name} were run with different protocols "
                f"({first.protocol().name!r} vs {other.protocol().name!r}); put them in "
                "separate folders and analyse each on its own"
            )
    return first.protocol()


def _check_no_duplicates(stores: list[Store], tables: list[pd.DataFrame]) -> None:
    seen: dict[str, Path] = {}
    for store, participants in zip(stores, tables, strict=True):
        for code in participants["participant"]:
            if code in seen:
                raise InputError(
                    f"participant {code!r} is in both {seen[code].name} and {store.path.name}; "
                    "one participant's data must be in one study file: move one of them out "
                    "of the folder"
                )
            seen[code] = store.path


def _missing(cells: set[tuple[str, str]], have: set[tuple[str, str]]) -> str:
    gone = sorted(cells - have)
    return ", ".join(f"{s}/{t}" for s, t in gone)


def load_study(
    data_dir: str | Path,
    progress: Callable[[int, int], None] | None = None,
    while_waiting: Callable[[], None] | None = None,
    skip_damaged: bool = False,
) -> StudyData:
    """Read every study file in ``data_dir`` and compute the per-trial measures.

    ``progress(done, total)`` is called after each trial's samples are processed;
    ``while_waiting()`` once while the worker processes compute (see ``_measure_all``).
    Raises InputError (one line) when nothing can be analysed, or when a study file is
    damaged, unless ``skip_damaged`` (then it is named in the notes). Read-only: nothing is
    written into the folder, not even SQLite's -wal or -shm files.
    """
    if is_bids(data_dir):
        scan, files = None, [Path(data_dir)]
    else:
        scan = scan_folder(data_dir)
        files = scan.readable(skip_damaged, ", or pass --skip-damaged to analyse the others")
    stores = _open_all(files)
    try:
        protocol = _check_same_protocol(stores)
        parts = [s.participants() for s in stores]
        _check_no_duplicates(stores, parts)
        strategies = list(protocol.strategies)
        tasks = list(protocol.recorded_tasks)
        if not tasks:
            raise InputError(f"protocol {protocol.name!r} has no recorded tasks to analyse")
        family = build_family(protocol.trial_spec(strategies[0], tasks[0]))
        cells = {(s, t) for s in strategies for t in tasks}

        chosen, excluded, synthetic = [], [], False
        notes = [] if scan is None else [
            f"{p.name}: damaged ({why}), not read (--skip-damaged)" for p, why in scan.damaged]
        notes += [] if scan is None else [
            f"{p.name}: not an lqrl-study file, not read" for p in scan.foreign]
        all_answers = []
        for store, people in zip(stores, parts, strict=True):
            trials = store.trials()
            synthetic |= bool(people["synthetic"].any()) or bool(trials["synthetic"].any())
            rec = trials[(trials["kind"] == "recorded") & trials["task"].isin(tasks)
                         & trials["strategy"].isin(strategies)]
            n_aborted = int((rec["status"] == "aborted").sum())
            n_incomplete = int((rec["status"] == "incomplete").sum())
            if n_aborted or n_incomplete:
                notes.append(f"{store.path.name}: {n_aborted} aborted and {n_incomplete} "
                             "incomplete recorded attempts not used (redone attempts are)")
            ok = rec[(rec["status"] == "complete") & (rec["n_samples"] >= 2)]
            last = ok.sort_values("attempt").groupby(
                ["participant", "strategy", "task"], as_index=False).tail(1)
            for code in people["participant"]:
                mine = last[last["participant"] == code]
                have = set(zip(mine["strategy"], mine["task"], strict=True))
                if have != cells:
                    reason = ("no recorded trials" if not have
                              else f"missing complete recorded trials: {_missing(cells, have)}")
                    excluded.append({"participant": code, "analysis": "objective",
                                     "reason": reason})
                    continue
                for row in mine.itertuples(index=False):
                    chosen.append({"path": store.path, "trial_id": int(row.trial_id),
                                   "participant": row.participant, "strategy": row.strategy,
                                   "task": row.task, "attempt": int(row.attempt)})
            answers = store.answers()
            synthetic |= bool(answers["synthetic"].any()) if len(answers) else False
            answers["file"] = store.path.name
            all_answers.append(answers)

        codes = [c for people in parts for c in people["participant"]]
        answers_df = _questionnaire_answers(protocol, all_answers, codes, excluded)
    finally:
        for s in stores:
            s.close()

    _check_enough(data_dir, list(dict.fromkeys(j["participant"] for j in chosen)), excluded)
    columns = ["participant", "strategy", "task", *metrics.MEASURES, "theta_final", "file",
               "trial_id", "attempt"]
    trials_df = pd.DataFrame(_measure_all(chosen, protocol, progress, while_waiting),
                             columns=columns)
    nonfinite = trials_df[~np.isfinite(trials_df[list(metrics.MEASURES)]).all(axis=1)]
    for code in pd.unique(nonfinite["participant"]):
        bad = nonfinite[nonfinite["participant"] == code]
        excluded.append({"participant": code, "analysis": "objective",
                         "reason": "a measure is undefined (the robot did not move) in "
                                   + ", ".join(f"{s}/{t}" for s, t in
                                               zip(bad["strategy"], bad["task"], strict=True))})
        trials_df = trials_df[trials_df["participant"] != code]
    _check_enough(data_dir, list(pd.unique(trials_df["participant"])), excluded)
    return StudyData(files=files, protocol=protocol, family=family, strategies=strategies,
                     tasks=tasks, trials=trials_df.reset_index(drop=True), answers=answers_df,
                     excluded=excluded, synthetic=synthetic, notes=notes,
                     people=pd.concat(parts, ignore_index=True))


def _check_enough(data_dir, included: list[str], excluded: list[dict]) -> None:
    n = len(included)
    if n >= MIN_PARTICIPANTS:
        return
    who = f" ({', '.join(included)})" if n else ""
    why = "; ".join(f"{e['participant']}: {e['reason']}" for e in excluded
                    if e["analysis"] == "objective")
    raise InputError(
        f"{data_dir}: {n} participant{'s' if n != 1 else ''} with complete recorded "
        f"trials{who}; the repeated-measures analysis needs at least {MIN_PARTICIPANTS}"
        + (f" (excluded: {why})" if why else "")
    )


def _measure_chunk(jobs: list[dict], protocol: Protocol) -> list[dict]:
    """The measures of some trials (all from one study file), as rows of the trials table."""
    rows = []
    with _open(jobs[0]["path"]) as store:
        for job in jobs:
            samples = store.samples(job["trial_id"])
            task = protocol.tasks[job["task"]]
            try:
                m = metrics.trial_measures(
                    samples, Q=protocol.Q, R=protocol.R,
                    threshold=protocol.interaction_threshold, theta_star=task.theta_star)
            except ValueError as exc:
                raise InputError(
                    f"{store.path.name}: trial {job['trial_id']} ({job['participant']} "
                    f"{job['strategy']}/{job['task']}): {exc}") from None
            rows.append({"participant": job["participant"], "strategy": job["strategy"],
                         "task": job["task"], **m,
                         "theta_final": tuple(metrics.final_theta(samples).tolist()),
                         "file": store.path.name, "trial_id": job["trial_id"],
                         "attempt": job["attempt"]})
    return rows


def fork_workers(n_jobs: int) -> int:
    """How many forked worker processes to use for ``n_jobs`` jobs (< 2: work in-process).

    Linux only: forking is cheap there (the workers need not import anything) and safe;
    macOS and Windows work in-process.
    """
    if not sys.platform.startswith("linux") or "fork" not in mp.get_all_start_methods():
        return 1
    return max(1, min(os.cpu_count() or 1, MAX_WORKERS, n_jobs))


def _measure_all(jobs: list[dict], protocol: Protocol,
                 progress: Callable[[int, int], None] | None,
                 while_waiting: Callable[[], None] | None = None) -> list[dict]:
    """Every trial's measures; over worker processes (forked, one per core) for big studies.

    Each worker opens the study file itself and reads its own trials: SQLite in WAL mode
    serves concurrent readers, and no connection crosses a fork. ``while_waiting`` runs in
    this process once every worker has been forked (and before the first result is taken):
    the caller's own work, e.g. importing the statistics and plotting libraries, overlaps the
    workers'. No thread is involved and nothing forks after it starts.
    """
    chunks: list[list[dict]] = []
    for job in jobs:  # chunks of <= CHUNK trials of one file each, in order
        if chunks and chunks[-1][0]["path"] == job["path"] and len(chunks[-1]) < CHUNK:
            chunks[-1].append(job)
        else:
            chunks.append([job])
    workers = fork_workers(len(chunks))
    rows: list[dict] = []
    if len(jobs) < PARALLEL_FROM or workers < 2:
        for chunk in chunks:
            rows += _measure_chunk(chunk, protocol)
            if progress is not None:
                progress(len(rows), len(jobs))
        if while_waiting is not None:
            while_waiting()
        return rows
    with ProcessPoolExecutor(workers, mp_context=mp.get_context("fork")) as pool:
        # with the fork start method the first submit launches every worker at once
        futures = [pool.submit(_measure_chunk, chunk, protocol) for chunk in chunks]
        if while_waiting is not None:
            while_waiting()
        for future in futures:
            rows += future.result()
            if progress is not None:
                progress(len(rows), len(jobs))
    return rows


def _questionnaire_answers(protocol: Protocol, tables: list[pd.DataFrame], codes: list[str],
                           excluded: list[dict]) -> pd.DataFrame:
    """Answers of the participants who answered every item for every strategy."""
    columns = ["participant", "strategy", "item", "reverse", "value", "topic", "low", "high",
               "synthetic", "file"]
    items = {it.id: it for it in protocol.questionnaire}
    if not items:
        return pd.DataFrame(columns=columns)
    answers = pd.concat(tables, ignore_index=True)
    answers = answers[answers["item"].isin(items) & answers["strategy"].isin(protocol.strategies)]
    answers = answers.copy()
    answers["low"] = answers["item"].map(lambda i: items[i].scale[0])
    answers["high"] = answers["item"].map(lambda i: items[i].scale[1])
    answers["reverse"] = answers["item"].map(lambda i: items[i].reverse)
    need = {(s, i) for s in protocol.strategies for i in items}
    keep = []
    for code in codes:
        mine = answers[answers["participant"] == code]
        have = set(zip(mine["strategy"], mine["item"], strict=True))
        if have >= need:
            keep.append(code)
        elif not have:
            excluded.append({"participant": code, "analysis": "questionnaire",
                             "reason": "no questionnaire answers"})
        else:
            gone = sorted(need - have)
            shown = ", ".join(f"{s}/{i}" for s, i in gone[:4]) + (" ..." if len(gone) > 4 else "")
            excluded.append({"participant": code, "analysis": "questionnaire",
                             "reason": f"{len(gone)} answers missing: {shown}"})
    return answers[answers["participant"].isin(keep)][columns].reset_index(drop=True)
