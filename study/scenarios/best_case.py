"""Section 6.1, best case (Fig. 2-3): the 2-DoF arm stirs, the person wants a different radius and
centre, and corrects by the trajectory error (the observation model, Eq. 5, no noise).

Setup: the trajectory family is Eq. 13 (``lqrl.trajectories.stirring``) in joint space,
θ = (spurious t offset rate, radius, centre q1, centre q2): θ0 = (0, 0.2, 0, 1.2) and
θ* = (0, 0.35, 0.25, 1.0) (rad; the t term should stay 0). The arm (``hardware.robots.arm``) is
horizontal, so gravity compensated; Eq. 12's gain is the LQR gain of the arm linearised at the
circle's centre with Q, R of ``common``. The person pushes u_h = 2 N·m/rad · (ξ(θ*) − ξ)_q
(``IdealParticipant``) for 20 s (about three stirring circles). Strategies:
- Deform: the authors' window (1 s, μ = 0.001);
- Replan: learned feature weights, SLSQP re-solve with fixed start and goal, new plan in use after
  its measured solve time (``lqrl.strategies.replan``);
- LQR+L: Eq. 9 with α = 1 for every parameter, λ1 = 1, λ2 = 0 (the authors' study program's
  rate) and Eq. 12.
"""

from __future__ import annotations

import time

import numpy as np

from hardware.robots.arm import PlanarArm
from lqrl.learning import LearningRule
from lqrl.strategies import make_strategy
from lqrl.trajectories import stirring
from person.models import IdealParticipant
from study.scenarios.common import DT, Run, arm_gain, simulate, time_update

THETA0 = np.array([0.0, 0.2, 0.0, 1.2])
THETA_STAR = np.array([0.0, 0.35, 0.25, 1.0])
HUMAN_KP = 2.0  # N·m/rad: a 0.2 rad error gets a 0.4 N·m push
STRATEGIES = ("deform", "replan", "lqrl")


def build(name: str, duration: float, family=None, gain=None):
    """The strategy ``name`` of this scenario (fresh, reset to t = 0)."""
    family = stirring() if family is None else family
    if gain is None:
        gain = arm_gain(PlanarArm(dt=DT), THETA0[2:])
    if name == "lqrl":
        return make_strategy("lqrl", family, THETA0, gain, rule=LearningRule(alpha=1.0))
    if name == "share":  # not in Section 6.1; built alike for the benchmark
        return make_strategy("share", family, THETA0, gain)
    if name == "deform":
        return make_strategy("deform", family, THETA0, gain, window=1.0, mu=1e-3, dt=DT)
    if name == "replan":
        return make_strategy(
            "replan", family, THETA0, gain, duration=duration, dt=DT, timer=time.perf_counter
        )
    raise ValueError(f"best case has no strategy {name!r}")


def run(duration: float = 20.0, seed: int = 0, strategies=STRATEGIES,
        timing_calls: int = 2000) -> dict[str, Run]:
    """Every strategy's run; ``extras`` hold the final learned trajectory and update times."""
    family = stirring()
    gain = arm_gain(PlanarArm(dt=DT), THETA0[2:])
    times = np.arange(0.0, duration, 0.01)
    runs = {}
    for name in strategies:
        strategy = build(name, duration, family, gain)
        r = simulate(
            name, strategy, correct=family, theta_star=THETA_STAR,
            participant=IdealParticipant(kp=HUMAN_KP), duration=duration, seed=seed,
        )
        r.extras["times"] = times
        r.extras["learned"] = strategy.trajectory(times)
        r.extras["correct"] = family.sample(THETA_STAR, times)[:, :2]
        r.extras["initial"] = family.sample(THETA0, times)[:, :2]
        if name == "replan":
            r.extras["update_seconds"] = np.array(strategy.solve_seconds)
        else:
            fresh = build(name, duration, family, gain)
            r.extras["update_seconds"] = time_update(fresh, [0.3, -0.2], calls=timing_calls)
        runs[name] = r
    return runs
