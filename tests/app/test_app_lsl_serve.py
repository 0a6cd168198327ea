"""``serve --lsl`` on the twin with the real controller process: pylsl inlets resolve both
streams; every stored sample arrives once, in order, 33 channels, each stamped with its own
tick's time (within 2 ms); the markers are the stored trials and their abort. Without --lsl
no LSL library is even loaded."""

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pylsl
import pytest
from app_helpers import PATIENCE, free_port, short_protocol, wait_for

from app.cli.serve import Served, _process_factory
from app.lab.lsl import MARKERS_STREAM, SAMPLES_STREAM, rows, use_loopback_only
from study.store import Store

use_loopback_only(f"lqrl-test-{os.getpid()}")  # before this process's first LSL call
ROOT = Path(__file__).resolve().parents[2]



def _inlet(name: str) -> pylsl.StreamInlet:
    found = pylsl.resolve_byprop("name", name, 1, 10.0)
    assert found, f"no LSL stream {name!r}"
    inlet = pylsl.StreamInlet(found[0], max_buflen=60, recover=False)
    inlet.open_stream(10.0)
    return inlet


class _Reader:
    """Pulls an inlet until told to stop, keeping (value, stamp, local_clock at arrival)."""

    def __init__(self, inlet):
        self.inlet, self.values, self.stamps = inlet, [], []

    def pull(self, until: float) -> None:
        while time.monotonic() < until:
            chunk, stamps = self.inlet.pull_chunk(timeout=0.05)
            self.values += chunk
            self.stamps += stamps


def _watch(app, polls: list, until_not_running: float) -> None:
    """While a trial runs: (local_clock just after a status read, the controller's t then)."""
    deadline = time.monotonic() + until_not_running
    while app.desk.session.state == "running" and time.monotonic() < deadline:
        st = app.keeper.status()
        now = pylsl.local_clock()
        if st.trial_running and st.moving:
            polls.append((now, st.t))
        time.sleep(0.002)


@pytest.mark.timeout(180)
def test_serve_lsl_streams_every_stored_sample_on_its_tick_and_the_trials_as_markers(tmp_path):
    args = argparse.Namespace(
        robot="twin", data=str(tmp_path), protocol=str(short_protocol(tmp_path, duration=1.0)),
        console_port=free_port(), participant_port=free_port(), participant_host="127.0.0.1",
        lsl=True)
    served = Served(args, _process_factory("twin"))
    app = served.app
    polls: list[tuple[float, float]] = []
    try:
        markers = _Reader(_inlet(MARKERS_STREAM))
        app.desk.register("P01")
        samples_inlet = _inlet(SAMPLES_STREAM)
        info = samples_inlet.info()
        assert info.channel_count() == 33 and info.nominal_srate() == 1000.0
        assert info.desc().child_value("participant") == "P01"
        assert info.desc().child_value("protocol") == app.store.protocol().name
        samples = _Reader(samples_inlet)

        app.desk.start_next()  # trial 1: runs to its end
        _watch(app, polls, 30.0)
        assert app.desk.session.state != "running"
        app.desk.start_next()  # trial 2: aborted
        assert wait_for(lambda: app.desk.session.progress()["samples"] > 200, PATIENCE)
        app.desk.abort()
        samples.pull(time.monotonic() + 2.0)
        markers.pull(time.monotonic() + 0.5)
    finally:
        served.close()

    with Store(tmp_path / "lqrl-study.sqlite") as store:
        trials = store.trials().sort_values("trial_id")
        stored = [store.samples(int(i)) for i in trials["trial_id"]]
        events = store.events()
    assert list(trials["status"]) == ["complete", "aborted"]

    # every stored sample once, in order, and nothing else
    data = np.asarray(samples.values)
    assert data.shape == (sum(map(len, stored)), 33)
    assert np.array_equal(data, rows(np.concatenate(stored)))

    # each stamp is its tick's time: never after the moment the controller showed that tick,
    # and within 2 ms of the closest such moment
    first = stored[0]
    stamps = np.asarray(samples.stamps[: len(first)])
    seen_at, seen_t = np.array(polls).T
    k = np.searchsorted(first["t"], seen_t)
    hit = (k < len(first)) & (first["t"][np.minimum(k, len(first) - 1)] == seen_t)
    assert hit.sum() >= 10, "the controller's time was not seen often enough"  # 14 at load 7
    gap = seen_at[hit] - stamps[k[hit]]
    assert gap.min() > -1e-4, "a sample is stamped later than its tick was seen"
    assert gap.min() < 2e-3, f"stamps are {1e3 * gap.min():.2f} ms or more before their ticks"
    assert np.all(np.diff(np.asarray(samples.stamps)) > 0)

    # the markers: the session, then each stored trial's start (on its first tick) and end,
    # the abort with its reason
    got = [(json.loads(v[0]), ts) for v, ts in zip(markers.values, markers.stamps, strict=True)]
    assert got[0][0] == {"event": "session_start", "detail": "registered", "participant": "P01"}
    offset = 0
    for (_, trial), trial_samples in zip(trials.iterrows(), stored, strict=True):
        mine = [(m, ts) for m, ts in got if m.get("trial_id") == trial["trial_id"]]
        start = [(m, ts) for m, ts in mine if m["event"] == "trial_start"]
        end = [m for m, _ in mine if m["event"] == "trial_end"]
        assert len(start) == 1 and len(end) == 1
        for field in ("participant", "step", "strategy", "task", "attempt", "kind"):
            assert start[0][0][field] == trial[field]
        assert end[0]["status"] == trial["status"]
        assert start[0][1] == pytest.approx(samples.stamps[offset], abs=1e-9)
        offset += len(trial_samples)
    aborts = [m for m, _ in got if m["event"] == "abort"]
    assert [m["detail"] for m in aborts] == list(events.loc[events["kind"] == "abort", "detail"])
    assert [m["detail"] for m in aborts] == ["aborted by the experimenter"]


def test_without_lsl_serve_loads_no_lsl_library():
    code = ("import sys; from app.cli.main import build_parser; import app.cli.serve; "
            "assert build_parser().parse_args(['serve']).lsl is False; "
            "assert 'pylsl' not in sys.modules, 'pylsl was imported'")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
