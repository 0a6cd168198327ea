"""What the Section 6 scenarios share: the arm and its LQR gains, one simulated run through the
controller tick (``hardware.control.controller.Controller``), and the timing of one strategy update.

A scenario returns ``Run`` records (the controller's samples plus what only the live strategy
knows); ``analysis.metrics`` turns records into numbers.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from hardware.control.controller import Controller
from hardware.robots.arm import PlanarArm
from lqrl.lqr import lqr
from lqrl.strategies import Strategy
from lqrl.trajectories import Trajectory
from person.models import Participant

#: Eq. 3's weights for the arm, also the LQR design (Eq. 12): 400 on position, 1 on velocity
#: error (rad, rad/s), 1 on torque (N·m). On the arm they give a PD-like law with
#: Kp ≈ 20 N·m/rad: firm but easy to push (a ~1.3 Hz closed loop).
Q_ARM = np.diag([400.0, 400.0, 1.0, 1.0])
R_ARM = np.eye(2)
DT = 1e-3
#: ‖u_h‖ (N·m) above which a tick counts as interaction (the authors' 0.01 N·m)
THRESHOLD = 0.01


@dataclass
class Run:
    """One condition of a scenario: its label, samples (``hardware.control.samples``), the strategy
    after
    the run, the correct trajectory family and θ*, and scenario extras."""

    label: str
    samples: np.ndarray
    strategy: Strategy
    correct: Trajectory
    theta_star: np.ndarray
    extras: dict = field(default_factory=dict)


def arm_gain(arm: PlanarArm, q, Q=Q_ARM, R=R_ARM) -> np.ndarray:
    """The LQR gain (Eq. 12) of the arm linearised at rest at q."""
    A, B = arm.linearized(np.asarray(q, dtype=float))
    return lqr(A, B, Q, R)[0]


def simulate(
    label: str,
    strategy: Strategy,
    *,
    correct: Trajectory,
    theta_star,
    participant: Participant | None,
    duration: float,
    arm: PlanarArm | None = None,
    seed: int = 0,
) -> Run:
    """Run ``strategy`` on the arm for ``duration`` s, unpaced, through the controller tick.

    The arm starts in the initial trajectory's first state ξ(θ0, 0) (position and velocity),
    so the run begins without a start-up transient; no ramp (the simulations have none).
    """
    arm = PlanarArm(dt=DT) if arm is None else arm
    x0 = strategy.family.state(strategy.theta0, 0.0)
    arm.set_state(x0[: arm.n_joints], x0[arm.n_joints:])
    arm.enable()
    if participant is not None:
        participant.reset(seed)
    ctl = Controller(
        arm, strategy, correct=correct, theta_star=theta_star, participant=participant,
        ramp=0.0, interaction_threshold=THRESHOLD, dt=DT,
    )
    samples = ctl.run(duration)
    arm.disable()
    return Run(label, samples, strategy, correct, np.asarray(theta_star, dtype=float))


def time_update(strategy: Strategy, u_h, *, calls: int = 2000, spacing: float = DT) -> np.ndarray:
    """Wall time (s) of each of ``calls`` strategy steps that each receive the push ``u_h``.

    Steps are ``spacing`` s apart in the strategy's time (Replan needs its last solve finished
    to start the next, so it is timed with a spacing longer than a solve).
    """
    n = strategy.family.n_joints
    strategy.reset(0.0)
    x = np.zeros(2 * n)
    u_h = np.asarray(u_h, dtype=float)
    out = np.empty(calls)
    clock = time.perf_counter
    for k in range(calls):
        t0 = clock()
        strategy.step(k * spacing, x, u_h, DT)
        out[k] = clock() - t0
    return out


def rms_error(a: np.ndarray, b: np.ndarray) -> float:
    """Root-mean-square Euclidean distance between two sampled paths (rows are time)."""
    return float(np.sqrt(np.mean(np.sum((np.asarray(a) - np.asarray(b)) ** 2, axis=1))))
