"""Deform: local minimum-jerk deformation of the next window of the trajectory.

The authors' study program (after Losey & O'Malley, IEEE T-RO 2018): a window of N samples of
the desired positions moves by μ·H·u_h each tick, H = (AᵀA)⁻¹·1 scaled to max 1, A the jerk
finite-difference matrix; then the window shifts one sample and takes the next original point.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from lqrl import _compiled
from lqrl.errors import InputError
from lqrl.layouts import StepKind
from lqrl.lqr import eq12
from lqrl.strategies.base import KernelState, Strategy, input_problem
from lqrl.trajectories import Lookahead


@lru_cache(maxsize=8)
def deformation_shape(N: int) -> np.ndarray:
    """H = (AᵀA)⁻¹ 1, scaled so max(H) = 1; A is (N+3)×N with columns [1, −3, 3, −1].

    In closed form, exactly: A x is the third difference of x extended by three zeros on each
    side, so (AᵀA x)_k is minus the sixth difference of that extension around k. The degree-6
    polynomial p(k) = (k+1)(k+2)(k+3)(N−k)(N+1−k)(N+2−k) vanishes at the six padding points
    −3…−1 and N…N+2, so it is its own extension there, and its sixth difference is constant
    (−720, its leading coefficient being −1): AᵀA p = 720·1, H = p / max p. Solving the system
    numerically instead is not an option: AᵀA's condition number grows as N⁶ (~10¹⁷ for the
    study's N = 1000), and LAPACK's answer was 5e-5 off and changed with the BLAS thread count
    and CPU, and with it every closed-loop Deform trial.
    """
    if N < 1:
        raise InputError(f"deformation window needs at least 1 sample, got {N}")
    k = np.arange(N, dtype=float)
    H = (k + 1) * (k + 2) * (k + 3) * (N - k) * (N + 1 - k) * (N + 2 - k)
    H = H / H.max()
    H.setflags(write=False)
    return H


def deform_tick(buffer, start, H, u_h, mu, dt, new_point, K, x, xi, u_r) -> int:
    """One tick of Deform (the authors' study program); returns the window's new start.

    The window W (N × n, the next N desired positions) lives joint-major in ``buffer`` (twice
    its length) at columns start … start + N − 1. A push moves it by W ← W + μ H u_hᵀ; the
    desired state ξ is the window's first sample and the velocity of its first two, and
    u_r = −K (x − ξ) (Eq. 12, ``eq12``). Then the window shifts one sample and takes in
    ``new_point``, the next original point ξ(θ0) (the buffer is compacted to its start once
    there is no room after the window). Returns −1, having changed nothing, if x or u_h is
    refused by ``input_problem``.
    """
    n, N = buffer.shape[0], H.shape[0]
    if input_problem(x, u_h, n):
        return -1
    window = buffer[:, start:start + N]
    if np.any(u_h != 0.0):
        window += np.outer(u_h, H) * mu
    xi[:] = np.concatenate([window[:, 0], (window[:, 1] - window[:, 0]) / dt])
    eq12(K, xi, x, 1.0, u_r)
    start += 1
    if start > N:
        buffer[:, :N - 1] = buffer[:, start:start + N - 1]
        start = 0
    buffer[:, start + N - 1] = new_point[:n]
    return start


#: each equation of this module and its compiled kernel
KERNELS = {deform_tick: _compiled.deform_tick}


class Deform(Strategy):
    """Tracks the deformed window with Eq. 12; velocity from the window's first two samples.

    The window is kept joint-major (n × N) in a buffer of twice its length: shifting it moves
    its start by one (the buffer is compacted once every N ticks), and the whole tick is one
    compiled pass (``deform_tick``'s kernel). The original points the window takes in are sampled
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
        start = _compiled.deform_tick(self._buffer, self._start, self.H, u_h, self.mu, self.dt,
                             self._original.at(self._next), self.gain, x, xi, u_r)
        if start < 0:
            self._reject(x, u_h)
        self._start = start
        self._next += self.dt
        self.tau += dt
        return u_r, xi

    def kernel_state(self):
        """``deform_tick``'s kernel on this strategy's own buffer; the next original point is
        ξ(θ0) at ``next``, as ``Lookahead`` samples it."""
        if not self._on_wrist():
            return None
        ks = KernelState.of(self, StepKind.DEFORM, buffer=self._buffer, H=self.H, mu=self.mu,
                            step_dt=self.dt)
        ks.clocks[1:] = self._next, self._start
        return ks

    def load_kernel_state(self, ks):
        super().load_kernel_state(ks)
        self._next, self._start = float(ks.clocks[1]), int(ks.clocks[2])
        self._original = Lookahead(self.family, self.theta, self._next, self.dt)
