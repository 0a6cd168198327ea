"""Named layouts of flat float64 arrays: a numpy structured dtype names the fields, and the
offsets the compiled kernels index by are derived from it, never kept by hand.

A kernel takes a flat float64 array (numba dispatches it in a fraction of the time a structured
array takes) and indexes it through ``flat_layout(dtype)``, a named tuple of each field's first
element (numba freezes a global tuple into constants); Python code reads and writes the same
array by name through ``named(array, dtype)``.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np


def field_slices(dtype: np.dtype) -> dict[str, slice]:
    """Where each field of ``dtype`` sits in a flat row of its elements, in the dtype's order
    (one slot per element, whatever the field's type)."""
    out, k = {}, 0
    for name in dtype.names:
        size = int(np.prod(dtype[name].shape)) if dtype[name].shape else 1
        out[name] = slice(k, k + size)
        k += size
    return out


def flat_layout(dtype: np.dtype, name: str = "Layout"):
    """Where each field of ``dtype`` starts in a flat row (``field_slices``), plus the row's
    ``size``: e.g. ``L.q + j`` is element j of field q."""
    slices = field_slices(dtype)
    size = list(slices.values())[-1].stop
    return namedtuple(name, (*dtype.names, "size"))(*(s.start for s in slices.values()), size)


def named(flat: np.ndarray, dtype: np.dtype) -> np.void:
    """The flat float64 array as one record of ``dtype`` (all fields float64): a view, so a
    write through a field writes the array."""
    assert all(dtype[n].base == np.float64 for n in dtype.names), "float64 fields only"
    return flat.view(dtype)[0]


def indices(name: str, names: tuple[str, ...]):
    """A named tuple of 0, 1, …: the rows or columns of a packed array, in the order of
    ``names`` (the same tuple that orders them where the array is built)."""
    return namedtuple(name, names)(*range(len(names)))
