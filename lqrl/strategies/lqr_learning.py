"""LQR+L (Section 5.2): learn θ from u_h with Eq. 9 and track ξ(θ) with Eq. 12."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from lqrl.learning import LearningRule, eq9
from lqrl.strategies.base import Strategy, eq12, input_problem
from lqrl.trajectories import WristFamily, _wrist_jacobian, _wrist_state

_F64, _VEC, _MAT, _OUT = types.float64, types.float64[:], types.float64[:, :], types.float64[::1]


@njit(_F64(_MAT, _VEC, _VEC, _VEC, _VEC, _VEC, _VEC, _F64, _F64, _VEC, _MAT, _OUT, _OUT, _OUT),
      cache=True, boundscheck=True)
def _linear_step(J, u_h, theta, alpha, lower, upper, options, tau, dt, x, K, theta_out, xi,
                 u_r):
    """A push's tick for a linear family ξ = Φ(τ) θ (J = Φ): θ by ``eq9``, ξ = Φ θ, u_r by
    ``eq12``, in one compiled call. Returns τ (a linear family has no rate parameter, so it
    is unchanged)."""
    tau = eq9(J, u_h, theta, alpha, lower, upper, options, tau, dt, theta_out)
    for i in range(J.shape[0]):
        v = 0.0
        for k in range(J.shape[1]):
            v += J[i, k] * theta_out[k]
        xi[i] = v
    eq12(K, xi, x, 1.0, u_r)
    return tau


@njit(_F64(_VEC, _VEC, _VEC, _VEC, _VEC, _VEC, _F64, _F64, _VEC, _MAT, _OUT, _OUT, _OUT),
      cache=True, boundscheck=True)
def _wrist_step(u_h, theta, alpha, lower, upper, options, tau, dt, x, K, theta_out, xi, u_r):
    """A tick for the study's wrist family in one compiled call: while the person pushes,
    θ by ``eq9`` with the family's Jacobian at (θ, τ) (else θ stays); then ξ(θ, τ) and u_r by
    ``eq12``. Returns τ (rescaled when the timing rule moved g); NaN, having changed nothing,
    if x or u_h is refused by ``input_problem``."""
    if input_problem(x, u_h, u_r.shape[0]):
        return math.nan
    pushing = False
    for j in range(u_h.shape[0]):
        pushing = pushing or u_h[j] != 0.0
    if pushing:
        J = np.zeros((xi.shape[0], theta.shape[0]))
        _wrist_jacobian(theta, tau, J)
        tau = eq9(J, u_h, theta, alpha, lower, upper, options, tau, dt, theta_out)
    else:
        theta_out[:] = theta
    _wrist_state(theta_out, tau, xi)
    eq12(K, xi, x, 1.0, u_r)
    return tau


#: one-call ticks for the non-linear families whose state and Jacobian are compiled kernels
_COMPILED_TICKS = {WristFamily: _wrist_step}


class LQRLearning(Strategy):
    """Each tick: θ ← θ + dt·α Jᵀ[λ1 I; λ2 I] u_h (Eq. 9), then u_r = −K(x − ξ(θ, τ)) (Eq. 12).

    With no interaction (u_h exactly zero) θ̇ is exactly zero, so the Jacobian is not evaluated.
    For a linear family (ξ = Φ(τ) θ) the state is Φ(τ) θ from the Jacobian the rule used, and
    a push's tick is one compiled call (``_linear_step``); so is every tick for a family with
    compiled kernels (``_COMPILED_TICKS``: the study's wrist family).
    """

    name = "lqrl"

    def __init__(self, family, theta0, gain, rule: LearningRule | None = None):
        self.rule = rule if rule is not None else LearningRule()
        super().__init__(family, theta0, gain)
        if family.linear and family.rate_index is not None:
            raise ValueError("a linear trajectory family cannot have a rate parameter")
        self._rule_arrays = self.rule.arrays(family)  # the rule's fields are fixed from here on

    def step(self, t, x, u_h, dt):
        family, tau = self.family, self.tau
        # looked up, not kept: a strategy is pickled to the controller process, where a
        # pickled kernel is rebuilt and compiled anew (seconds, inside the 1 kHz loop)
        compiled_tick = _COMPILED_TICKS.get(type(family))
        if compiled_tick is not None:
            theta, xi, u_r = np.empty(self.theta.shape[0]), np.empty(2 * family.n_joints), \
                np.empty(self.gain.shape[0])
            tau = compiled_tick(u_h, self.theta, *self._rule_arrays, tau, dt, x, self.gain,
                                theta, xi, u_r)
            if tau != tau:  # NaN: the inputs were refused
                self._reject(x, u_h)
            self.theta = theta
            self.tau = tau + dt
            return u_r, xi
        self._check_inputs(x, u_h)
        if not any(u_h.tolist()):
            xi = family.state(self.theta, tau)
        elif family.linear:
            J = family.jacobian(self.theta, tau)
            theta, xi, u_r = np.empty(J.shape[1]), np.empty(J.shape[0]), np.empty(x.shape[0] // 2)
            _linear_step(J, u_h, self.theta, *self._rule_arrays, tau, dt, x, self.gain, theta,
                         xi, u_r)
            self.theta = theta
            self.tau = tau + dt
            return u_r, xi
        else:
            self.theta, self.tau = self.rule.update(family, self.theta, tau, u_h, dt)
            xi = family.state(self.theta, self.tau)
        self.tau += dt
        return self._track(x, xi), xi
