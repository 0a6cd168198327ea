"""Deform: local minimum-jerk deformation of the next window of the trajectory.

The authors' study program (after Losey & O'Malley, IEEE T-RO 2018): a window of N samples of
the desired positions moves by μ·H·u_h each tick, H = (AᵀA)⁻¹·1 scaled to max 1, A the jerk
finite-difference matrix; then the window shifts one sample and takes the next original point.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from lqrl.errors import InputError
from lqrl.strategies.base import Strategy


@lru_cache(maxsize=8)
def deformation_shape(N: int) -> np.ndarray:
    """H = (AᵀA)⁻¹ 1, scaled so max(H) = 1; A is (N+3)×N with columns [1, −3, 3, −1]."""
    A = np.zeros((N + 3, N))
    for k, a in enumerate((1.0, -3.0, 3.0, -1.0)):
        A[np.arange(N) + k, np.arange(N)] = a
    H = np.linalg.solve(A.T @ A, np.ones(N))
    H = H / H.max()
    H.setflags(write=False)
    return H


class Deform(Strategy):
    """Tracks the deformed window with Eq. 12; velocity from the window's first two samples."""

    name = "deform"

    def __init__(self, family, theta0, gain, window=1.0, mu=0.001, dt=1e-3):
        if window <= 0 or dt <= 0 or mu < 0:
            raise InputError("deform: window and dt must be > 0 and mu >= 0")
        self.dt = float(dt)
        self.N = max(2, int(round(window / dt)))
        self.mu = float(mu)
        self.H = deformation_shape(self.N)
        super().__init__(family, theta0, gain)

    def reset(self, t0: float = 0.0) -> None:
        super().reset(t0)
        n = self.family.n_joints
        times = t0 + self.dt * np.arange(self.N)
        self.window = self.family.sample(self.theta, times)[:, :n].copy()
        self._next = t0 + self.dt * self.N

    def step(self, t, x, u_h, dt):
        self._check_finite(x, u_h)
        n = self.family.n_joints
        W = self.window
        if u_h.any():
            W += self.mu * np.outer(self.H, u_h)
        xi = np.empty(2 * n)
        xi[:n] = W[0]
        xi[n:] = (W[1] - W[0]) / self.dt
        W[:-1] = W[1:]
        W[-1] = self.family.state(self.theta, self._next)[:n]
        self._next += self.dt
        self.tau += dt
        return self._track(x, xi), xi
