"""Every use of numba beyond its documented options, in one place; tested with numba 0.68.1
(pyproject.toml: ``numba>=0.61,<0.69``), each use checked by a contract test
(tests/hardware/test_numba_adapter_contract.py) that names this module when an upgrade changes
it.

- ``njit(..., _nrt=False)`` (``WITHOUT_REFCOUNTS``; numba's private ``_nrt`` option,
  ``numba.core.options.TargetOptions``): the function is compiled without numba's runtime
  (NRT). The arrays it is called with then carry no reference count for the compiled code to
  move (an atomic add on every slice, every call that takes an array), and it may allocate
  nothing (no ``np.empty``: a compile error). Used for ``run_ticks``, the loop of a whole
  unpaced trial (``hardware.control.compiled_tick``), which takes arrays and allocates none:
  one participant's ticks 5-8 % less CPU (benchmarks/results/compiled_tick.md), the same
  samples bit for bit. Changed: numba refuses the option (a TypeError at import; the contract
  test says so) or ignores it (its test sees the counts).
"""

from __future__ import annotations

#: numba.njit's keyword arguments for a function compiled without numba's runtime
WITHOUT_REFCOUNTS = {"_nrt": False}
