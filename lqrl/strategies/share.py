"""Share: shared control that cedes to the human while they interact (Section 6.2, 7.1)."""

from __future__ import annotations

import math

from lqrl.strategies.base import Strategy


class Share(Strategy):
    """Gains go to zero while ‖u_h‖ > threshold; after ``quiet`` s without interaction they ramp
    back to full over ``ramp`` s. The trajectory ξ(θ0) never changes.

    Defaults are the authors' study program: 0.01 N·m, 1 s quiet, 2.5 s ramp.
    """

    name = "share"

    def __init__(self, family, theta0, gain, threshold=0.01, quiet=1.0, ramp=2.5):
        self.threshold, self.quiet, self.ramp = float(threshold), float(quiet), float(ramp)
        super().__init__(family, theta0, gain)

    def reset(self, t0: float = 0.0) -> None:
        super().reset(t0)
        self.last_interaction = -math.inf
        self.scale = 1.0

    @property
    def interacting(self) -> bool:
        return self.scale == 0.0

    def step(self, t, x, u_h, dt):
        self._check_inputs(x, u_h)
        if float(u_h.dot(u_h)) > self.threshold**2:  # ndarray.dot: np.dot's BLAS call, cheaper
            self.last_interaction = t
            self.scale = 0.0
        else:
            since = t - self.last_interaction - self.quiet
            self.scale = 1.0 if since >= self.ramp else max(0.0, since / self.ramp)
        xi = self._fixed_state(dt)
        self.tau += dt
        return self._track(x, xi, self.scale), xi
