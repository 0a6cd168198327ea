"""Named layouts shared by the equations of record and their compiled kernels.

Options and packed state travel as one-element (or one-per-parameter) numpy structured arrays:
the compiled kernels read them by field name, like the NumPy references, and a call costs no
more than with a plain float array. Codes that a kernel returns are ``IntEnum``s.

Flat layouts (``flat_layout``, ``named``, ``indices``; used by hardware/ and person/): a numpy
structured dtype names the fields, and the offsets the compiled kernels index by are derived
from it, never kept by hand. A kernel takes a flat float64 array (numba dispatches it in a
fraction of the time a structured array takes) and indexes it through ``flat_layout(dtype)``,
a named tuple of each field's first element (numba freezes a global tuple into constants);
Python code reads and writes the same array by name through ``named(array, dtype)``.
"""

from __future__ import annotations

import enum
from collections import namedtuple

import numpy as np


class InputProblem(enum.IntEnum):
    """What ``input_problem`` found in a tick's inputs: the state x and the human torque u_h."""

    NONE = 0
    WRONG_SIZE = 1  # x is not 2n values or u_h not n
    NOT_FINITE = 2  # a NaN or ±inf


#: One parameter θ_i of Eq. 9: its rate α_i, its bounds (±inf where there are none), and whether
#: the timing rule (not Eq. 9's own step) moves it.
PARAMETER = np.dtype(
    [("alpha", np.float64), ("lower", np.float64), ("upper", np.float64), ("timed", np.bool_)],
    align=True,
)

#: Eq. 9's scalar options: the observation model's weights λ1, λ2 (Eq. 5); ``sparse``, how many
#: parameters one tick may move (Section 4.3; 0 = all); the timing rule's step and bounds on g.
RULE = np.dtype(
    [("lambda1", np.float64), ("lambda2", np.float64), ("sparse", np.int64),
     ("g_step", np.float64), ("g_lo", np.float64), ("g_hi", np.float64)],
    align=True,
)

#: Share's options and state in one record: the interaction threshold on ‖u_h‖ (squared), the
#: quiet time before the gains return and their ramp; the last interaction's time and the scale
#: of the gains now in force.
SHARE = np.dtype(
    [("threshold_squared", np.float64), ("quiet", np.float64), ("ramp", np.float64),
     ("last", np.float64), ("scale", np.float64)],
    align=True,
)


class StepKind(enum.IntEnum):
    """Which strategy kernel ``lqrl._compiled.strategy_step`` runs (each strategy object names
    its own: ``Strategy.kernel_state``)."""

    LQRL_WRIST = 1  # ``lqr_learning.lqrl_tick`` for the wrist family
    SHARE = 2  # ``share.share_tick`` on ξ(θ0)
    DEFORM = 3  # ``deform.deform_tick``
    IMPEDANCE = 4  # Eq. 12 on ξ(θ0)
    GOTO = 5  # Eq. 12 on a set point moving along a minimum-jerk path (``hardware.control.motion``)


#: A strategy's clocks as ``strategy_step`` moves them: its trajectory clock τ, and Deform's
#: time of the next original point and the start of its window in the buffer.
STEP_CLOCKS = np.dtype([("tau", np.float64), ("next", np.float64), ("start", np.float64)])

#: ``strategy_step``'s return bit: the strategy has ceded the robot to the person (Share's
#: gains are off); a negative return: the inputs were refused, nothing changed.
CEDES = 1


# --- flat layouts ---------------------------------------------------------------------------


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
