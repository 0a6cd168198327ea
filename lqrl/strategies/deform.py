"""Deform: local minimum-jerk deformation of the next window of the trajectory.

The authors' study program (after Losey & O'Malley, IEEE T-RO 2018): a window of N samples of
the desired positions moves by μ·H·u_h each tick, H = (AᵀA)⁻¹·1 scaled to max 1, A the jerk
finite-difference matrix; then the window shifts one sample and takes the next original point.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numba import njit, types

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


@njit(types.void(types.float64[:, ::1], types.int64,
                 types.Array(types.float64, 1, "C", readonly=True), types.float64[:],
                 types.float64), cache=True, boundscheck=True)
def _deform_window(buffer, start, H, u_h, mu):
    """The window buffer[:, start:start + N] moves by (u_h Hᵀ)·μ, each element as
    (u_h[j]·H[i])·μ, in one compiled pass (it runs every tick of a push)."""
    for j in range(buffer.shape[0]):
        u = u_h[j]
        for i in range(H.shape[0]):
            buffer[j, start + i] += u * H[i] * mu


class Deform(Strategy):
    """Tracks the deformed window with Eq. 12; velocity from the window's first two samples.

    The window is kept joint-major (n × N) in a buffer of twice its length: shifting it moves
    its start by one (the buffer is compacted once every N ticks), and the deformation is one
    compiled pass over it. The same operations on the same numbers as a window of N samples
    shifted every tick.
    """

    name = "deform"

    def __init__(self, family, theta0, gain, window=1.0, mu=0.001, dt=1e-3):
        if window <= 0 or dt <= 0 or mu < 0:
            raise InputError("deform: window and dt must be > 0 and mu >= 0")
        self.dt = float(dt)
        self.N = max(2, int(round(window / dt)))
        self.mu = float(mu)
        self.H = deformation_shape(self.N)
        super().__init__(family, theta0, gain)

    @property
    def window(self) -> np.ndarray:
        """The next N desired positions, N × n (a view; the first row is the current one)."""
        return self._buffer[:, self._start:self._start + self.N].T

    def reset(self, t0: float = 0.0) -> None:
        super().reset(t0)
        n, N = self.family.n_joints, self.N
        times = t0 + self.dt * np.arange(N)
        self._buffer = np.empty((n, 2 * N))
        self._buffer[:, :N] = self.family.sample(self.theta, times)[:, :n].T
        self._start = 0
        self._next = t0 + self.dt * N

    def step(self, t, x, u_h, dt):
        self._check_inputs(x, u_h)
        n, N, start, B = self.family.n_joints, self.N, self._start, self._buffer
        if any(u_h.tolist()):  # (Python's any on floats: cheaper than ndarray.any)
            _deform_window(B, start, self.H, u_h, self.mu)
        now = B[:, start:start + 2].tolist()  # each joint's first two samples
        xi = np.array([w0 for w0, _ in now] + [(w1 - w0) / self.dt for w0, w1 in now])
        # shift the window by one sample and append the next original point
        start += 1
        if start > N:  # no room after the window: move it to the buffer's start
            B[:, : N - 1] = B[:, start:start + N - 1]
            start = 0
        B[:, start + N - 1] = self.family.state(self.theta, self._next)[:n]
        self._start = start
        self._next += self.dt
        self.tau += dt
        return self._track(x, xi), xi
