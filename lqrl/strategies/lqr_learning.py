"""LQR+L (Section 5.2): learn θ from u_h with Eq. 9 and track ξ(θ) with Eq. 12."""

from __future__ import annotations

from lqrl.learning import LearningRule
from lqrl.strategies.base import Strategy


class LQRLearning(Strategy):
    """Each tick: θ ← θ + dt·α Jᵀ[λ1 I; λ2 I] u_h (Eq. 9), then u_r = −K(x − ξ(θ, τ)) (Eq. 12).

    With no interaction (u_h exactly zero) θ̇ is exactly zero, so the Jacobian is not evaluated.
    """

    name = "lqrl"

    def __init__(self, family, theta0, gain, rule: LearningRule | None = None):
        self.rule = rule if rule is not None else LearningRule()
        super().__init__(family, theta0, gain)

    def step(self, t, x, u_h, dt):
        self._check_finite(x, u_h)
        if u_h.any():
            self.theta, self.tau = self.rule.update(self.family, self.theta, self.tau, u_h, dt)
        xi = self.family.state(self.theta, self.tau)
        self.tau += dt
        return self._track(x, xi), xi
