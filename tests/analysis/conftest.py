"""Synthetic recorded trials for the analysis tests (the store's sample layout)."""

import numpy as np
import pytest

from hardware.samples import sample_dtype


def synthetic_samples(duration=10.0, fs=1000.0, n=3, m=7):
    """An empty trial of ``duration`` s at ``fs`` Hz with the times filled in."""
    t = np.arange(int(round(duration * fs))) / fs
    s = np.zeros(t.size, dtype=sample_dtype(n, m))
    s["t"] = t
    return s


@pytest.fixture
def samples():
    return synthetic_samples
