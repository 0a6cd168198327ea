"""Share: shared control that cedes to the human while they interact (Section 6.2, 7.1)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from lqrl.strategies.base import Strategy, eq12, input_problem

_LAST, _SCALE = 0, 1  # ``_share_step``'s state: the last interaction's time, the gain scale
_THRESHOLD2, _QUIET, _RAMP = 0, 1, 2  # its options: threshold², quiet and ramp times


@njit(types.boolean(types.float64[:, :], types.float64[:], types.float64[:], types.float64[:],
                    types.float64, types.float64[::1], types.float64[::1], types.float64[::1]),
      cache=True, boundscheck=True)
def _share_step(K, xi, x, u_h, t, state, options, u_r):
    """One tick of Share in one compiled call: while ‖u_h‖ > threshold the gains are 0; after
    ``quiet`` s without interaction they ramp back to full over ``ramp`` s; u_r by ``eq12``
    with the gains so scaled. Returns False, having changed nothing, if x or u_h is refused
    by ``input_problem``."""
    if input_problem(x, u_h, u_r.shape[0]):
        return False
    size = 0.0
    for v in u_h:
        size += v * v
    if size > options[_THRESHOLD2]:
        state[_LAST] = t
        state[_SCALE] = 0.0
    else:
        since = t - state[_LAST] - options[_QUIET]
        ramp = options[_RAMP]
        state[_SCALE] = 1.0 if since >= ramp else max(0.0, since / ramp)
    eq12(K, xi, x, state[_SCALE], u_r)
    return True


class Share(Strategy):
    """Gains go to zero while ‖u_h‖ > threshold; after ``quiet`` s without interaction they ramp
    back to full over ``ramp`` s. The trajectory ξ(θ0) never changes.

    Defaults are the authors' study program: 0.01 N·m, 1 s quiet, 2.5 s ramp.
    """

    name = "share"

    def __init__(self, family, theta0, gain, threshold=0.01, quiet=1.0, ramp=2.5):
        self.threshold, self.quiet, self.ramp = float(threshold), float(quiet), float(ramp)
        self._options = np.array([self.threshold**2, self.quiet, self.ramp])
        super().__init__(family, theta0, gain)

    def reset(self, t0: float = 0.0) -> None:
        super().reset(t0)
        self._state = np.array([-math.inf, 1.0])  # no interaction yet, full gains

    @property
    def scale(self) -> float:
        """How much of the gains is in force (0 while the person interacts, then back to 1)."""
        return float(self._state[_SCALE])

    @property
    def last_interaction(self) -> float:
        return float(self._state[_LAST])

    @property
    def interacting(self) -> bool:
        return self.scale == 0.0

    def step(self, t, x, u_h, dt):
        xi = self._fixed_state(dt)
        u_r = np.empty(self.gain.shape[0])
        if not _share_step(self.gain, xi, x, u_h, float(t), self._state, self._options, u_r):
            self._reject(x, u_h)
        self.tau += dt
        return u_r, xi
