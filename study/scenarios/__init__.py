"""The paper's Section 6 simulations on the 2-DoF arm: best case (6.1), wrong observation model
(6.2), wrong hypothesis space (6.3). Each ``run`` returns ``common.Run`` records."""
