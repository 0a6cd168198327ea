"""Trajectory families ξ(θ, t) → desired state [q; q̇] ∈ R^2n, with their Jacobians ∂ξ/∂θ.

Section 3.2: the designer chooses ξ and the robot learns θ. Every family here gives the desired
state and the 2n × m Jacobian that the learning rule (Eq. 9) needs.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable

import numpy as np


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


def stirring_basis(t: float) -> np.ndarray:
    """Eq. 13's basis with its velocity rows: positions [t, sin t, 1, 0; 0, cos t, 0, 1].

    The ``t`` column is the spurious offset the robot should learn to ignore (Section 6.1).
    """
    s, c = math.sin(t), math.cos(t)
    # filled into a template: the same values as the nested list, in half the time
    P = _STIRRING_TEMPLATE.copy()
    P[0, 0] = t
    P[0, 1] = s
    P[1, 1] = c
    P[2, 1] = c
    P[3, 1] = -s
    return P


_STIRRING_TEMPLATE = np.array(
    [
        [0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0],
    ]
)


def stirring() -> LinearRegression:
    """The stirring task of Section 6.1 (Eq. 13): θ = (offset rate, radius, centre x, centre y)."""
    return LinearRegression(stirring_basis, n_joints=2, n_params=4)


class WristFamily(Trajectory):
    """The 7-parameter family of the authors' OpenWrist study, θ = (a, b, c, d, e, f, g).

    q_PS = c;  [q_FE; q_RU] = Rot(f) [a cos(g t); b sin(g t)] + [d; e]; velocities analytic.
    Joints are ordered (PS, FE, RU); g is the timing (rate) parameter.
    """

    n_joints = 3
    n_params = 7
    rate_index = 6

    def state(self, theta, t):
        # Python floats (tolist) instead of numpy scalars: the same IEEE operations, 2× faster
        a, b, c, d, e, f, g = theta.tolist() if isinstance(theta, np.ndarray) else theta
        cf, sf = math.cos(f), math.sin(f)
        cg, sg = math.cos(g * t), math.sin(g * t)
        px, py = a * cg, b * sg
        vx, vy = -a * g * sg, b * g * cg
        return np.array(
            [c, cf * px - sf * py + d, sf * px + cf * py + e,
             0.0, cf * vx - sf * vy, sf * vx + cf * vy]
        )

    def jacobian(self, theta, t):
        a, b, _c, _d, _e, f, g = theta.tolist() if isinstance(theta, np.ndarray) else theta
        cf, sf = math.cos(f), math.sin(f)
        cg, sg = math.cos(g * t), math.sin(g * t)
        px, py = a * cg, b * sg
        vx, vy = -a * g * sg, b * g * cg
        # d/dg of the unrotated position and velocity
        pgx, pgy = -a * t * sg, b * t * cg
        vgx, vgy = -a * sg - a * g * t * cg, b * cg - b * g * t * sg
        # rows: q_PS, q_FE, q_RU, then their velocities; columns: a, b, c, d, e, f, g
        return np.array([
            0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0,
            cf * cg, -sf * sg, 0.0, 1.0, 0.0, -sf * px - cf * py, cf * pgx - sf * pgy,
            sf * cg, cf * sg, 0.0, 0.0, 1.0, cf * px - sf * py, sf * pgx + cf * pgy,
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            -cf * g * sg, -sf * g * cg, 0.0, 0.0, 0.0, -sf * vx - cf * vy, cf * vgx - sf * vgy,
            -sf * g * sg, cf * g * cg, 0.0, 0.0, 0.0, cf * vx - sf * vy, sf * vgx + cf * vgy,
        ]).reshape(6, 7)
