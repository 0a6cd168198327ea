"""What one trial is, as the controller needs it: a picklable spec and the strategy it builds.

The study turns its protocol into a ``TrialSpec``; the controller (in-process or in its own
process) turns the spec into live objects with ``build_strategy`` and ``build_family``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lqrl.errors import InputError
from lqrl.learning import LearningRule, TimingRule
from lqrl.strategies import Strategy, make_strategy
from lqrl.trajectories import Trajectory, WristFamily

FAMILIES: dict[str, type[Trajectory]] = {"wrist": WristFamily}


@dataclass(frozen=True)
class TrialSpec:
    """One trial: strategy, trajectory family, θ0 → θ*, gains (Eq. 12), timing.

    strategy_options are the strategy's keyword options; for "lqrl" the keys of
    ``LearningRule`` (alpha, lambda1, lambda2, sparse, lower, upper) and ``timing`` (a dict
    of ``TimingRule`` fields, or absent to learn the rate by Eq. 9).
    """

    strategy: str
    theta0: tuple[float, ...]
    theta_star: tuple[float, ...]
    gain: tuple[tuple[float, ...], ...]
    family: str = "wrist"
    strategy_options: dict = field(default_factory=dict)
    duration: float = 35.0
    ramp: float = 5.0
    interaction_threshold: float = 0.01
    dt: float = 1e-3
    label: str = ""


def build_family(spec: TrialSpec) -> Trajectory:
    try:
        return FAMILIES[spec.family]()
    except KeyError:
        raise InputError(
            f"unknown trajectory family {spec.family!r}; choose one of: {', '.join(FAMILIES)}"
        ) from None


def build_strategy(spec: TrialSpec) -> Strategy:
    """The live strategy for a spec (a fresh object: strategies hold per-trial state)."""
    family = build_family(spec)
    options = dict(spec.strategy_options)
    if spec.strategy == "lqrl":
        timing = options.pop("timing", None)
        rule_args = {
            k: (np.asarray(v, dtype=float) if k in ("alpha", "lower", "upper") else v)
            for k, v in options.items()
        }
        rule = LearningRule(**rule_args, timing=TimingRule(**timing) if timing else None)
        return make_strategy("lqrl", family, spec.theta0, np.asarray(spec.gain), rule=rule)
    if spec.strategy == "deform":
        options.setdefault("dt", spec.dt)
    return make_strategy(spec.strategy, family, spec.theta0, np.asarray(spec.gain), **options)
