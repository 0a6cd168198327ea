"""The method of Losey & O'Malley (ACM THRI 2019): LQR control extended with learning (LQR+L).

Pure math: trajectory families with their Jacobians, the learning rule (Eq. 9-11), LQR gains
(Eq. 12) and the interaction strategies. No threads, no I/O, no clocks.

The equations, each a plain NumPy function (their numba kernels are in ``lqrl._compiled``):
Eq. 9, the learning rule: ``lqrl.learning.eq9`` (with ``keep_largest`` and ``timing_rule``);
Eq. 12, the control law: ``lqrl.lqr.eq12`` (the gains: ``lqrl.lqr.lqr``); one LQR+L tick, Eq. 9
then Eq. 12: ``lqrl.strategies.lqr_learning.lqrl_tick``; the families' ξ and ∂ξ/∂θ:
``lqrl.trajectories`` (``wrist_state``, ``wrist_jacobian``, ``stirring_basis`` for Eq. 13),
``lqrl.dmp`` (Eq. 11); Share's and Deform's ticks: ``share_tick``, ``deform_tick`` in
``lqrl.strategies``. The cost they are judged by, Eq. 2, is ``analysis.cost.total_cost``.
"""
