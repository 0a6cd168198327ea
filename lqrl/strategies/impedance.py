"""A no-learning impedance baseline: LQR tracking of the initial trajectory ξ(θ0)."""

from __future__ import annotations

from lqrl.layouts import StepKind
from lqrl.strategies.base import KernelState, Strategy


class Impedance(Strategy):
    """Tracks ξ(θ0, t) with Eq. 12 and never changes it; the human feels a fixed impedance."""

    name = "impedance"

    def step(self, t, x, u_h, dt):
        self._check_inputs(x, u_h)
        xi = self._fixed_state(dt)
        self.tau += dt
        return self._track(x, xi), xi

    def kernel_state(self):
        return KernelState.of(self, StepKind.IMPEDANCE) if self._on_wrist() else None
