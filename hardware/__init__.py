"""Robots and the real-time loop, in rooms by job:

- ``hardware.robots``: the Robot interface, the OpenWrist on a Quanser Q8-USB, its simulated
  twin (and its rigid-body model, a lab's TOML), the 2-DoF arm of Section 6;
- ``hardware.control``: THE controller tick (and its compiled form), the u_h estimator, the
  trial spec, hold/go-to motions, the per-tick sample record;
- ``hardware.realtime``: the 1 kHz loop in its own process (parent, child, status, ring);
- ``hardware.safety``: the supervisor below every strategy, and its checks;
- ``hardware._compiled``: the numba kernels of the robots, the checks and the estimator, each
  registered against its equation of record.

May import: ``person`` and ``lqrl`` (docs/design.md §2).
"""
