"""LQR+L (Section 5.2): learn θ from u_h with Eq. 9 and track ξ(θ) with Eq. 12."""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import partial
from typing import NamedTuple

import numpy as np

from lqrl import _compiled
from lqrl.layouts import StepKind
from lqrl.learning import LearningRule, eq9
from lqrl.lqr import eq12
from lqrl.strategies.base import KernelState, Strategy, input_problem
from lqrl.trajectories import Stirring, WristFamily


class Equations(NamedTuple):
    """The equations a tick is made of: the NumPy references, or their kernels (``COMPILED``:
    the same results, tested)."""

    input_problem: Callable
    eq9: Callable
    eq12: Callable


REFERENCES = Equations(input_problem, eq9, eq12)
COMPILED = Equations(_compiled.input_problem, _compiled.eq9, _compiled.eq12)


def lqrl_tick(state, jacobian, u_h, x, K, params, rule, theta, tau, dt, theta_out, xi, u_r,
              equations: Equations = REFERENCES):
    """One tick of LQR+L for the family with ``state`` ξ(θ, t) and ``jacobian`` ∂ξ/∂θ:

        θ' = θ + dt·α Jᵀ[λ1 I; λ2 I] u_h   (Eq. 9, ``eq9``; J at (θ, τ); only while u_h ≠ 0,
                                            as θ̇ = 0 otherwise)
        u_r = −K (x − ξ(θ', τ'))          (Eq. 12, ``eq12``)

    into ``theta_out``, ``xi`` and ``u_r``. Returns τ' (rescaled when the timing rule moved g);
    NaN, having changed nothing, if x or u_h is refused by ``input_problem``.
    """
    if equations.input_problem(x, u_h, u_r.shape[0]):
        return math.nan
    if u_h.any():
        tau = equations.eq9(jacobian(theta, tau), u_h, theta, tau, dt, params, rule, theta_out)
    else:
        theta_out[:] = theta
    xi[:] = state(theta_out, tau)
    equations.eq12(K, xi, x, 1.0, u_r)
    return tau


#: ``lqrl_tick`` compiled for the families with compiled kernels (the study's wrist family, the
#: stirring task), each tested equal to ``lqrl_tick`` with that family's ξ and ∂ξ/∂θ; every
#: other family runs ``lqrl_tick`` itself, made of the compiled equations
KERNELS = {WristFamily: _compiled.wrist_lqrl_tick, Stirring: _compiled.stirring_lqrl_tick}


class LQRLearning(Strategy):
    """Each tick: θ ← θ + dt·α Jᵀ[λ1 I; λ2 I] u_h (Eq. 9), then u_r = −K(x − ξ(θ, τ)) (Eq. 12):
    one call of ``lqrl_tick`` (or of its compiled kernel for the family, ``KERNELS``)."""

    name = "lqrl"

    def __init__(self, family, theta0, gain, rule: LearningRule | None = None):
        self.rule = rule if rule is not None else LearningRule()
        self._params = self.rule.parameters(family)
        super().__init__(family, theta0, gain)

    def _tick(self):
        # looked up, not kept: a strategy is pickled to the controller process, where a
        # pickled kernel is rebuilt and compiled anew (seconds, inside the 1 kHz loop)
        kernel = KERNELS.get(type(self.family))
        if kernel is not None:
            return kernel
        return partial(lqrl_tick, self.family.state, self.family.jacobian, equations=COMPILED)

    def step(self, t, x, u_h, dt):
        theta, xi = np.empty(self.theta.shape[0]), np.empty(2 * self.family.n_joints)
        u_r = np.empty(self.gain.shape[0])
        tau = self._tick()(u_h, x, self.gain, self._params, self.rule.options, self.theta,
                           self.tau, dt, theta, xi, u_r)
        if tau != tau:  # NaN: the inputs were refused
            self._reject(x, u_h)
        self.theta = theta
        self.tau = tau + dt
        return u_r, xi

    def kernel_state(self):
        """``wrist_lqrl_tick`` (the wrist family's ``lqrl_tick``) on this rule."""
        if not self._on_wrist():
            return None
        return KernelState.of(self, StepKind.LQRL_WRIST, params=self._params,
                              rule=self.rule.options)
