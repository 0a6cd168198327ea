"""Lab Streaming Layer outlets for ``serve --lsl`` (issue 15): the study's samples and markers on
the lab's common clock, beside EMG, motion capture or EEG (LabRecorder writes them all to one
XDF file).

Two outlets:

- ``lqrl-study samples``: one float64 sample per 1 kHz tick of a trial (nominal rate 1000 Hz),
  ``channels()``: t, the state x = [q; q̇] and the torques u_h, u_r of Eq. 1, ξ(θ) and ξ(θ*)
  (the trajectory and the correct one, Eq. 4), θ (the wrist family's parameters, §4.3) and
  the flags — named as ``lqrl-study export`` names its samples CSV columns, with their units,
  and the participant code and protocol in the stream's XML description. It is opened when a
  participant's session starts (the description is fixed for an outlet's life) and keeps one
  ``source_id`` so a recorder that was connected finds it again.
- ``lqrl-study markers``: irregular string markers, one JSON object each (``"event"``, the
  stored ``"detail"`` and the trial's participant, step, strategy, task, attempt, trial_id and
  kind when there is one): session start and end, trial start and end, abort with its reason,
  fault, e-stop, questionnaire submitted. Open for the whole run.

Time stamps: each sample carries its controller tick's own time. The loop stamps a trial's
ticks with ``time.monotonic()`` in its process; a sample's tick is the trial's origin (the
monotonic time of trial time 0, which the controller reports, ``origin``) plus its ``t``, and
it is put on the LSL clock (``pylsl.local_clock()``) with an offset measured at start (both are
CLOCK_MONOTONIC on Linux: the offset is then ~0). On the twin a loop stall over 10 ms pauses
simulated time, so the origin moves on at the STALLED tick: samples before it keep the old
origin, from it on the new one (the origin is read again only then; two stalls within one
batch of ≤ 50 ms, or one just after the drain, give the samples after the first the later
origin). A trial-start marker carries its trial's first tick's time, a trial-end marker its
last tick's; other markers the moment they are reported.

The recorder hands over every batch it stores (``samples``) and every event (``event``): both
only queue, and one thread of this module does all LSL work (outlets, pushes in chunks), so
neither the recorder nor the 1 kHz loop (another process) ever waits on the network.
"""

from __future__ import annotations

import json
import queue
import socket
import threading
import time
import traceback
from collections.abc import Callable

import numpy as np
import pylsl

from hardware.control.samples import STALLED
from lqrl.errors import InputError
from study.codebook import FLAG_BITS, WRIST_JOINTS, WRIST_PARAMS, WRIST_THETA_UNITS, lsl_channels

SAMPLES_STREAM = "lqrl-study samples"
MARKERS_STREAM = "lqrl-study markers"
RATE_HZ = 1000.0
#: the sample fields on the stream, in order (the stored record's, without its lateness)
FIELDS = ("t", "q", "qd", "u_h", "u_r", "xi", "xi_star", "theta", "flags")
TRIAL_START, TRIAL_END = "trial_start", "trial_end"


def use_loopback_only(session: str) -> None:
    """Keep this process's LSL on the machine (loopback, IPv4, machine-scope discovery, its own
    session id: another program's streams are not seen, nor its own elsewhere) — for the
    benchmark and the tests. Effective only before the process's first LSL call; ``serve``
    never calls it: there liblsl reads the lab's own configuration (lsl_api.cfg, LSLAPICFG)."""
    pylsl.set_config_content(
        "[ports]\nIPv6 = disable\n[multicast]\nResolveScope = machine\n"
        f"ListenAddress = 127.0.0.1\n[lab]\nSessionID = {session}\n[log]\nlevel = -3\n")


def channels(joints=WRIST_JOINTS, params=WRIST_PARAMS,
             theta_units=WRIST_THETA_UNITS) -> list[tuple[str, str, str]]:
    """(label, unit, type) of every channel of the samples stream, in ``FIELDS`` order: the
    codebook's (``study.codebook.lsl_channels``: the names of ``export``'s samples columns)."""
    return lsl_channels(joints, params, theta_units)


def rows(batch: np.ndarray) -> np.ndarray:
    """The stored samples (``hardware.control.samples.sample_dtype``) as the stream's float64
    rows."""
    cols = [np.asarray(batch[f], dtype=np.float64).reshape(len(batch), -1) for f in FIELDS]
    return np.hstack(cols)


def clock_offset(tries: int = 25) -> float:
    """``pylsl.local_clock() − time.monotonic()``, from the closest of ``tries`` reads of one
    clock between two of the other (0 within a microsecond when both are CLOCK_MONOTONIC)."""
    best = None
    for _ in range(tries):
        a = time.monotonic()
        lsl = pylsl.local_clock()
        b = time.monotonic()
        if best is None or b - a < best[0]:
            best = (b - a, lsl - 0.5 * (a + b))
    return best[1]


def tick_times(t: np.ndarray, flags: np.ndarray, origin: float, before: float | None) -> np.ndarray:
    """Each sample's tick on the monotonic clock: ``origin + t``; with ``before`` (the origin
    the trial had at its previous batch) and a STALLED sample in the batch, the samples before
    the first STALLED one keep ``before`` (the origin moved on at that stall)."""
    out = origin + np.asarray(t, dtype=np.float64)
    if before is not None and before != origin:
        stalled = np.flatnonzero(np.asarray(flags) & STALLED)
        if len(stalled):
            k = stalled[0]
            out[:k] = before + np.asarray(t[:k], dtype=np.float64)
    return out


class _Trial:
    """What the outlets keep about the trial whose samples are coming."""

    def __init__(self, info: dict):
        self.info = info
        self.origin: float | None = None
        self.last: float | None = None  # the LSL time of its last sample pushed
        self.start_marker: str | None = None  # waits for the first sample's time


class LslOutlets:
    """The listener ``serve --lsl`` gives the recorder (``samples``, ``event``); ``close()``.

    ``origin()`` returns the running trial's origin on the monotonic clock (the controller's
    status ``origin``), or None when it cannot tell; ``protocol`` names the protocol in the
    samples stream's description; ``source`` keeps the streams' ``source_id`` the same across
    serve's runs on one study file (a recorder reconnects to them).
    """

    def __init__(self, protocol: str, origin: Callable[[], float | None], *,
                 source: str = "", joints=WRIST_JOINTS, params=WRIST_PARAMS):
        self.protocol = protocol
        self.origin = origin
        self.channels = channels(joints, params)
        self.source = f"lqrl-study@{socket.gethostname()}:{source}"
        self.offset = clock_offset()
        self.participant: str | None = None
        self._trials: dict[int, _Trial] = {}
        self._lock = threading.Lock()  # the recorder and the console's threads report
        self._work: queue.SimpleQueue = queue.SimpleQueue()
        self._samples: pylsl.StreamOutlet | None = None
        self.pushed = 0  # samples pushed (read by tests and the benchmark)
        self.cpu = 0.0  # CPU seconds the LSL thread spent on its work (the benchmark's)
        try:
            info = pylsl.StreamInfo(MARKERS_STREAM, "Markers", 1, pylsl.IRREGULAR_RATE,
                                    pylsl.cf_string, f"{self.source}:markers")
            info.desc().append_child_value("protocol", protocol)
            self._markers = pylsl.StreamOutlet(info)
        except Exception as exc:  # e.g. a lab's lsl_api.cfg that liblsl cannot use
            raise InputError(f"--lsl: could not open the LSL outlets ({exc}); check the LSL "
                             "configuration (lsl_api.cfg, LSLAPICFG)") from None
        self._thread = threading.Thread(target=self._run, name="lsl-outlets", daemon=True)
        self._thread.start()

    # -- what the recorder calls ----------------------------------------------------------------
    def samples(self, batch: np.ndarray, trial: dict) -> None:
        """A batch of a trial's samples as stored: queued with each tick's LSL time."""
        if batch is None or len(batch) == 0:
            return
        with self._lock:
            tr = self._trial(trial)
            before = now = tr.origin
            # the origin is set at the trial's start and moves only at a STALLED tick
            if before is None or np.any(batch["flags"] & STALLED):
                now = self.origin()
            if now is None:  # the controller cannot say: keep what it said, else the newest
                now = before if before is not None else time.monotonic() - float(batch["t"][-1])
            tr.origin = now
            stamps = tick_times(batch["t"], batch["flags"], now, before) + self.offset
            self._work.put(("samples", rows(batch), stamps.tolist(), tr))

    def event(self, kind: str, detail: str = "", info: dict | None = None) -> None:
        """One marker (see the module docstring); a session start opens the samples outlet."""
        info = dict(info or {})
        code = info.get("participant")
        text = json.dumps({"event": kind, "detail": detail or "", **info}, default=str,
                          ensure_ascii=False)
        trial_id = info.get("trial_id")
        with self._lock:
            if code is not None and code != self.participant:
                self.participant = code
                self._work.put(("open", code))
            if kind == TRIAL_START and trial_id is not None:
                self._trial(info).start_marker = text  # stamped with its first sample
            elif kind == TRIAL_END and trial_id is not None:
                self._work.put(("end", text, self._trials.pop(int(trial_id), None)))
            else:
                tr = self._trials.get(int(trial_id)) if trial_id is not None else None
                self._work.put(("marker", text, tr))

    def close(self) -> None:
        """Push what is queued, then close both outlets (recorders see the streams end)."""
        self._work.put(("close",))
        self._thread.join(5.0)

    # -- the LSL thread ---------------------------------------------------------------------------
    def _trial(self, info: dict) -> _Trial:  # under the lock
        trial_id = int(info["trial_id"])
        tr = self._trials.get(trial_id)
        if tr is None:
            tr = self._trials[trial_id] = _Trial(dict(info))
        return tr

    def _run(self) -> None:
        while True:
            job = self._work.get()
            if job[0] == "close":
                break
            began = time.thread_time()
            try:
                self._do(job)
            except Exception:  # one bad push must not end the streams
                traceback.print_exc()
            self.cpu += time.thread_time() - began
        self._samples = self._markers = None

    def _do(self, job) -> None:
        what = job[0]
        if what == "open":
            self._samples = self._open_samples(job[1])
        elif what == "samples":
            _, data, stamps, tr = job
            self._start_marker(tr, stamps[0])
            if self._samples is None:  # samples before any session start: open for them
                self._samples = self._open_samples(tr.info.get("participant"))
            self._samples.push_chunk(data, stamps)
            tr.last = stamps[-1]
            self.pushed += len(data)
        else:  # a marker; a trial's end on its last tick
            _, text, tr = job
            now = pylsl.local_clock()
            self._start_marker(tr, now)
            at = tr.last if what == "end" and tr is not None and tr.last is not None else now
            self._markers.push_sample([text], at)

    def _start_marker(self, tr: _Trial | None, at: float) -> None:
        """The trial's start marker, still waiting for its first sample, goes first (``at``)."""
        if tr is not None and tr.start_marker is not None:
            self._markers.push_sample([tr.start_marker], at)
            tr.start_marker = None

    def _open_samples(self, participant: str | None) -> pylsl.StreamOutlet:
        info = pylsl.StreamInfo(SAMPLES_STREAM, "Robot", len(self.channels), RATE_HZ,
                                pylsl.cf_double64, f"{self.source}:samples")
        desc = info.desc()
        desc.append_child_value("participant", participant or "")
        desc.append_child_value("protocol", self.protocol)
        desc.append_child_value("manufacturer", "lqrl-study")
        chans = desc.append_child("channels")
        for label, unit, kind in self.channels:
            ch = chans.append_child("channel")
            ch.append_child_value("label", label)
            ch.append_child_value("unit", unit)
            ch.append_child_value("type", kind)
        bits = desc.append_child("flags")
        for name, bit in FLAG_BITS.items():
            bits.append_child_value(name, str(bit))
        self._samples = None  # the old outlet (another participant) closes as it is dropped
        return pylsl.StreamOutlet(info)
