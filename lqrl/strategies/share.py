"""Share: shared control that cedes to the human while they interact (Section 6.2, 7.1)."""

from __future__ import annotations

import math

import numpy as np

from lqrl import _compiled
from lqrl.errors import InputError
from lqrl.layouts import SHARE, StepKind
from lqrl.lqr import eq12
from lqrl.strategies.base import KernelState, Strategy, input_problem


def share_tick(K, xi, x, u_h, t, share, u_r) -> bool:
    """One tick of Share: while ‖u_h‖ > threshold the gains are 0 (the person has the robot);
    ``quiet`` s after the last interaction they ramp back to full over ``ramp`` s; then
    u_r = scale · K (ξ − x) (Eq. 12, ``eq12``).

    share: the ``SHARE`` record (options, and the state this updates). Returns False, having
    changed nothing, if x or u_h is refused by ``input_problem``.
    """
    if input_problem(x, u_h, u_r.shape[0]):
        return False
    s = share[0]
    if u_h @ u_h > s["threshold_squared"]:
        s["last"], s["scale"] = t, 0.0
    else:
        since = t - s["last"] - s["quiet"]
        # ramp = 0: back to full at once (never a division by it)
        s["scale"] = 1.0 if since >= s["ramp"] else (0.0 if since <= 0.0 else since / s["ramp"])
    eq12(K, xi, x, s["scale"], u_r)
    return True


#: each equation of this module and its compiled kernel
KERNELS = {share_tick: _compiled.share_tick}


class Share(Strategy):
    """Gains go to zero while ‖u_h‖ > threshold; after ``quiet`` s without interaction they ramp
    back to full over ``ramp`` s (``share_tick``). The trajectory ξ(θ0) never changes.

    Defaults are the authors' study program: 0.01 N·m, 1 s quiet, 2.5 s ramp.
    """

    name = "share"
    cedes = True  # ``Ceding``: ``interacting`` says when the person has the robot

    def __init__(self, family, theta0, gain, threshold=0.01, quiet=1.0, ramp=2.5):
        self.threshold, self.quiet, self.ramp = float(threshold), float(quiet), float(ramp)
        if not (self.ramp >= 0 and self.quiet >= 0 and self.threshold >= 0) or not all(
                map(math.isfinite, (self.threshold, self.quiet, self.ramp))):
            raise InputError(f"share: ramp, quiet and threshold must be finite and >= 0; "
                             f"got ramp={ramp}, quiet={quiet}, threshold={threshold}")
        super().__init__(family, theta0, gain)

    def reset(self, t0: float = 0.0) -> None:
        super().reset(t0)
        # no interaction yet, full gains
        self._share = np.array([(self.threshold**2, self.quiet, self.ramp, -math.inf, 1.0)],
                               dtype=SHARE)

    @property
    def scale(self) -> float:
        """How much of the gains is in force (0 while the person interacts, then back to 1)."""
        return float(self._share[0]["scale"])

    @property
    def interacting(self) -> bool:
        """The gains are ceded (zero): the person interacts."""
        return self.scale == 0.0

    def step(self, t, x, u_h, dt):
        xi = self._fixed_state(dt)
        u_r = np.empty(self.gain.shape[0])
        if not _compiled.share_tick(self.gain, xi, x, u_h, float(t), self._share, u_r):
            self._reject(x, u_h)
        self.tau += dt
        return u_r, xi

    def kernel_state(self):
        """``share_tick``'s kernel on this strategy's own ``SHARE`` record."""
        return KernelState.of(self, StepKind.SHARE, share=self._share) if self._on_wrist() \
            else None
