"""Trajectory families ξ(θ, t) → desired state [q; q̇] ∈ R^2n, with their Jacobians ∂ξ/∂θ.

Section 3.2: the designer chooses ξ and the robot learns θ. Every family here gives the desired
state and the 2n × m Jacobian that the learning rule (Eq. 9) needs.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable

import numpy as np
from numba import njit


class Trajectory(ABC):
    """A family ξ(θ, t). Subclasses set ``n_joints`` and ``n_params``."""

    n_joints: int
    n_params: int
    #: index of a timing (rate) parameter learned by the timing rule, or None
    rate_index: int | None = None
    #: True when ξ(θ, t) = jacobian(θ, t) @ θ exactly (linear regression): a strategy that has
    #: the Jacobian at (θ, t) may then compute the state from it
    linear: bool = False

    @abstractmethod
    def state(self, theta: np.ndarray, t: float) -> np.ndarray:
        """Desired state ξ(θ, t) = [q; q̇], shape (2n,)."""

    @abstractmethod
    def jacobian(self, theta: np.ndarray, t: float) -> np.ndarray:
        """∂ξ/∂θ at (θ, t), shape (2n, m)."""

    def sample(self, theta: np.ndarray, times: np.ndarray) -> np.ndarray:
        """ξ(θ, t) for each t in ``times``, shape (len(times), 2n)."""
        theta = np.asarray(theta, dtype=float)
        return np.array([self.state(theta, float(t)) for t in np.asarray(times)])


class Lookahead:
    """ξ(θ, τ) of a fixed θ along a clock that advances by dt per tick, sampled ``chunk`` ticks
    ahead with ``family.sample`` (one compiled call for a family that has one, instead of a
    call per tick).

    ``at(τ)`` is ξ(θ, τ): a row of the sampled block when τ is the clock's next time (τ0, then
    each previous time plus dt, in that order of additions), else ``family.state`` directly (a
    clock on measured periods, as in the real-time loop). The same numbers either way. The row
    is shared: read it, do not modify it.
    """

    def __init__(self, family: Trajectory, theta, t0: float, dt: float, chunk: int = 100):
        self.family, self.theta = family, np.array(theta, dtype=float)
        self.dt, self.chunk = float(dt), int(chunk)
        self._fill(float(t0))

    def _fill(self, t0: float) -> None:
        times = np.full(self.chunk, self.dt)
        times[0] = t0
        times = np.add.accumulate(times)  # sequential: τ, τ + dt, (τ + dt) + dt, …
        self._rows = np.ascontiguousarray(self.family.sample(self.theta, times))
        self._times = times.tolist()
        self._after = self._times[-1] + self.dt  # where the next block starts
        self._k = 0

    def at(self, tau: float) -> np.ndarray:
        k = self._k
        if k == self.chunk and tau == self._after:
            self._fill(tau)
            k = 0
        if k < self.chunk and self._times[k] == tau:
            self._k = k + 1
            return self._rows[k]
        return self.family.state(self.theta, tau)


class LinearRegression(Trajectory):
    """ξ(θ, t) = Φ(t) θ (Section 4.3); the learning rule becomes Eq. 10.

    ``basis(t)`` returns Φ(t) of shape (2n, m): position rows first, then velocity rows.
    """

    linear = True

    def __init__(self, basis: Callable[[float], np.ndarray], n_joints: int, n_params: int):
        self.basis = basis
        self.n_joints = n_joints
        self.n_params = n_params

    def state(self, theta, t):
        return self.basis(t) @ theta

    def jacobian(self, theta, t):
        return self.basis(t)


@njit("void(float64, float64[:, ::1])", cache=True, boundscheck=True)
def _stirring_basis(t, P):
    s, c = math.sin(t), math.cos(t)
    P[0, 0], P[0, 1], P[0, 2] = t, s, 1.0
    P[1, 1], P[1, 3] = c, 1.0
    P[2, 0], P[2, 1] = 1.0, c
    P[3, 1] = -s


def stirring_basis(t: float) -> np.ndarray:
    """Eq. 13's basis with its velocity rows: positions [t, sin t, 1, 0; 0, cos t, 0, 1].

    The ``t`` column is the spurious offset the robot should learn to ignore (Section 6.1).
    """
    P = np.zeros((4, 4))
    _stirring_basis(float(t), P)
    return P


def stirring() -> LinearRegression:
    """The stirring task of Section 6.1 (Eq. 13): θ = (offset rate, radius, centre x, centre y)."""
    return LinearRegression(stirring_basis, n_joints=2, n_params=4)


@njit("void(float64[:], float64, float64[::1])", cache=True, boundscheck=True)
def _wrist_state(theta, t, out):
    """``WristFamily.state`` into ``out`` (compiled: it runs twice per controller tick)."""
    a, b, c, d, e, f, g = theta[0], theta[1], theta[2], theta[3], theta[4], theta[5], theta[6]
    cf, sf = math.cos(f), math.sin(f)
    cg, sg = math.cos(g * t), math.sin(g * t)
    px, py = a * cg, b * sg
    vx, vy = -a * g * sg, b * g * cg
    out[0] = c
    out[1] = cf * px - sf * py + d
    out[2] = sf * px + cf * py + e
    out[3] = 0.0
    out[4] = cf * vx - sf * vy
    out[5] = sf * vx + cf * vy


@njit("void(float64[:], float64[:], float64[:, ::1])", cache=True, boundscheck=True)
def _wrist_states(theta, times, out):
    """``WristFamily.sample`` into ``out`` (len(times) × 6): ``_wrist_state`` at each time."""
    for k in range(times.shape[0]):
        _wrist_state(theta, times[k], out[k])


@njit("void(float64[:], float64, float64[:, ::1])", cache=True, boundscheck=True)
def _wrist_jacobian(theta, t, J):
    """``WristFamily.jacobian`` into the zeroed 6 × 7 array ``J``: rows q_PS, q_FE, q_RU, then
    their velocities; columns a, b, c, d, e, f, g."""
    a, b, f, g = theta[0], theta[1], theta[5], theta[6]
    cf, sf = math.cos(f), math.sin(f)
    cg, sg = math.cos(g * t), math.sin(g * t)
    px, py = a * cg, b * sg
    vx, vy = -a * g * sg, b * g * cg
    # d/dg of the unrotated position and velocity
    pgx, pgy = -a * t * sg, b * t * cg
    vgx, vgy = -a * sg - a * g * t * cg, b * cg - b * g * t * sg
    J[0, 2] = 1.0
    J[1, 0], J[1, 1], J[1, 3] = cf * cg, -sf * sg, 1.0
    J[1, 5], J[1, 6] = -sf * px - cf * py, cf * pgx - sf * pgy
    J[2, 0], J[2, 1], J[2, 4] = sf * cg, cf * sg, 1.0
    J[2, 5], J[2, 6] = cf * px - sf * py, sf * pgx + cf * pgy
    J[4, 0], J[4, 1] = -cf * g * sg, -sf * g * cg
    J[4, 5], J[4, 6] = -sf * vx - cf * vy, cf * vgx - sf * vgy
    J[5, 0], J[5, 1] = -sf * g * sg, cf * g * cg
    J[5, 5], J[5, 6] = cf * vx - sf * vy, sf * vgx + cf * vgy


class WristFamily(Trajectory):
    """The 7-parameter family of the authors' OpenWrist study, θ = (a, b, c, d, e, f, g).

    q_PS = c;  [q_FE; q_RU] = Rot(f) [a cos(g t); b sin(g t)] + [d; e]; velocities analytic.
    Joints are ordered (PS, FE, RU); g is the timing (rate) parameter.
    """

    n_joints = 3
    n_params = 7
    rate_index = 6

    def state(self, theta, t):
        out = np.empty(6)
        _wrist_state(np.asarray(theta, dtype=float), float(t), out)
        return out

    def sample(self, theta, times):
        times = np.asarray(times, dtype=float).reshape(-1)
        out = np.empty((times.shape[0], 6))
        _wrist_states(np.asarray(theta, dtype=float), times, out)
        return out

    def jacobian(self, theta, t):
        J = np.zeros((6, 7))
        _wrist_jacobian(np.asarray(theta, dtype=float), float(t), J)
        return J
