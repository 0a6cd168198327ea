"""The contract of hardware/numba_adapter.py: each use of numba beyond its documented options,
checked on the installed version. A failure names the adapter: an upgrade changed it."""

import numba
import numpy as np
import pytest
from numba import njit, types

from hardware import numba_adapter


def relied(condition, what: str) -> None:
    assert condition, (f"hardware/numba_adapter.py relies on {what}; numba "
                       f"{numba.__version__} changed it: update the adapter (and its "
                       "docstring, and pyproject.toml's range)")


def _sum_of_halves(x):
    a, b = x[: x.shape[0] // 2], x[x.shape[0] // 2:]  # two views: two reference counts each
    return a.sum() + b.sum()


SIGNATURE = types.float64(types.float64[::1])


@pytest.mark.skipif(numba.config.DISABLE_JIT, reason="compiles with numba's JIT")
def test_without_refcounts_compiles_no_reference_counts_and_the_same_result():
    counted = njit(SIGNATURE)(_sum_of_halves)
    uncounted = njit(SIGNATURE, **numba_adapter.WITHOUT_REFCOUNTS)(_sum_of_halves)
    x = np.random.default_rng(1).normal(size=101)
    # the same compiled sums (the counts are all that differs): equal on any machine; NumPy's
    # own (pairwise) sum may round otherwise, so against it only to rounding
    relied(uncounted(x) == counted(x), "_nrt=False compiling the same")
    assert counted(x) == pytest.approx(_sum_of_halves(x), rel=1e-12)

    def counts(dispatcher):
        (ir,) = dispatcher.inspect_llvm().values()
        return ir.count("@NRT_incref") + ir.count("@NRT_decref")
    assert counts(counted) > 0  # (what the option takes away is there without it)
    relied(counts(uncounted) == 0, "_nrt=False leaving out the runtime's reference counts")


@pytest.mark.skipif(numba.config.DISABLE_JIT, reason="compiles with numba's JIT")
def test_without_refcounts_refuses_to_allocate():
    def allocates(n):
        return np.empty(n)
    with pytest.raises(numba.core.errors.TypingError) as caught:
        njit(types.float64[::1](types.int64), **numba_adapter.WITHOUT_REFCOUNTS)(allocates)
    relied("Only accept returning of array passed into the function" in str(caught.value),
           "_nrt=False compiling without numba's runtime (no array of its own)")
