"""The human-torque estimate of the authors' study program — the one place it is computed.

u_h = deadband(butter₂(−τ_m)) where τ_m is the joint torque the motors exert as measured by the
amplifiers' current sense (kt·i/η, the gravity compensation removed): while the controller holds
the handle, the motors push back against the person, so the negated motor torque is the
person's. Filter: 2nd-order Butterworth low-pass from ``scipy.signal.butter`` with normalised
cut-off 0.05 (25 Hz at 1 kHz); the protocol's design is kept as ``BUTTER`` (below). Deadband:
soft, [0.3, 0.2, 0.3] N·m — zero inside, reduced by the threshold outside. Streaming: one
sample in, one out, the filter state kept between calls.
"""

from __future__ import annotations

import numpy as np

from hardware import _compiled
from lqrl.errors import InputError

CUTOFF_HZ = 25.0
DEADBAND = (0.3, 0.2, 0.3)  # N·m, PS, FE, RU

#: (order, normalised cut-off) → (b, a): ``scipy.signal.butter``'s design of the protocol's
#: filter (2nd order, 25 Hz at 1 kHz), as scipy 1.17.1 computes it, kept with the protocol's
#: other numbers: a trial's estimate then does not move with the installed scipy's last bits,
#: and a process that runs the protocol does not import ``scipy.signal`` for two triples
#: (0.6 s, mostly the ``scipy.stats`` that package imports: a simulated study's start). Any
#: other design is scipy's, computed when the estimator is made; tests/hardware/
#: test_hw_estimator.py checks this one against the installed scipy.
BUTTER = {(2, 0.05): ((0.005542717210280682, 0.011085434420561363, 0.005542717210280682),
                      (1.0, -1.7786317778245846, 0.8008026466657073))}


def butter(order: int, wn: float) -> tuple[np.ndarray, np.ndarray]:
    """(b, a) of the ``order``-th order Butterworth low-pass of normalised cut-off ``wn``
    (``scipy.signal.butter(order, wn)``; the protocol's from ``BUTTER``)."""
    if (order, wn) in BUTTER:
        b, a = BUTTER[order, wn]
        return np.array(b), np.array(a)
    from scipy import signal  # (0.6 s to import)

    return signal.butter(order, wn)


def soft_deadband(x: np.ndarray, width: np.ndarray) -> np.ndarray:
    """0 inside ±width; outside, x moved towards 0 by width (continuous at the edges)."""
    return np.sign(x) * np.maximum(np.abs(x) - width, 0.0)


def estimate(b, a, z, tau_motor, width, filtered, u_h) -> None:
    """One sample of the estimate, every joint: ``filtered`` ← butter(−τ_m) and
    ``u_h`` ← soft_deadband(filtered, width), the filter's state ``z`` (joints × order) moved
    on. The filter in transposed direct form II, as ``scipy.signal.lfilter`` runs it:
    y = b₀x + z₀; z_k ← b_{k+1}x − a_{k+1}y + z_{k+1}; z_last ← b_n x − a_n y.
    """
    order = z.shape[1]
    for j in range(z.shape[0]):
        x = -tau_motor[j]
        y = b[0] * x + z[j, 0]
        for k in range(order - 1):
            z[j, k] = b[k + 1] * x - a[k + 1] * y + z[j, k + 1]
        z[j, order - 1] = b[order] * x - a[order] * y
        filtered[j] = y
    u_h[:] = soft_deadband(filtered, width)


class HumanTorqueEstimator:
    """Streaming estimate of u_h from the measured motor torque (see the module docstring).

    ``update(tau_motor)`` takes one sample (N·m per joint) and returns u_h; ``reset()`` clears
    the filter (a new trial). ``filtered`` holds the last filtered, negated torque before the
    deadband. Each sample is one compiled call (``hardware._compiled.estimate``, the kernel of
    ``estimate``).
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
        self.b, self.a = butter(order, cutoff / nyquist)  # 25/500 = 0.05 at 1 kHz
        self.order = order
        self.reset()

    def reset(self) -> None:
        self._z = np.zeros((self.n, self.order))
        self.filtered = np.zeros(self.n)

    def update(self, tau_motor) -> np.ndarray:
        u_h = np.empty(self.n)
        _compiled.estimate(self.b, self.a, self._z, np.asarray(tau_motor, dtype=float),
                           self.deadband, self.filtered, u_h)
        return u_h
