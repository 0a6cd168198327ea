"""Section 6.2, wrong observation model (Fig. 4): the kitchen task (``kitchen``), where the person
pushes the pot away from the stove. Share with the person guiding by the robot's state, LQR+L
with the ideal person (the observation model, pushing by ξ(θ*) − ξ(θ)) and with the actual one
(ξ(θ*) − x), all with the same person (``kitchen.Person``). The paper fixes none of the
person's numbers, so ``sensitivity`` runs every condition for each of ``kitchen.PEOPLE``."""

from __future__ import annotations

from study.scenarios.common import Run
from study.scenarios.kitchen import CONDITIONS, DEFAULT_PERSON, PEOPLE, Kitchen, Person


def run(seed: int = 0, conditions=CONDITIONS, kitchen: Kitchen | None = None,
        person: Person = DEFAULT_PERSON) -> dict[str, Run]:
    """One run per condition ("share", "lqrl_ideal", "lqrl_actual"), hidden weight 0."""
    kitchen = Kitchen() if kitchen is None else kitchen
    return {c: kitchen.run(c, hidden=0.0, seed=seed, person=person) for c in conditions}


def sensitivity(seed: int = 0, people=PEOPLE, conditions=CONDITIONS,
                kitchen: Kitchen | None = None) -> list[tuple[Person, dict[str, Run]]]:
    """``run`` for each person of ``people``, in order."""
    kitchen = Kitchen() if kitchen is None else kitchen
    return [(p, run(seed, conditions, kitchen, p)) for p in people]
