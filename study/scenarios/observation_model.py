"""Section 6.2, wrong observation model (Fig. 4): the kitchen task (``kitchen``), where the person
pushes the pot away from the stove. Share with the person guiding by the robot's state, LQR+L
with the ideal person (the observation model) and with the actual one (ξ(θ*) − x)."""

from __future__ import annotations

from study.scenarios.common import Run
from study.scenarios.kitchen import CONDITIONS, Kitchen


def run(seed: int = 0, conditions=CONDITIONS, kitchen: Kitchen | None = None) -> dict[str, Run]:
    """One run per condition ("share", "lqrl_ideal", "lqrl_actual"), hidden weight 0."""
    kitchen = Kitchen() if kitchen is None else kitchen
    return {c: kitchen.run(c, hidden=0.0, seed=seed) for c in conditions}
