"""The learning rule for physical corrections (Eq. 9) with its variants (Section 4.3, 5.2).

θ̇ = α (∂ξ/∂θ)ᵀ [λ1 I; λ2 I] u_h, integrated once per controller tick. For linear regression the
Jacobian is Φ(t) (Eq. 10); for a DMP it is the integrated forcing term times Kᵀ (Eq. 11), which
the DMP family returns as its Jacobian, so this one rule covers every family.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lqrl.errors import InputError
from lqrl.trajectories import Trajectory


@dataclass
class TimingRule:
    """How the rate parameter g is learned (the authors' study program).

    g moves by ``step`` per tick in the sign of its Eq. 9 update and stays in ``bounds``; the
    phase g·τ is kept continuous by rescaling the trajectory clock τ ← τ·g/(g + Δg).
    """

    step: float = 0.002
    bounds: tuple[float, float] = (0.1, 2.0)


@dataclass
class LearningRule:
    """Eq. 9, discretised as θ ← θ + dt·θ̇, with the options of Section 4.3 and bounds on θ.

    alpha: scalar or one rate per parameter (0 freezes a parameter).
    lambda1, lambda2: the observation model's weights on position and velocity error (Eq. 5).
    sparse: if set, update only that many parameters per tick, those with the largest normalised
        |θ̇_i| (normalised by α_i, i.e. ranked by the size of the gradient itself).
    lower, upper: bounds on θ (Section 5.2 needs θ bounded); None means unbounded.
    timing: the rule for the family's rate parameter, or None to learn it by Eq. 9 like the rest.
    """

    alpha: float | np.ndarray = 1.0
    lambda1: float = 1.0
    lambda2: float = 0.0
    sparse: int | None = None
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    timing: TimingRule | None = None
    _alpha: np.ndarray = field(init=False, repr=False, default=None)
    _unit: bool = field(init=False, repr=False, default=False)

    def __post_init__(self):
        if self.lambda1 < 0 or self.lambda2 < 0:
            raise InputError("learning rule: lambda1 and lambda2 must be >= 0")
        if self.sparse is not None and self.sparse < 1:
            raise InputError("learning rule: sparse must be a positive number of parameters")

    def rates(self, n_params: int) -> np.ndarray:
        """α as a vector of length ``n_params``."""
        if self._alpha is None or self._alpha.shape[0] != n_params:
            alpha = np.broadcast_to(np.asarray(self.alpha, dtype=float), (n_params,)).copy()
            if np.any(alpha < 0):
                raise InputError("learning rule: alpha must be >= 0 for every parameter")
            self._alpha = alpha
            self._unit = bool(np.all(alpha == 1.0))  # 1.0 * v is v: the product can be skipped
        return self._alpha

    def theta_dot(self, J: np.ndarray, u_h: np.ndarray) -> np.ndarray:
        """Eq. 9: θ̇ = α Jᵀ [λ1 I; λ2 I] u_h, for a Jacobian J of shape (2n, m)."""
        n = u_h.shape[0]
        m = J.shape[1]
        grad = u_h.dot(J[:n])  # (ndarray.dot: the BLAS call of @ with less overhead)
        if self.lambda1 != 1.0:  # (1.0 * v is v: skipping it changes no bit)
            grad = self.lambda1 * grad
        if self.lambda2:
            grad = grad + self.lambda2 * (u_h @ J[n:])
        if self.sparse is not None and self.sparse < m:
            drop = np.argsort(np.abs(grad))[: m - self.sparse]
            grad[drop] = 0.0
        alpha = self.rates(m)
        return grad if self._unit else alpha * grad

    def update(
        self, family: Trajectory, theta: np.ndarray, tau: float, u_h: np.ndarray, dt: float,
        J: np.ndarray | None = None,
    ) -> tuple[np.ndarray, float]:
        """One tick of learning: returns the new θ and the (possibly rescaled) clock τ.

        J: the Jacobian at (θ, τ) if the caller already has it (else it is evaluated here).
        """
        if J is None:
            J = family.jacobian(theta, tau)
        dtheta = self.theta_dot(J, u_h)  # a new array: scaled in place (dt·v is v·dt)
        dtheta *= dt
        r = family.rate_index if self.timing is not None else None
        if r is not None:
            g, d = float(theta[r]), float(dtheta[r])  # Python floats: same values, faster
            dg = 0.0 if d == 0.0 else math.copysign(self.timing.step, d)
            lo, hi = self.timing.bounds
            g_new = g + dg  # kept in [lo, hi] (conditionals: cheaper than min/max calls)
            g_new = lo if g_new < lo else (hi if g_new > hi else g_new)
            dtheta[r] = g_new - g
            if g_new != g:
                tau = tau * g / g_new
        new = theta + dtheta
        if self.lower is not None or self.upper is not None:
            np.clip(new, self.lower, self.upper, out=new)
        return new, tau


def normalised_rates(family: Trajectory, theta, times, gain: float = 1.0) -> np.ndarray:
    """Per-parameter rates α_i = gain / max_t ‖∂q/∂θ_i(t)‖² over ``times`` for Eq. 9.

    A diagonal scaling for families whose parameters have very different Jacobians (DMP
    weights, the spurious t term): with a person of stiffness k_p (N·m/rad) pushing by the
    position error, each parameter's error decays no faster than e^(−gain·k_p·t), and one
    tick of Eq. 9 is stable while dt·gain·k_p < 2.
    """
    n = family.n_joints
    theta = np.asarray(theta, dtype=float)
    peak = np.max(
        [np.sum(family.jacobian(theta, float(t))[:n] ** 2, axis=0) for t in np.asarray(times)],
        axis=0,
    )
    return gain / np.maximum(peak, 1e-12)
