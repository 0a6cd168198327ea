"""The human-torque estimate: negation, scipy's Butterworth, soft deadband, streaming."""

import numpy as np
import pytest
from scipy import signal

from hardware.control.estimator import HumanTorqueEstimator, soft_deadband
from lqrl.errors import InputError


def test_streaming_filter_equals_scipys_lfilter_on_the_negated_signal():
    rng = np.random.default_rng(0)
    x = rng.normal(0.0, 1.0, (3000, 3))
    est = HumanTorqueEstimator(dt=1e-3, deadband=[0.0, 0.0, 0.0])
    out = np.array([est.update(row) for row in x])
    b, a = signal.butter(2, 0.05)
    np.testing.assert_allclose(out, signal.lfilter(b, a, -x, axis=0), atol=1e-12)


def test_a_steady_push_reads_as_the_opposite_motor_torque_less_the_deadband():
    est = HumanTorqueEstimator()
    for _ in range(500):
        u = est.update([-1.0, 0.5, -0.1])  # motors resisting a person
    np.testing.assert_allclose(u, [0.7, -0.3, 0.0], atol=1e-9)


def test_25_hz_cutoff_passes_slow_pushes_and_removes_fast_noise():
    t = np.arange(0, 2.0, 1e-3)
    est = HumanTorqueEstimator(deadband=[0.0] * 3)
    slow = np.array([est.update([np.sin(2 * np.pi * 2 * tt)] * 3) for tt in t])
    est.reset()
    fast = np.array([est.update([np.sin(2 * np.pi * 200 * tt)] * 3) for tt in t])
    assert np.abs(slow[1000:, 0]).max() > 0.95
    assert np.abs(fast[1000:, 0]).max() < 0.03


def test_soft_deadband_is_continuous_and_reset_forgets():
    x = np.array([-0.5, -0.3, 0.0, 0.29, 0.31, 1.0])
    np.testing.assert_allclose(soft_deadband(x, 0.3), [-0.2, 0.0, 0.0, 0.0, 0.01, 0.7], atol=1e-12)
    est = HumanTorqueEstimator()
    for _ in range(100):
        est.update([5.0, 5.0, 5.0])
    est.reset()
    np.testing.assert_array_equal(est.update([0.0, 0.0, 0.0]), 0.0)


def test_bad_settings_are_refused():
    with pytest.raises(InputError, match="Nyquist"):
        HumanTorqueEstimator(dt=1e-3, cutoff=600.0)
    with pytest.raises(InputError, match="period"):
        HumanTorqueEstimator(dt=0.0)


def test_the_protocols_filter_is_scipys_butterworth_design():
    """``BUTTER`` holds scipy's design of the protocol's filter (to the last bit with the scipy
    it was taken from; within 4 ulp with another, whose last bits may differ: then the table,
    the protocol's record, stays and this says so)."""
    from hardware.control.estimator import BUTTER, butter

    for (order, wn), (b, a) in BUTTER.items():
        sb, sa = signal.butter(order, wn)
        np.testing.assert_array_max_ulp(np.array(b), sb, maxulp=4)
        np.testing.assert_array_max_ulp(np.array(a), sa, maxulp=4)
        got_b, got_a = butter(order, wn)
        assert got_b.tolist() == list(b) and got_a.tolist() == list(a)
    assert BUTTER[2, 25.0 / 500.0] is BUTTER[2, 0.05]  # what the estimator asks at 1 kHz
    b, a = butter(3, 0.1)  # any other design: scipy's
    sb, sa = signal.butter(3, 0.1)
    assert b.tolist() == sb.tolist() and a.tolist() == sa.tolist()


def test_making_the_protocols_estimator_does_not_import_scipy_signal():
    import subprocess
    import sys

    code = ("import sys; from hardware.control.estimator import HumanTorqueEstimator; "
            "HumanTorqueEstimator(); print('scipy.signal' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.stdout.strip() == "False", done.stderr
