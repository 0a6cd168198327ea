"""The controller tick computes what it computed before: short trials of every study strategy
(twin with either sensor, and the linearised joints, the realistic participant pushing) against
samples recorded with the code before the hot-path work (commit f1d3cad; re-recorded when the
simulated person's model changed on purpose, issue 13).

What is guaranteed, and so what is asserted. On one machine a seeded trial is the same bit for
bit, run after run. Across x86-64 machines (and against the interpreted kernels,
``NUMBA_DISABLE_JIT=1``) it is not: compiled code, libm and BLAS may round the last bit
differently (issue 11: an Intel Xeon with AVX-512 against the AMD EPYC the reference was
recorded on). A last-bit difference in the state is invisible until it sits on an encoder
count's rounding edge; there it flips the reading by one count, the controller answers with a
torque one count's worth different, and from then on the runs differ by about that much — they
do not part further, the loop is stable. So, against the reference: time, the correct
trajectory and the flags exactly; q within one count (rad) in at most a few samples, q̇
within two (rad/s: each reading of velocities that differ by about a count rounds to a
count); u_r within the gain times those; u_h, ξ and θ (what the person and the learning made
of that torque) within 1e-3.

The reference file holds every 20th sample of each trial. Regenerate it (only when the model
itself changes on purpose) with ``python tests/hardware/test_hw_perf_equiv.py``.
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from hardware.control.controller import run_trial
from hardware.robots import owparams as ow
from hardware.robots.sim import LinearJoints
from hardware.robots.twin import OpenWristTwin
from person.models import RealisticParticipant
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


def _spec(name: str):
    _, strategy, task, _ = CASES[name]
    return dataclasses.replace(load_protocol().trial_spec(strategy, task), duration=3.0)


def trial(name: str) -> np.ndarray:
    """A 3 s trial of the paper protocol with a 0.5 s ramp (the participant pushes from then on),
    every ``EVERY``-th sample."""
    make_robot, _, _, seed = CASES[name]
    return run_trial(make_robot(), _spec(name), RealisticParticipant(seed=seed),
                     ramp=0.5)[::EVERY]


#: one encoder count (rad), and one count per second of the hardware velocity (rad/s)
COUNT = ow.RAD_PER_COUNT
#: u_h, ξ, θ: what a person's push and the learning make of a torque one count's worth off
DOWNSTREAM = 1e-3


@pytest.mark.parametrize("name", sorted(CASES))
def test_trial_samples_match_the_recorded_ones_within_what_x86_64_guarantees(name):
    expected = np.load(REFERENCE)[name]
    got = trial(name)
    assert got.dtype == expected.dtype and got.shape == expected.shape
    assert np.any(got["flags"] & 1), "the participant must push in this trial"
    for field in ("t", "xi_star", "flags"):
        np.testing.assert_array_equal(got[field], expected[field], err_msg=f"{name}: {field}")
    slack = 1e-9  # a count is a float too: rounding of count × resolution
    # q within one count; q̇ within two: once the runs differ by a count's worth of torque their
    # true velocities differ by up to about one count per second, and each reading rounds to a
    # count (seen on an AMD EPYC with AVX-512: deform_local's last sample, FE, two counts)
    for field, counts in (("q", 1), ("qd", 2)):
        off = np.abs(got[field] - expected[field])
        assert np.all(off <= counts * COUNT + slack), f"{name}: {field} > {counts} count(s) off"
    # a velocity count is small against how fast q̇ changes, so once the states differ at all
    # the velocity readings flip often; positions only where they sit on a count's edge
    off_q = np.abs(got["q"] - expected["q"]).max(axis=1)
    assert np.count_nonzero(off_q > slack) <= 0.05 * len(got), f"{name}: the runs parted"
    gain = np.abs(np.asarray(_spec(name).gain))
    counts = gain @ np.concatenate((COUNT, 2 * COUNT))
    assert np.all(np.abs(got["u_r"] - expected["u_r"]) <= counts + slack), f"{name}: u_r"
    for field in ("u_h", "xi", "theta"):
        np.testing.assert_allclose(got[field], expected[field], rtol=0, atol=DOWNSTREAM,
                                   err_msg=f"{name}: field {field}")


def test_a_seeded_trial_is_the_same_bit_for_bit_on_one_machine():
    a, b = trial("deform_local"), trial("deform_local")
    for field in a.dtype.names:
        np.testing.assert_array_equal(a[field], b[field], err_msg=field)


if __name__ == "__main__":
    REFERENCE.parent.mkdir(exist_ok=True)
    np.savez_compressed(REFERENCE, **{name: trial(name) for name in CASES})
    print(f"wrote {REFERENCE}")
