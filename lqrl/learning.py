"""The learning rule for physical corrections (Eq. 9) with its variants (Section 4.3, 5.2).

θ̇ = α (∂ξ/∂θ)ᵀ [λ1 I; λ2 I] u_h, integrated once per controller tick. For linear regression the
Jacobian is Φ(t) (Eq. 10); for a DMP it is the integrated forcing term times Kᵀ (Eq. 11), which
the DMP family returns as its Jacobian, so this one rule covers every family.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit, types

from lqrl.errors import InputError
from lqrl.trajectories import Trajectory

_F64 = types.float64
_VEC, _MAT = types.float64[:], types.float64[:, :]
_OUT = types.float64[::1]

# ``eq9``'s scalar options, packed in one float array (``LearningRule.arrays``)
_LAMBDA1, _LAMBDA2, _SPARSE, _RATE, _G_STEP, _G_LO, _G_HI = range(7)


@njit(_F64(_MAT, _VEC, _VEC, _VEC, _VEC, _VEC, _VEC, _F64, _F64, _OUT), cache=True,
      boundscheck=True)
def eq9(J, u_h, theta, alpha, lower, upper, options, tau, dt, out):
    """One tick of Eq. 9 into ``out``: θ + dt·α Jᵀ[λ1 I; λ2 I] u_h, then the options; returns
    the trajectory clock τ (rescaled when the timing rule moved g).

    J: ∂ξ/∂θ at (θ, τ), 2n × m. ``options``: λ1, λ2; ``sparse`` (keep the that-many largest
    |gradient| entries, 0 = all); the rate parameter's index (−1: no timing rule), its step and
    bounds. lower, upper: bounds on θ (±inf where there are none).
    Compiled by numba: it runs every tick of a push in the 1 kHz loop.
    """
    n, m = u_h.shape[0], J.shape[1]
    lambda1, lambda2 = options[_LAMBDA1], options[_LAMBDA2]
    grad = np.empty(m)
    for i in range(m):
        g = 0.0
        for j in range(n):
            g += u_h[j] * J[j, i]
        if lambda2 != 0.0:
            v = 0.0
            for j in range(n):
                v += u_h[j] * J[n + j, i]
            g = lambda1 * g + lambda2 * v
        else:
            g = lambda1 * g
        grad[i] = g
    keep = int(options[_SPARSE])
    if 0 < keep < m:  # Section 4.3: update only the parameters with the largest gradient
        order = np.argsort(np.abs(grad), kind="mergesort")
        for i in order[: m - keep]:
            grad[i] = 0.0
    for i in range(m):
        out[i] = alpha[i] * grad[i] * dt
    r = int(options[_RATE])
    if r >= 0:  # the timing rule: g moves by a fixed step in the sign of its update
        g, d = theta[r], out[r]
        dg = 0.0 if d == 0.0 else math.copysign(options[_G_STEP], d)
        g_new = g + dg
        lo, hi = options[_G_LO], options[_G_HI]
        g_new = lo if g_new < lo else (hi if g_new > hi else g_new)
        out[r] = g_new - g
        if g_new != g:
            tau = tau * g / g_new  # the phase g·τ stays continuous
    for i in range(m):
        v = theta[i] + out[i]
        out[i] = lower[i] if v < lower[i] else (upper[i] if v > upper[i] else v)
    return tau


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
    _bounds: tuple = field(init=False, repr=False, default=None)
    _options: tuple = field(init=False, repr=False, default=(None, None))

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
            self._bounds = tuple(
                np.broadcast_to(np.asarray(b if b is not None else fill, float),
                                (n_params,)).copy()
                for b, fill in ((self.lower, -np.inf), (self.upper, np.inf)))
        return self._alpha

    def arrays(self, family: Trajectory) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``eq9``'s (alpha, lower, upper, options) for ``family``, built at the first use: the
        rule's fields are fixed from then on. ``options`` packs λ1, λ2, sparse (0 = off), the
        rate parameter's index (−1 = no timing rule), its step and its bounds."""
        alpha = self.rates(family.n_params)
        rate, options = self._options
        if options is None or rate != family.rate_index:
            r = family.rate_index if self.timing is not None else None
            step, (lo, hi) = (0.0, (0.0, 0.0)) if r is None else (self.timing.step,
                                                                  self.timing.bounds)
            options = np.array([self.lambda1, self.lambda2, self.sparse or 0,
                                -1 if r is None else r, step, lo, hi], dtype=float)
            self._options = (family.rate_index, options)
        return (alpha, *self._bounds, options)

    def update(
        self, family: Trajectory, theta: np.ndarray, tau: float, u_h: np.ndarray, dt: float,
        J: np.ndarray | None = None,
    ) -> tuple[np.ndarray, float]:
        """One tick of learning (``eq9``): returns the new θ and the (possibly rescaled) clock τ.

        J: the Jacobian at (θ, τ) if the caller already has it (else it is evaluated here).
        """
        if J is None:
            J = family.jacobian(theta, tau)
        new = np.empty(family.n_params)
        tau = eq9(J, u_h, theta, *self.arrays(family), float(tau), float(dt), new)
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
