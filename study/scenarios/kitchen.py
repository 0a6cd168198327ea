"""The kitchen pick-and-place task of Sections 6.2 and 6.3 on the 2-DoF arm, seen from above.

Geometry (chosen for this project; the paper gives none). The arm's base is at the origin of
the counter; it carries a pot from P = (0.55, −0.30) m to G = (0.45, 0.40) m in T = 4 s. The
unforced movement is a joint-space DMP (``lqrl.dmp``, 30 basis functions per joint: enough to
render the stove feature's narrow bend to ~2 %; α_z = 12 so that it takes the whole 4 s) from P
to G. Half way (at t_half, half the joint-space distance
covered) it passes over the stove: a burner of radius 0.10 m (a large domestic burner) centred
S, 0.05 m from the path on the side of the base (both assumed). The person stands at
U = (0.85, 0.55) m, beyond the place position.

Hypothesis (Section 6.2: "a DMP"; Section 6.3: "the distance-to-stove feature (which is weighted
by θ)"). θ weighs features of the hand's position (``features``): the distance to the stove,
felt within 0.15 m of its centre (the burner plus 5 cm), φ_s = 0.15 tanh(‖p − S‖ / 0.15), and the
distance to the person, felt within their personal space, φ_u = 0.45 tanh(‖p − U‖ / 0.45)
(Hall's personal distance starts at 0.45 m). Each feature's gradient along the unforced
movement gives its shape δ_k (unit peak bend, rad); the DMP's weights are Σ θ_k C_k
(``features.WeightedFeatures``). The robot's family has the stove feature only, θ ∈ R¹, θ0 = 0.
The person's correct trajectory is the family with both features, θ* = (w_s, w_u): w_s =
0.25 rad of bend away from the stove, w_u the hidden feature's weight (0 in Section 6.2, swept in
6.3).

LQR+L: Eq. 9 with λ1 = 1, λ2 = 0 (the authors' study program) and the rate
``normalised_rates(gain=1)``; Eq. 12's gain is the arm's LQR gain on the task (``common``).
Share cedes control whenever pHRI occurs (Section 6.2): its gains are zero while ‖u_h‖ exceeds
0.01 N·m and back in full at the next tick without contact (no quiet time, no ramp).

The person (``Person``, the same for every condition; the paper fixes none of its numbers). They
push by Eq. 5 with the robot's λ's, u_h = k_p (λ1 e_p + λ2 e_v) = k_p e_p, and only while it
matters: they take hold once ‖e_p‖ exceeds ``engage`` rad and let go once it is below
``release`` (``Intermittent``). What they look at is the condition's: e = ξ(θ*) − ξ(θ), the
robot's plan (*ideal*, the observation model itself), or e = ξ(θ*) − x, where the robot is
(*actual*; Share's person too: Share never changes ξ(θ), so a person pushing by the plan's error
would push forever). The default, k_p = 10 N·m/rad, is half the robot's own stiffness
(K_p ≈ 20); engage 0.05 rad (≈ 4 cm at the hand) and release 0.01 rad are chosen, not measured.
``PEOPLE`` are the settings of the sensitivity table.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from hardware.robots.arm import PlanarArm
from lqrl.dmp import DMP
from lqrl.learning import LearningRule, normalised_rates
from lqrl.strategies import make_strategy
from person.models import ActualParticipant, IdealParticipant, Intermittent
from study.scenarios.common import DT, Run, arm_gain, simulate
from study.scenarios.features import WeightedFeatures, feature_shape, ranged_distance

PICK = np.array([0.55, -0.30])
PLACE = np.array([0.45, 0.40])
USER = np.array([0.85, 0.55])
MOVE = 4.0  # s
TRIAL = 5.0  # s
N_BASIS = 30
ALPHA_Z = 12.0
STOVE_RADIUS = 0.10  # m, the burner
STOVE_OFFSET = 0.05  # m, from the path to the burner's centre
STOVE_REACH = 0.15  # m, where the distance to the stove stops mattering
USER_REACH = 0.45  # m, personal distance (Hall 1966)
W_STOVE = 0.25  # rad
CONDITIONS = ("share", "lqrl_ideal", "lqrl_actual")
#: Eq. 9's observation-model weights, the authors' study program's
RULE_LAMBDA1, RULE_LAMBDA2 = 1.0, 0.0


@dataclass(frozen=True)
class Person:
    """One simulated person's settings: k_p (N·m/rad) and when they take hold and let go, by
    the size of the position error they look at (rad)."""

    kp: float
    kv: float = 0.0
    engage: float = 0.05
    release: float = 0.01

    def participant(self, sees: str) -> Intermittent:
        """This person looking at the ``"plan"`` (ξ(θ*) − ξ(θ)) or at the ``"robot"``
        (ξ(θ*) − x): u_h = k_p e_p + k_v e_v while holding. They take hold and let go by
        ‖e_p‖: with k_v = 0 that is ‖u_h‖ = k_p ‖e_p‖ against k_p·engage and k_p·release."""
        model = {"plan": IdealParticipant, "robot": ActualParticipant}[sees]
        return Intermittent(model(self.kp, self.kv), self.kp * self.engage,
                            self.kp * self.release)

    def as_dict(self) -> dict:
        return asdict(self)


#: k_v = k_p λ2 / λ1 = 0: the person of the robot's observation model (Eq. 5, λ2 = 0)
DEFAULT_PERSON = Person(kp=10.0)
#: the sensitivity table's people: half as stiff as the default and as stiff as the robot; one
#: who steps in at smaller errors; and two who also push by the velocity error (k_v > 0, which
#: the robot's λ2 = 0 ignores: their "ideal" condition is no longer the observation model)
PEOPLE = (
    Person(kp=5.0), DEFAULT_PERSON, Person(kp=20.0), Person(kp=10.0, engage=0.02, release=0.005),
    Person(kp=10.0, kv=1.0), Person(kp=10.0, kv=2.0),
)


def _dmp(q0, q1) -> DMP:
    return DMP(q0, q1, MOVE, N_BASIS, alpha_z=ALPHA_Z, resolution=DT)


class Kitchen:
    """The task's geometry, features, families and people (see the module docstring)."""

    def __init__(self):
        self.arm = arm = PlanarArm(dt=DT)
        self.q_pick, self.q_place = arm.ik(PICK), arm.ik(PLACE)
        dmp = _dmp(self.q_pick, self.q_place)
        times = np.arange(0.0, TRIAL + DT / 2, 0.01)  # the shapes hold the goal after MOVE
        states = dmp.sample(np.zeros(dmp.n_params), times)
        path = states[:, :2]
        covered = np.linalg.norm(path - self.q_pick, axis=1) / np.linalg.norm(
            self.q_place - self.q_pick)
        k_half = int(np.searchsorted(covered, 0.5))
        self.t_half = float(times[k_half])
        self.t_late = float(times[np.searchsorted(covered, 0.75)])
        mid = arm.fk(path[k_half])
        v = arm.jacobian(path[k_half]) @ states[k_half, 2:]
        across = np.array([v[1], -v[0]]) / np.linalg.norm(v)
        if across @ mid > 0:  # towards the base
            across = -across
        self.stove = mid + STOVE_OFFSET * across
        shapes = {
            "stove": feature_shape(arm, ranged_distance(self.stove, STOVE_REACH), path, times,
                                   MOVE),
            "user": feature_shape(arm, ranged_distance(USER, USER_REACH), path, times, MOVE),
        }
        self.correct_family = WeightedFeatures.fit(dmp, shapes, times)
        self.robot_family = WeightedFeatures(dmp, self.correct_family.columns[:, :1], ["stove"])
        self.theta0 = np.zeros(1)
        self.gain = arm_gain(arm, path[k_half])
        self.rates = normalised_rates(self.robot_family, self.theta0,
                                      np.linspace(0.0, TRIAL, 101), gain=1.0)

    def theta_star(self, hidden: float) -> np.ndarray:
        return np.array([W_STOVE, hidden])

    def strategy(self, condition: str):
        if condition == "share":  # cedes only while the person is in contact
            return make_strategy("share", self.robot_family, self.theta0, self.gain,
                                 quiet=0.0, ramp=0.0)
        rule = LearningRule(alpha=self.rates, lambda1=RULE_LAMBDA1, lambda2=RULE_LAMBDA2)
        return make_strategy("lqrl", self.robot_family, self.theta0, self.gain, rule=rule)

    def participant(self, condition: str, person: Person = DEFAULT_PERSON) -> Intermittent:
        return person.participant("plan" if condition == "lqrl_ideal" else "robot")

    def run(self, condition: str, hidden: float = 0.0, seed: int = 0,
            person: Person = DEFAULT_PERSON) -> Run:
        r = simulate(
            condition, self.strategy(condition), correct=self.correct_family,
            theta_star=self.theta_star(hidden), participant=self.participant(condition, person),
            duration=TRIAL, seed=seed,
        )
        r.extras["hidden_weight"] = float(hidden)
        r.extras["person"] = person.as_dict()
        return r
