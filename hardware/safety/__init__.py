"""The safety supervisor, below every strategy every tick: ``supervisor`` (``Supervisor``: the
soft limits, velocity and torque clamps, stall and e-stop, each trip's one-line cause) and
``checks`` (its per-tick checks as equations of record; their compiled twins are in
``hardware._compiled``).

May import: ``hardware.robots``, ``lqrl``.
"""
