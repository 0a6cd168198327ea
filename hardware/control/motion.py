"""Robot motions outside a trial: hold a pose, or go to one along a minimum-jerk path.

``GoTo`` is a ``Strategy`` so the same controller tick (and safety) drives it. It ignores the
human torque and reports its set point as θ of the wrist family with a = b = 0, g = 1, i.e.
ξ(θ) = (c, d, e) = the pose it holds.
"""

from __future__ import annotations

import numpy as np

from lqrl.errors import InputError
from lqrl.layouts import StepKind
from lqrl.strategies import Strategy
from lqrl.strategies.base import KernelState
from lqrl.trajectories import WristFamily

#: the authors' PD gains once ramped (docs/design.md §4):
#: Kp = [6.25, 5, 5], Kd = [0.29, 0.25, 0.0625]
HOLD_GAIN = np.hstack([np.diag([6.25, 5.0, 5.0]), np.diag([0.2875, 0.25, 0.0625])])


class GoTo(Strategy):
    """Minimum-jerk from ``start`` to ``goal`` (rad) over ``duration`` s, then hold ``goal``:
    q_d = start + (goal − start)·(10s³ − 15s⁴ + 6s⁵), s = τ/duration; u_r = K(ξ_d − x)."""

    name = "goto"

    def __init__(self, start, goal, duration: float = 2.0, gain=HOLD_GAIN):
        self.start = np.asarray(start, dtype=float).copy()
        self.goal = np.asarray(goal, dtype=float).copy()
        if self.start.shape != (3,) or self.goal.shape != (3,):
            raise InputError("GoTo: start and goal must be 3 joint angles (rad)")
        if duration < 0:
            raise InputError("GoTo: duration must be >= 0 s")
        self.duration = float(duration)
        super().__init__(WristFamily(), self._theta(self.start), gain)

    @staticmethod
    def _theta(q):
        return np.array([0.0, 0.0, q[0], q[1], q[2], 0.0, 1.0])

    def step(self, t, x, u_h, dt):
        if self.duration > 0 and self.tau < self.duration:
            s = self.tau / self.duration  # (products, not powers: the kernel's operations)
            shape = s * s * s * (10 - 15 * s + 6 * s * s)
            rate = 30 * s * s * ((1 - s) * (1 - s)) / self.duration
        else:
            shape, rate = 1.0, 0.0
        d = self.goal - self.start
        xi = np.concatenate([self.start + d * shape, d * rate])
        self.theta = self._theta(xi[:3])
        self.tau += dt
        return self._track(x, xi), xi

    def kernel_state(self):
        """``lqrl._compiled.goto_point`` and Eq. 12 (``StepKind.GOTO``): H = [start, goal,
        duration]."""
        return KernelState.of(self, StepKind.GOTO,
                              H=np.concatenate((self.start, self.goal, [self.duration])))
