"""serve --lsl's outlets on their own (app.lab.lsl): a pylsl inlet receives every sample once, in
order, on its tick's time, with the channels described; markers carry the trial's fields."""

import json
import os
import time

import numpy as np
import pylsl
import pytest

from app.lab.lsl import (
    MARKERS_STREAM,
    SAMPLES_STREAM,
    LslOutlets,
    channels,
    rows,
    tick_times,
    use_loopback_only,
)
from hardware.control.samples import STALLED, sample_dtype

use_loopback_only(f"lqrl-test-{os.getpid()}")  # before this process's first LSL call


def inlet(name: str, timeout: float = 10.0) -> pylsl.StreamInlet:
    found = pylsl.resolve_byprop("name", name, 1, timeout)
    assert found, f"no LSL stream {name!r} within {timeout} s"
    got = pylsl.StreamInlet(found[0], max_buflen=60, recover=False)
    got.open_stream(timeout)
    return got


def pull_all(got: pylsl.StreamInlet, n: int, timeout: float = 10.0):
    data, stamps = [], []
    deadline = time.monotonic() + timeout
    while sum(len(d) for d in data) < n and time.monotonic() < deadline:
        chunk, ts = got.pull_chunk(timeout=0.2)
        if ts:
            data.append(np.asarray(chunk))
            stamps += ts
    return (np.concatenate(data) if data else np.zeros((0, 0))), np.asarray(stamps)


def pull_markers(got: pylsl.StreamInlet, n: int, timeout: float = 10.0):
    out = []
    deadline = time.monotonic() + timeout
    while len(out) < n and time.monotonic() < deadline:
        sample, ts = got.pull_sample(timeout=0.2)
        if sample is not None:
            out.append((json.loads(sample[0]), ts))
    return out


def _batch(t0: int, n: int) -> np.ndarray:
    b = np.zeros(n, sample_dtype(3, 7))
    b["t"] = (t0 + np.arange(n)) * 1e-3
    b["q"] = np.random.default_rng(t0).normal(size=(n, 3))
    b["theta"][:, 6] = 1.0
    b["flags"] = 3
    return b


TRIAL = {"participant": "P07", "step": 2, "strategy": "lqrl", "task": "global", "attempt": 1,
         "trial_id": 11, "kind": "recorded"}


def test_channels_match_the_stored_record():
    labels = [c[0] for c in channels()]
    assert len(labels) == 33 == rows(_batch(0, 2)).shape[1]
    assert labels[:4] == ["t", "q_PS", "q_FE", "q_RU"]
    assert labels[-1] == "flags" and "xi_star_qd_RU" in labels and "theta_g" in labels


def test_a_stall_moves_the_origin_at_the_stalled_tick():
    t = np.arange(6) * 1e-3
    flags = np.zeros(6, np.uint32)
    flags[3] = STALLED
    got = tick_times(t, flags, 10.020, 10.0)
    assert np.allclose(got[:3], 10.0 + t[:3]) and np.allclose(got[3:], 10.020 + t[3:])
    assert np.allclose(tick_times(t, np.zeros(6, np.uint32), 10.0, 10.0), 10.0 + t)


@pytest.mark.timeout(60)
def test_samples_and_markers_reach_an_inlet():
    origin = time.monotonic()
    outlets = LslOutlets("paper", lambda: origin, source="test")
    try:
        markers = inlet(MARKERS_STREAM)
        assert markers.info().desc().child_value("protocol") == "paper"
        outlets.event("session_start", "", {"participant": "P07"})
        samples = inlet(SAMPLES_STREAM)
        info = samples.info()
        assert info.channel_count() == 33 and info.nominal_srate() == 1000.0
        assert info.channel_format() == pylsl.cf_double64
        assert info.desc().child_value("participant") == "P07"
        assert info.get_channel_labels() == [c[0] for c in channels()]
        assert info.get_channel_units()[1] == "rad" and info.get_channel_units()[7] == "N·m"
        assert pull_markers(markers, 1)[0][0] == {"event": "session_start", "detail": "",
                                                 "participant": "P07"}

        outlets.event("trial_start", "", TRIAL)
        batches = [_batch(0, 37), _batch(37, 50), _batch(87, 13)]
        for b in batches:
            outlets.samples(b, TRIAL)
        outlets.event("trial_end", "complete", TRIAL)
        data, stamps = pull_all(samples, 100)
        stored = np.concatenate(batches)
        assert data.shape == (100, 33)  # each once, none lost, in order
        assert np.array_equal(data, rows(stored))
        tick = origin + stored["t"] + outlets.offset
        assert np.max(np.abs(stamps - tick)) < 1e-6
        (start, t_start), (end, t_end) = pull_markers(markers, 2)
        assert start == {"event": "trial_start", "detail": "", **TRIAL}
        assert end["event"] == "trial_end" and end["detail"] == "complete"
        assert t_start == pytest.approx(stamps[0], abs=1e-9)
        assert t_end == pytest.approx(stamps[-1], abs=1e-9)
        assert outlets.pushed == 100
    finally:
        outlets.close()


@pytest.mark.timeout(60)
def test_a_trial_aborted_before_its_first_sample_still_starts_first():
    outlets = LslOutlets("paper", lambda: None, source="test-early-abort")
    try:
        markers = inlet(MARKERS_STREAM)
        trial = {**TRIAL, "trial_id": 12}
        outlets.event("trial_start", "", trial)
        outlets.event("abort", "the controller did not start", trial)
        outlets.event("trial_end", "aborted", trial)
        got = pull_markers(markers, 3)
        assert [m["event"] for m, _ in got] == ["trial_start", "abort", "trial_end"]
        assert got[1][0]["detail"] == "the controller did not start"
        assert got[0][1] <= got[1][1] <= got[2][1]
    finally:
        outlets.close()


@pytest.mark.timeout(60)
def test_the_origin_is_read_again_at_a_stall_and_moves_there():
    origins = [100.0]
    outlets = LslOutlets("paper", lambda: origins[0], source="test-stall")
    try:
        outlets.event("session_start", "", {"participant": "P07"})
        samples = inlet(SAMPLES_STREAM)
        outlets.samples(_batch(0, 10), TRIAL)
        origins[0] = 100.025  # the twin's time paused 25 ms at the tick of t = 15 ms
        outlets.samples(_batch(10, 10), TRIAL)  # no stall in it: its origin is the trial's
        stalled = _batch(20, 10)
        stalled["flags"][5] |= STALLED
        outlets.samples(stalled, TRIAL)
        _, stamps = pull_all(samples, 30)
        t = np.arange(30) * 1e-3
        expected = np.where(np.arange(30) < 25, 100.0, 100.025) + t + outlets.offset
        assert np.allclose(stamps, expected, atol=1e-9, rtol=0)
    finally:
        outlets.close()
