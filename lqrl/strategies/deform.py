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
from lqrl.strategies.base import Strategy, eq12, input_problem
from lqrl.trajectories import Lookahead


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


_F64, _VEC, _OUT = types.float64, types.float64[:], types.float64[::1]


@njit(types.int64(types.float64[:, ::1], types.int64,
                  types.Array(types.float64, 1, "C", readonly=True), _VEC, _F64, _F64, _VEC,
                  types.float64[:, :], _VEC, _OUT, _OUT), cache=True, boundscheck=True)
def _deform_step(buffer, start, H, u_h, mu, dt, new_point, K, x, xi, u_r):
    """One tick of Deform in one compiled pass (it runs every tick); returns the new start.

    buffer: the window, joint-major, at columns start … start + N − 1 of a buffer twice its
    length. A push moves the window by (u_h Hᵀ)·μ, each element as (u_h[j]·H[i])·μ. The desired
    state ξ is the window's first sample and the velocity of its first two; u_r by ``eq12``.
    Then the window shifts one sample (compacted to the buffer's start once there is no room
    after it) and takes in ``new_point``, the next original point ξ(θ0). Returns −1, having
    changed nothing, if x or u_h is refused by ``input_problem``.
    """
    n, N = buffer.shape[0], H.shape[0]
    if input_problem(x, u_h, n):
        return -1
    pushing = False
    for j in range(n):
        pushing = pushing or u_h[j] != 0.0
    if pushing:
        for j in range(n):
            u = u_h[j]
            window = buffer[j, start:start + N]  # a 1-D view: one index check per element
            for i in range(N):
                window[i] += u * H[i] * mu
    for j in range(n):
        w0, w1 = buffer[j, start], buffer[j, start + 1]
        xi[j] = w0
        xi[n + j] = (w1 - w0) / dt
    eq12(K, xi, x, 1.0, u_r)
    start += 1
    if start > N:  # no room after the window: move it to the buffer's start
        for j in range(n):
            for i in range(N - 1):
                buffer[j, i] = buffer[j, start + i]
        start = 0
    for j in range(n):
        buffer[j, start + N - 1] = new_point[j]
    return start


class Deform(Strategy):
    """Tracks the deformed window with Eq. 12; velocity from the window's first two samples.

    The window is kept joint-major (n × N) in a buffer of twice its length: shifting it moves
    its start by one (the buffer is compacted once every N ticks), and the whole tick is one
    compiled pass (``_deform_step``). The original points the window takes in are sampled
    ahead (``Lookahead``). The same operations on the same numbers as a window of N samples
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
        self._buffer = np.empty((n, 2 * N))
        self._buffer[:, :N] = self.family.sample(self.theta, t0 + self.dt * np.arange(N))[:, :n].T
        self._start = 0
        self._next = t0 + self.dt * N  # the time of the next original point
        self._original = Lookahead(self.family, self.theta, self._next, self.dt)

    def step(self, t, x, u_h, dt):
        xi, u_r = np.empty(2 * self.family.n_joints), np.empty(self.gain.shape[0])
        start = _deform_step(self._buffer, self._start, self.H, u_h, self.mu, self.dt,
                             self._original.at(self._next), self.gain, x, xi, u_r)
        if start < 0:
            self._reject(x, u_h)
        self._start = start
        self._next += self.dt
        self.tau += dt
        return u_r, xi
