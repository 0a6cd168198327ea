"""Sample rows → structured samples (``hardware.control.samples.from_rows``)."""

import numpy as np
import pytest

from hardware.control.samples import from_rows, row_slices, row_width, sample_dtype


def field_by_field(rows: np.ndarray, n: int, m: int) -> np.ndarray:
    """The plain conversion: each field of ``sample_dtype`` from its slice of the row."""
    out = np.zeros(rows.shape[0], sample_dtype(n, m))
    for name, sl in row_slices(n, m).items():
        col = rows[:, sl]
        out[name] = col[:, 0] if out[name].ndim == 1 else col
    return out


@pytest.mark.parametrize(("n", "m"), [(3, 7), (3, 8), (1, 1), (2, 4), (3, 0)])
def test_from_rows_is_the_field_by_field_conversion_bit_for_bit(n, m):
    rng = np.random.default_rng(n * 10 + m)
    rows = rng.normal(size=(257, row_width(n, m)))
    rows[::7, 1] = np.nan  # what a faulty reading records
    rows[::11, 2] = -0.0
    rows[::13, 3] = np.inf
    flags = row_slices(n, m)["flags"].start
    rows[:, flags] = rng.integers(0, 1 << 7, size=257)  # the flags' bits, as float64
    rows[:, flags + 1] = rng.uniform(0, 1e-3, size=257)  # lateness (s)
    got = from_rows(rows, n, m)
    assert got.dtype == sample_dtype(n, m)
    assert got.tobytes() == field_by_field(rows, n, m).tobytes()


def test_from_rows_takes_one_row_and_no_rows():
    width = row_width(3, 7)
    assert from_rows(np.arange(width, dtype=float), 3, 7).shape == (1,)
    assert from_rows(np.zeros((0, width)), 3, 7).shape == (0,)
