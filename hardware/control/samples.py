"""The fixed-size sample record written every controller tick (ring buffer, store, analysis)."""

from __future__ import annotations

import numpy as np
from numba import njit, types

from lqrl.layouts import field_slices

# bits of the ``flags`` field
INTERACTING = 1 << 0  # the participant's torque is above the interaction threshold
RAMP = 1 << 1  # start-up ramp: gains rising, no learning, no interaction
SAFE = 1 << 2  # the supervisor holds the robot in its safe state
SATURATED = 1 << 3  # a torque was clamped by the supervisor
LATE = 1 << 4  # this tick started later than the period allows (a missed deadline)
STALLED = 1 << 5  # the loop stalled before this tick (> 10 ms); a simulated robot's time paused
#: the strategy has ceded the robot to the person (Share's gains are off after a measured push):
#: the person moves it, and the current sense cannot see their torque while the motors are idle
CEDED = 1 << 6


def sample_dtype(n_joints: int, n_params: int) -> np.dtype:
    """One tick: time, q, q̇, u_h, u_r, ξ(θ), ξ(θ*), θ, flags, and the tick's lateness (s)."""
    n, m = n_joints, n_params
    return np.dtype(
        [
            ("t", "f8"),
            ("q", "f8", (n,)),
            ("qd", "f8", (n,)),
            ("u_h", "f8", (n,)),
            ("u_r", "f8", (n,)),
            ("xi", "f8", (2 * n,)),
            ("xi_star", "f8", (2 * n,)),
            ("theta", "f8", (m,)),
            ("flags", "u4"),
            ("late", "f4"),
        ]
    )


def row_slices(n_joints: int, n_params: int) -> dict[str, slice]:
    """Where each field of ``sample_dtype`` sits in a flat float64 row (same order).

    The controller fills such a row every tick (cheaper than a structured record) and the ring
    buffer carries rows; ``from_rows`` turns them into samples.
    """
    return field_slices(sample_dtype(n_joints, n_params))


def row_width(n_joints: int, n_params: int) -> int:
    """Length of a flat sample row."""
    return list(row_slices(n_joints, n_params).values())[-1].stop


def from_rows(rows: np.ndarray, n_joints: int, n_params: int) -> np.ndarray:
    """Flat float64 rows (k, row_width) → structured samples of ``sample_dtype``.

    Every field before ``flags`` is float64 and sits in a sample as in a row, so those are one
    2-D copy into a float64 view of the samples; then flags and lateness, converted. A trial's
    35 000 rows: 0.8 ms, against 5.7 ms field by field (warm, best of 20, AMD EPYC 2 vCPU);
    the same bytes (tests/hardware/test_hw_samples.py)."""
    rows = np.asarray(rows, dtype=float).reshape(-1, row_width(n_joints, n_params))
    dtype = sample_dtype(n_joints, n_params)
    out = np.empty(rows.shape[0], dtype)
    floats = row_slices(n_joints, n_params)["flags"].start  # the float64 fields' elements
    out.view(np.float64).reshape(rows.shape[0], dtype.itemsize // 8)[:, :floats] = \
        rows[:, :floats]
    out["flags"] = rows[:, floats]
    out["late"] = rows[:, floats + 1]
    return out


_V, _OUT = types.float64[:], types.float64[::1]


@njit(types.void(_OUT, types.float64, _V, _V, _V, _V, _V, _V, _V, types.int64, types.float64),
      cache=True, boundscheck=True)
def record(row, t, x, u_h, tau, gravity, xi, xi_star, theta, flags, push):
    """One tick's flat row (the ``sample_dtype`` order) in one compiled call: t, x = [q; q̇],
    u_h, u_r = tau − gravity (what the motors were asked beyond the compensation), ξ(θ),
    ξ(θ*), θ, the flags — with INTERACTING added when ‖u_h‖² > ``push`` (the squared
    interaction threshold; inf where a tick cannot count as one) — and lateness 0 (the
    real-time loop fills it in)."""
    n, m = u_h.shape[0], theta.shape[0]
    row[0] = t
    k = 1
    for i in range(2 * n):
        row[k + i] = x[i]
    k += 2 * n
    size = 0.0
    for i in range(n):
        row[k + i] = u_h[i]
        row[k + n + i] = tau[i] - gravity[i]
        size += u_h[i] * u_h[i]
    k += 2 * n
    for i in range(2 * n):
        row[k + i] = xi[i]
        row[k + 2 * n + i] = xi_star[i]
    k += 4 * n
    for i in range(m):
        row[k + i] = theta[i]
    row[k + m] = flags | INTERACTING if size > push else flags
    row[k + m + 1] = 0.0
