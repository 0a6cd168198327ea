"""The kitchen pick-and-place task of Sections 6.2 and 6.3 on the 2-DoF arm, seen from above.

The arm's base is at the origin of the counter; it carries a pot from P = (0.55, −0.30) m to
G = (0.45, 0.40) m in T = 4 s along a joint-space DMP (``lqrl.dmp``, 10 basis functions,
weights θ = 0: the unforced, critically damped movement; α_z = 12 so that it takes the whole
4 s). Half way (at t_half, when it has covered half the joint-space distance), that movement
passes right over the stove S. The person stands at
U = (0.85, 0.55) m, beyond the place position.

Features are forcing directions of the DMP (``DMP(directions=...)``): d_s, the joint-space unit
direction that moves the hand straight away from S at t_half (in the plane, across the path, to
the side away from the base), and d_u, the one that moves it straight away from U at t_late,
when three quarters of the distance are covered. The
robot's hypothesis space is the stove feature only: ``DMP(directions=[d_s])``, θ ∈ R¹⁰. The
person's correct trajectory is ``DMP(directions=[d_s, d_u])`` with θ* = (w_s c_s, w_u c_u):
c_s, c_u are the weights that bend the movement by a smooth bump (unit peak, rad, joint-space
norm, 0.6 s wide) centred at t_half and at t_late, w_s = 0.25 rad, and w_u the hidden feature's
weight (0 in Section 6.2, swept in 6.3).

People (``hardware.participants``), both with a firm hand, k_p = 10 N·m/rad and
k_v = 1 N·m·s/rad, pushing only while it matters (``Intermittent``: start above 0.5 N·m, let go
below 0.1 N·m): *ideal* (the observation model, ξ(θ*) − ξ(θ)) and *actual* (ξ(θ*) − x). Share's
person is the actual one: Share never changes ξ(θ), so a person pushing by ξ(θ*) − ξ(θ) would push
an unresisting arm forever. LQR+L uses Eq. 9 with the rates ``normalised_rates(gain=1)``.
"""

from __future__ import annotations

import numpy as np

from hardware.arm import PlanarArm
from hardware.participants import ActualParticipant, IdealParticipant, Intermittent
from lqrl.dmp import DMP
from lqrl.learning import LearningRule, normalised_rates
from lqrl.strategies import make_strategy
from study.scenarios.common import DT, Run, arm_gain, simulate

PICK = np.array([0.55, -0.30])
PLACE = np.array([0.45, 0.40])
USER = np.array([0.85, 0.55])
MOVE = 4.0  # s
TRIAL = 5.0  # s
N_BASIS = 10
ALPHA_Z = 12.0
W_STOVE = 0.25  # rad
KP, KV = 10.0, 1.0
START, STOP = 0.5, 0.1  # N·m
CONDITIONS = ("share", "lqrl_ideal", "lqrl_actual")


def _away(arm: PlanarArm, q, direction) -> np.ndarray:
    """Unit joint-space direction that moves the hand along ``direction`` (m) at q."""
    d = np.linalg.solve(arm.jacobian(q), np.asarray(direction, dtype=float))
    return d / np.linalg.norm(d)


def _dmp(q0, q1, directions=None) -> DMP:
    return DMP(q0, q1, MOVE, N_BASIS, directions=directions, alpha_z=ALPHA_Z, resolution=DT)


def _bump_weights(q0, q1, direction, centre) -> np.ndarray:
    dmp = _dmp(q0, q1, direction[:, None])
    times = np.linspace(0.0, MOVE, 201)
    base = dmp.sample(np.zeros(N_BASIS), times)[:, :2]
    bump = np.exp(-(((times - centre) / (0.15 * MOVE)) ** 2))
    return dmp.weights_for(base + bump[:, None] * direction, times)


class Kitchen:
    """The task's geometry, families and weights (see the module docstring)."""

    def __init__(self):
        self.arm = PlanarArm(dt=DT)
        self.q_pick = self.arm.ik(PICK)
        self.q_place = self.arm.ik(PLACE)
        nominal = _dmp(self.q_pick, self.q_place)
        zero = np.zeros(nominal.n_params)
        times = np.arange(0.0, MOVE, 0.01)
        path = nominal.sample(zero, times)[:, :2]
        covered = np.linalg.norm(path - self.q_pick, axis=1) / np.linalg.norm(
            self.q_place - self.q_pick
        )
        self.t_half = float(times[np.searchsorted(covered, 0.5)])
        self.t_late = float(times[np.searchsorted(covered, 0.75)])
        q_mid = nominal.state(zero, self.t_half)[:2]
        q_late = nominal.state(zero, self.t_late)[:2]
        self.stove = self.arm.fk(q_mid)
        v = self.arm.jacobian(q_mid) @ nominal.state(zero, self.t_half)[2:]
        across = np.array([v[1], -v[0]]) / np.linalg.norm(v)
        if across @ self.stove < 0:  # the side away from the base
            across = -across
        self.d_stove = _away(self.arm, q_mid, across)
        from_user = self.arm.fk(q_late) - USER
        self.d_user = _away(self.arm, q_late, from_user / np.linalg.norm(from_user))
        self.c_stove = _bump_weights(self.q_pick, self.q_place, self.d_stove, self.t_half)
        self.c_user = _bump_weights(self.q_pick, self.q_place, self.d_user, self.t_late)
        self.robot_family = _dmp(self.q_pick, self.q_place, self.d_stove[:, None])
        self.correct_family = _dmp(
            self.q_pick, self.q_place, np.column_stack([self.d_stove, self.d_user])
        )
        self.theta0 = np.zeros(N_BASIS)
        self.gain = arm_gain(self.arm, q_mid)
        times = np.linspace(0.0, TRIAL, 101)
        self.rates = normalised_rates(self.robot_family, self.theta0, times, gain=1.0)

    def theta_star(self, hidden: float) -> np.ndarray:
        return np.concatenate([W_STOVE * self.c_stove, hidden * self.c_user])

    def strategy(self, condition: str):
        if condition == "share":
            return make_strategy("share", self.robot_family, self.theta0, self.gain)
        rule = LearningRule(alpha=self.rates)
        return make_strategy("lqrl", self.robot_family, self.theta0, self.gain, rule=rule)

    def participant(self, condition: str):
        model = IdealParticipant if condition == "lqrl_ideal" else ActualParticipant
        return Intermittent(model(KP, KV), START, STOP)

    def run(self, condition: str, hidden: float = 0.0, seed: int = 0) -> Run:
        r = simulate(
            condition, self.strategy(condition), correct=self.correct_family,
            theta_star=self.theta_star(hidden), participant=self.participant(condition),
            duration=TRIAL, seed=seed,
        )
        r.extras["hidden_weight"] = float(hidden)
        return r
