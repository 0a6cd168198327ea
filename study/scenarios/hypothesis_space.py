"""Section 6.3, wrong hypothesis space (Fig. 5): the kitchen task (``kitchen``) where the person
also wants the pot kept away from their body: θ* also weighs the distance-to-user feature, which
the robot's family lacks (its θ weighs the distance to the stove only), so LQR+L reads pushes
away from the body as evidence about the stove's weight. The hidden feature's true weight w_u
is swept; at each weight every condition of Section 6.2 runs with the default person."""

from __future__ import annotations

import numpy as np

from study.scenarios.common import Run
from study.scenarios.kitchen import CONDITIONS, W_STOVE, Kitchen

#: hidden weights (rad of peak bend) swept: 0, then doubling from 1/8 to 4 × the stove feature's
#: weight (the user feature bends the whole movement, so small weights already matter)
HIDDEN_WEIGHTS = tuple(float(v) for v in W_STOVE * np.array([0, 0.125, 0.25, 0.5, 1, 2, 4]))


def run(seed: int = 0, weights=HIDDEN_WEIGHTS, conditions=CONDITIONS,
        kitchen: Kitchen | None = None) -> list[dict[str, Run]]:
    """For each hidden weight, one run per condition; ``Run.extras["hidden_weight"]`` holds it."""
    kitchen = Kitchen() if kitchen is None else kitchen
    return [{c: kitchen.run(c, hidden=w, seed=seed) for c in conditions} for w in weights]
