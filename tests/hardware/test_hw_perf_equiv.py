"""The sped-up controller tick computes what it computed before: short trials of every study
strategy (twin with either sensor, and the linearised joints, the realistic participant pushing)
against samples recorded with the code before the hot-path work (commit f1d3cad).

The reference file holds every 20th sample of each trial. Regenerate it (only when the model
itself changes on purpose) with ``python tests/hardware/test_hw_perf_equiv.py``.
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from hardware.controller import run_trial
from hardware.participants import RealisticParticipant
from hardware.sim import LinearJoints
from hardware.twin import OpenWristTwin
from study.protocol import load_protocol

REFERENCE = Path(__file__).with_name("data") / "perf_equiv_reference.npz"
EVERY = 20

# name: (robot factory, strategy, task, participant seed)
CASES = {
    "lqrl_global": (lambda: OpenWristTwin(seed=3), "lqrl", "global", 11),
    "lqrl_timing": (lambda: OpenWristTwin(seed=4), "lqrl", "timing", 12),
    "share_global": (lambda: OpenWristTwin(seed=5), "share", "global", 13),
    "deform_local": (lambda: OpenWristTwin(seed=6), "deform", "local", 14),
    "lqrl_current_sense": (lambda: OpenWristTwin(seed=7, sensor="current"), "lqrl", "global", 15),
    "lqrl_linear": (
        lambda: LinearJoints([0.01254, 0.00739, 0.0030], [0.0252, 0.0019, 0.0029]),
        "lqrl", "local", 16,
    ),
}


def trial(name: str) -> np.ndarray:
    """A 3 s trial of the paper protocol with a 0.5 s ramp (the participant pushes from then on),
    every ``EVERY``-th sample."""
    make_robot, strategy, task, seed = CASES[name]
    spec = dataclasses.replace(load_protocol().trial_spec(strategy, task), duration=3.0)
    return run_trial(make_robot(), spec, RealisticParticipant(seed=seed), ramp=0.5)[::EVERY]


@pytest.mark.parametrize("name", sorted(CASES))
def test_trial_samples_match_the_code_before_the_speed_up(name):
    expected = np.load(REFERENCE)[name]
    got = trial(name)
    assert got.dtype == expected.dtype and got.shape == expected.shape
    assert np.any(got["flags"] & 1), "the participant must push in this trial"
    for field in expected.dtype.names:
        np.testing.assert_allclose(got[field], expected[field], rtol=1e-12, atol=1e-12,
                                   err_msg=f"{name}: field {field}")


if __name__ == "__main__":
    REFERENCE.parent.mkdir(exist_ok=True)
    np.savez_compressed(REFERENCE, **{name: trial(name) for name in CASES})
    print(f"wrote {REFERENCE}")
