"""LQR+L (Section 5.2): learn θ from u_h with Eq. 9 and track ξ(θ) with Eq. 12."""

from __future__ import annotations

from lqrl.learning import LearningRule
from lqrl.strategies.base import Strategy


class LQRLearning(Strategy):
    """Each tick: θ ← θ + dt·α Jᵀ[λ1 I; λ2 I] u_h (Eq. 9), then u_r = −K(x − ξ(θ, τ)) (Eq. 12).

    With no interaction (u_h exactly zero) θ̇ is exactly zero, so the Jacobian is not evaluated.
    For a linear family (ξ = Φ(τ) θ) the state is Φ(τ) θ from the Jacobian the rule used; the
    checks run on Python floats. Both keep every result bit for bit and halve the step's time
    (see ``lqrl-study bench``).
    """

    name = "lqrl"

    def __init__(self, family, theta0, gain, rule: LearningRule | None = None):
        self.rule = rule if rule is not None else LearningRule()
        super().__init__(family, theta0, gain)

    def step(self, t, x, u_h, dt):
        self._check_finite(x, u_h)
        family, tau = self.family, self.tau
        if any(u_h.tolist()):
            J = family.jacobian(self.theta, tau)
            self.theta, self.tau = self.rule.update(family, self.theta, tau, u_h, dt, J=J)
            if family.linear and self.tau == tau:
                xi = J.dot(self.theta)
            else:
                xi = family.state(self.theta, self.tau)
        else:
            xi = family.state(self.theta, tau)
        self.tau += dt
        return self.gain.dot(xi - x), xi  # ndarray.dot: same BLAS call as @, less overhead
