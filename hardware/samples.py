"""The fixed-size sample record written every controller tick (ring buffer, store, analysis)."""

from __future__ import annotations

import numpy as np

# bits of the ``flags`` field
INTERACTING = 1 << 0  # the participant's torque is above the interaction threshold
RAMP = 1 << 1  # start-up ramp: gains rising, no learning, no interaction
SAFE = 1 << 2  # the supervisor holds the robot in its safe state
SATURATED = 1 << 3  # a torque was clamped by the supervisor
LATE = 1 << 4  # this tick started later than the period allows (a missed deadline)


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
