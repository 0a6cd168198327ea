"""The controller tick, one piece of code for every robot and simulation (docs/design.md §3):
``controller`` (``Controller.tick``; ``Controller.python_tick``, the reference of record; and
``run_trial``), ``compiled_tick`` (the same tick as one compiled step, which the live loop
calls once a tick, and a whole unpaced trial in compiled code), ``estimator`` (u_h from
current sense), ``trial`` (the picklable ``TrialSpec``), ``motion`` (hold / go-to between
trials) and ``samples`` (the per-tick record).

May import: ``hardware.robots``, ``hardware.safety``, ``hardware._compiled``, ``person``,
``lqrl``.
"""
