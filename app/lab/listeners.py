"""Who else hears what the study records: listeners, such as Lab Streaming Layer outlets
(app.lab.lsl).

A listener is any object with two methods:

- ``samples(batch, trial)``: every batch of a trial's samples, exactly as it was committed to the
  store (the structured array of ``hardware.control.samples.sample_dtype``), with ``trial`` a dict
  of
  participant (code), step (the plan's step index, from 0, as stored), strategy, task, attempt,
  trial_id and kind (familiarisation / recorded);
- ``event(kind, detail, info)``: one of ``EVENTS`` with a line of ``detail`` and an ``info`` dict
  (participant, and for a trial's events the trial's fields as above).

The events: ``session_start`` (a participant registered or opened), ``session_end`` (the
experimenter ended the session), ``trial_start``, ``trial_end`` (info's status is complete or
aborted, its reason the abort's or fault's text), ``abort`` (detail: the reason), ``fault`` (the
controller entered its safe or fault state; detail: its text), ``estop`` and ``questionnaire``
(submitted; detail: the strategy asked about).

Listeners are passed in when the app is built (``app.runtime.rooms.StudyApp(listeners=[...])``).
They
are called in the thread that stores, under the session's lock: a listener must be quick. One
that raises is logged once and skipped for that call; recording never stops for it.
"""

from __future__ import annotations

import threading
import traceback
from collections.abc import Callable, Iterable

import numpy as np

EVENTS = ("session_start", "session_end", "trial_start", "trial_end", "abort", "fault",
          "estop", "questionnaire")
TRIAL_FIELDS = ("participant", "step", "strategy", "task", "attempt", "trial_id", "kind")


class Listeners:
    """The listeners of one app, called so that none of them can break the recording."""

    def __init__(self, listeners: Iterable = (), log: Callable[[str], None] = print):
        self._listeners = list(listeners)
        self._log = log
        self._failed: set[int] = set()  # listeners already logged
        self._lock = threading.Lock()

    def samples(self, batch: np.ndarray, trial: dict) -> None:
        for listener in self._listeners:
            self._call(listener, "samples", batch, dict(trial))

    def event(self, kind: str, detail: str, info: dict) -> None:
        for listener in self._listeners:
            self._call(listener, "event", kind, detail, dict(info))

    def _call(self, listener, method: str, *args) -> None:
        try:
            getattr(listener, method)(*args)
        except Exception as exc:
            with self._lock:
                first = id(listener) not in self._failed
                self._failed.add(id(listener))
            if first:
                where = traceback.extract_tb(exc.__traceback__)[-1]
                self._log(f"lqrl-study: listener {type(listener).__name__}.{method} failed "
                          f"({type(exc).__name__}: {exc}, {where.filename}:{where.lineno}); "
                          "recording goes on, further failures of it are not logged")


class StoreTap:
    """The study file as the session manager writes it, telling the listeners what was stored.

    Everything else is the store's own (``getattr``): reads, lookups, events.
    """

    def __init__(self, store, listeners: Listeners):
        self._store = store
        self._listeners = listeners
        self._trials: dict[int, dict] = {}

    def __getattr__(self, name):
        return getattr(self._store, name)

    def _code(self, participant_id: int) -> str | None:
        known = self._store.participants()
        row = known[known["participant_id"] == participant_id]
        return str(row["participant"].iloc[0]) if len(row) else None

    def begin_trial(self, **kw) -> tuple[int, int]:
        trial_id, attempt = self._store.begin_trial(**kw)
        trial = {"participant": self._code(kw["participant_id"]), "step": kw["step"],
                 "strategy": kw["strategy"], "task": kw["task"], "attempt": attempt,
                 "trial_id": trial_id, "kind": kw["kind"]}
        self._trials[trial_id] = trial
        self._listeners.event("trial_start", f"{trial['strategy']}/{trial['task']} attempt "
                                             f"{attempt}", trial)
        return trial_id, attempt

    def append_samples(self, trial_id: int, samples: np.ndarray, batch_size: int = 1_000_000):
        self._store.append_samples(trial_id, samples, batch_size)
        if len(samples) and trial_id in self._trials:
            self._listeners.samples(samples, self._trials[trial_id])

    def finish_trial(self, trial_id: int, status: str, stats: dict | None = None, events=()):
        self._store.finish_trial(trial_id, status, stats, events)
        trial = self._trials.pop(trial_id, None)
        if trial is None:
            return
        reasons = [(kind, detail) for _, kind, detail in events if kind in ("abort", "fault")]
        reason = reasons[-1][1] if reasons else ""
        if status == "aborted":
            self._listeners.event("abort", reason, trial)
        self._listeners.event("trial_end", status, {**trial, "status": status, "reason": reason})
