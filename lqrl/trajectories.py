"""Trajectory families ξ(θ, t) → desired state [q; q̇] ∈ R^2n, with their Jacobians ∂ξ/∂θ.

Section 3.2: the designer chooses ξ and the robot learns θ. Every family here gives the desired
state and the 2n × m Jacobian that the learning rule (Eq. 9) needs.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable

import numpy as np

from lqrl import _compiled


class Trajectory(ABC):
    """A family ξ(θ, t). Subclasses set ``n_joints`` and ``n_params``."""

    n_joints: int
    n_params: int
    #: index of a timing (rate) parameter learned by the timing rule, or None
    rate_index: int | None = None

    @abstractmethod
    def state(self, theta: np.ndarray, t: float) -> np.ndarray:
        """The desired state ξ(θ, t) (Eq. 10 for linear regression, Eq. 11 for a DMP).

        Parameters
        ----------
        theta : ndarray, shape (m,)
            The trajectory parameters θ.
        t : float
            The trajectory clock, s.

        Returns
        -------
        ndarray, shape (2n,)
            [q; q̇]: joint positions (rad) and velocities (rad/s).
        """

    @abstractmethod
    def jacobian(self, theta: np.ndarray, t: float) -> np.ndarray:
        """∂ξ/∂θ at (θ, t), the Jacobian Eq. 9 learns through.

        Parameters
        ----------
        theta : ndarray, shape (m,)
            The trajectory parameters θ.
        t : float
            The trajectory clock, s.

        Returns
        -------
        ndarray, shape (2n, m)
            n position rows, then n velocity rows.
        """

    def sample(self, theta: np.ndarray, times: np.ndarray) -> np.ndarray:
        """ξ(θ, t) at many times.

        Parameters
        ----------
        theta : ndarray, shape (m,)
            The trajectory parameters θ.
        times : ndarray, shape (T,)
            Trajectory clock values, s.

        Returns
        -------
        ndarray, shape (T, 2n)
            One desired state [q; q̇] per time.
        """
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

    def __init__(self, basis: Callable[[float], np.ndarray], n_joints: int, n_params: int):
        self.basis = basis
        self.n_joints = n_joints
        self.n_params = n_params

    def state(self, theta, t):
        return self.basis(t) @ theta

    def jacobian(self, theta, t):
        return self.basis(t)


def stirring_basis(t: float) -> np.ndarray:
    """Eq. 13's basis with its velocity rows: positions [t, sin t, 1, 0; 0, cos t, 0, 1],
    velocities their time derivatives [1, cos t, 0, 0; 0, −sin t, 0, 0].

    The ``t`` column is the spurious offset the robot should learn to ignore (Section 6.1).
    """
    s, c = np.sin(t), np.cos(t)
    return np.array([[t, s, 1.0, 0.0],
                     [0.0, c, 0.0, 1.0],
                     [1.0, c, 0.0, 0.0],
                     [0.0, -s, 0.0, 0.0]])


class Stirring(LinearRegression):
    """The stirring task of Section 6.1 (Eq. 13): θ = (offset rate, radius, centre x, centre y)."""

    def __init__(self):
        super().__init__(self._basis, n_joints=2, n_params=4)

    @staticmethod
    def _basis(t: float) -> np.ndarray:
        P = np.zeros((4, 4))
        _compiled.stirring_basis(float(t), P)
        return P


def stirring() -> Stirring:
    """The stirring task of Section 6.1 (Eq. 13)."""
    return Stirring()


def wrist_state(theta, t: float) -> np.ndarray:
    """ξ(θ, t) of the authors' OpenWrist family, θ = (a, b, c, d, e, f, g):

    q_PS = c;  [q_FE; q_RU] = Rot(f) [a cos(g t); b sin(g t)] + [d; e];  velocities their time
    derivatives, q̇_PS = 0 and [q̇_FE; q̇_RU] = Rot(f) [−a g sin(g t); b g cos(g t)].
    """
    a, b, c, d, e, f, g = (float(v) for v in theta)
    rot = np.array([[np.cos(f), -np.sin(f)], [np.sin(f), np.cos(f)]])
    q = rot @ [a * np.cos(g * t), b * np.sin(g * t)] + [d, e]
    qd = rot @ [-a * g * np.sin(g * t), b * g * np.cos(g * t)]
    return np.array([c, *q, 0.0, *qd])


def wrist_jacobian(theta, t: float) -> np.ndarray:
    """∂ξ/∂θ of ``wrist_state``, 6 × 7: rows q_PS, q_FE, q_RU, then their velocities; columns
    a, b, c, d, e, f, g. With p = [a cos(g t); b sin(g t)] and v = ṗ:
    ∂q/∂(a, b) = Rot(f) ∂p/∂(a, b), ∂q/∂(d, e) = I, ∂q/∂f = Rot'(f) p, ∂q/∂g = Rot(f) ∂p/∂g,
    and the same for q̇ with v (q_PS = c is the only entry of its row).
    """
    a, b, _, _, _, f, g = (float(v) for v in theta)
    rot = np.array([[np.cos(f), -np.sin(f)], [np.sin(f), np.cos(f)]])
    drot = np.array([[-np.sin(f), -np.cos(f)], [np.cos(f), -np.sin(f)]])  # dRot/df
    c, s = np.cos(g * t), np.sin(g * t)
    p, dp_dab, dp_dg = np.array([a * c, b * s]), np.diag([c, s]), np.array([-a * t * s, b * t * c])
    v = np.array([-a * g * s, b * g * c])
    dv_dab = np.diag([-g * s, g * c])
    dv_dg = np.array([-a * s - a * g * t * c, b * c - b * g * t * s])
    J = np.zeros((6, 7))
    J[0, 2] = 1.0
    J[1:3, 0:2], J[1:3, 3:5] = rot @ dp_dab, np.eye(2)
    J[1:3, 5], J[1:3, 6] = drot @ p, rot @ dp_dg
    J[4:6, 0:2], J[4:6, 5], J[4:6, 6] = rot @ dv_dab, drot @ v, rot @ dv_dg
    return J


def wrist_states(theta, times) -> np.ndarray:
    """``wrist_state`` at each of ``times``, one row each."""
    return np.array([wrist_state(theta, float(t)) for t in times])


class WristFamily(Trajectory):
    """The 7-parameter family of the authors' OpenWrist study, θ = (a, b, c, d, e, f, g).

    q_PS = c;  [q_FE; q_RU] = Rot(f) [a cos(g t); b sin(g t)] + [d; e]; velocities analytic.
    Joints are ordered (PS, FE, RU); g is the timing (rate) parameter. ``wrist_state`` and
    ``wrist_jacobian`` are the equations; these methods call their compiled kernels.
    """

    n_joints = 3
    n_params = 7
    rate_index = 6

    def state(self, theta, t):
        out = np.empty(6)
        _compiled.wrist_state(np.asarray(theta, dtype=float), float(t), out)
        return out

    def sample(self, theta, times):
        times = np.asarray(times, dtype=float).reshape(-1)
        out = np.empty((times.shape[0], 6))
        _compiled.wrist_states(np.asarray(theta, dtype=float), times, out)
        return out

    def jacobian(self, theta, t):
        J = np.zeros((6, 7))
        _compiled.wrist_jacobian(np.asarray(theta, dtype=float), float(t), J)
        return J


#: each equation of this module and its compiled kernel (``lqrl._compiled``)
KERNELS = {
    stirring_basis: _compiled.stirring_basis,
    wrist_state: _compiled.wrist_state,
    wrist_jacobian: _compiled.wrist_jacobian,
    wrist_states: _compiled.wrist_states,
}
