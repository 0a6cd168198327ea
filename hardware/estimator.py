"""The human-torque estimate of the authors' study program — the one place it is computed.

u_h = deadband(butter₂(−τ_m)) where τ_m is the joint torque the motors exert as measured by the
amplifiers' current sense (kt·i/η, the gravity compensation removed): while the controller holds
the handle, the motors push back against the person, so the negated motor torque is the
person's. Filter: 2nd-order Butterworth low-pass from ``scipy.signal.butter`` with normalised
cut-off 0.05 (25 Hz at 1 kHz). Deadband: soft, [0.3, 0.2, 0.3] N·m — zero inside, reduced by
the threshold outside. Streaming: one sample in, one out, the filter state kept between calls.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from lqrl.errors import InputError

CUTOFF_HZ = 25.0
DEADBAND = (0.3, 0.2, 0.3)  # N·m, PS, FE, RU


def soft_deadband(x: np.ndarray, width: np.ndarray) -> np.ndarray:
    """0 inside ±width; outside, x moved towards 0 by width (continuous at the edges)."""
    return np.sign(x) * np.maximum(np.abs(x) - width, 0.0)


class HumanTorqueEstimator:
    """Streaming estimate of u_h from the measured motor torque (see the module docstring).

    ``update(tau_motor)`` takes one sample (N·m per joint) and returns u_h; ``reset()`` clears
    the filter (a new trial). ``filtered`` holds the last filtered, negated torque before the
    deadband.
    """

    def __init__(self, dt: float = 1e-3, cutoff: float = CUTOFF_HZ, deadband=DEADBAND,
                 order: int = 2):
        if not dt > 0:
            raise InputError(f"estimator: sample period must be > 0 s, got {dt}")
        nyquist = 0.5 / dt
        if not 0 < cutoff < nyquist:
            raise InputError(
                f"estimator: cut-off must be between 0 and the Nyquist frequency "
                f"{nyquist:g} Hz, got {cutoff}"
            )
        self.deadband = np.asarray(deadband, dtype=float)
        self.n = self.deadband.shape[0]
        b, a = signal.butter(order, cutoff / nyquist)  # normalised: 25/500 = 0.05 at 1 kHz
        self.b = b.tolist()
        self.a = a.tolist()
        self.order = order
        self.reset()

    def reset(self) -> None:
        # transposed direct form II state, per joint, in Python floats (cheap per sample)
        self._z = [[0.0] * self.order for _ in range(self.n)]
        self.filtered = np.zeros(self.n)

    def update(self, tau_motor) -> np.ndarray:
        b, a, order = self.b, self.a, self.order
        out = [0.0] * self.n
        for j, x in enumerate(np.asarray(tau_motor, dtype=float).tolist()):
            x = -x
            z = self._z[j]
            y = b[0] * x + z[0]
            for k in range(order - 1):
                z[k] = b[k + 1] * x - a[k + 1] * y + z[k + 1]
            z[order - 1] = b[order] * x - a[order] * y
            out[j] = y
        self.filtered = np.array(out)
        return soft_deadband(self.filtered, self.deadband)
