"""SPARC (docs/design.md §4): the published check value and the behaviour an analyst relies on."""

import math

import numpy as np
import pytest

from analysis.smoothness import sparc


def test_gaussian_speed_matches_the_published_value():
    # Balasubramanian et al. 2015: t = -1..1 step 0.01 (the end point excluded), fs 100 Hz
    t = np.arange(-1, 1, 0.01)
    assert sparc(np.exp(-5 * t**2), 100.0) == pytest.approx(-1.41403, abs=5e-6)


def test_minimum_jerk_scores_about_minus_1_4():
    s = np.linspace(0, 1, 201)
    v = 30 * s**2 - 60 * s**3 + 30 * s**4
    assert sparc(v, 200.0) == pytest.approx(-1.40, abs=0.02)


def test_a_jerky_movement_is_more_negative_than_a_smooth_one():
    t = np.arange(0, 2, 0.001)
    smooth = np.sin(np.pi * t / 2) ** 2
    jerky = smooth * (1 + 0.5 * np.sin(2 * np.pi * 4 * t))  # 4 Hz tremor inside fc
    assert sparc(jerky, 1000.0) < sparc(smooth, 1000.0) - 0.5


def test_independent_of_amplitude_and_of_the_sampling_rate_for_the_same_movement():
    t100 = np.arange(-1, 1, 0.01)
    t1k = np.arange(-1, 1, 0.001)
    base = sparc(np.exp(-5 * t100**2), 100.0)
    assert sparc(7.0 * np.exp(-5 * t100**2), 100.0) == pytest.approx(base, rel=1e-12)
    assert sparc(np.exp(-5 * t1k**2), 1000.0) == pytest.approx(base, abs=0.01)


def test_no_movement_is_nan_and_bad_input_is_refused():
    assert math.isnan(sparc(np.zeros(100), 100.0))
    with pytest.raises(ValueError):
        sparc([1.0], 100.0)
    with pytest.raises(ValueError):
        sparc([0.0, np.nan, 1.0], 100.0)
    with pytest.raises(ValueError):
        sparc([0.0, 1.0, 0.0], 0.0)


def _reference(v, fs, padlevel=4, fc=10.0, amp_th=0.05):
    """docs/design.md §4's definition, literally: the full two-sided nfft-point spectrum."""
    nfft = 2 ** (math.ceil(math.log2(v.size)) + padlevel)
    f = np.arange(nfft) * fs / nfft
    mag = np.abs(np.fft.fft(v, nfft))
    mag = mag / mag.max()
    f, mag = f[f <= fc], mag[f <= fc]
    keep = np.flatnonzero(mag >= amp_th)
    f, mag = f[keep[0]: keep[-1] + 1], mag[keep[0]: keep[-1] + 1]
    return -np.sum(np.sqrt((np.diff(f) / (f[-1] - f[0])) ** 2 + np.diff(mag) ** 2))


@pytest.mark.parametrize("n", [50, 201, 4097, 35000, 35001])
def test_band_limited_spectrum_equals_the_full_fft_definition(n):
    rng = np.random.default_rng(n)
    speed = np.abs(np.cumsum(rng.normal(size=n))) / np.sqrt(n)  # a wandering speed >= 0
    assert sparc(speed, 1000.0) == pytest.approx(_reference(speed, 1000.0), abs=1e-9)
    signed = speed - speed.mean()  # negative samples: the full-FFT path
    assert sparc(signed, 1000.0) == pytest.approx(_reference(signed, 1000.0), abs=1e-9)
    assert sparc(speed, 1000.0, padlevel=2, fc=40.0, amp_th=0.1) == pytest.approx(
        _reference(speed, 1000.0, padlevel=2, fc=40.0, amp_th=0.1), abs=1e-9)
