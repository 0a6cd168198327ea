"""Robots and the real-time loop: the Robot interface, the OpenWrist on a Quanser Q8-USB, the
simulated twin and the 2-DoF arm of Section 6, simulated participants, the 1 kHz controller and
the safety supervisor.

- ``robot``: the Robot interface (enable/disable, read, write, gravity, advance, state).
- ``controller``: THE tick (``Controller``, ``run_trial``) for every robot and simulation.
- ``sim`` (simulation base, ``LinearJoints``), ``twin`` (``OpenWristTwin``), ``arm``.
- ``wrist_model``: the OpenWrist's rigid-body model (``WristModel``, a lab's TOML) and its
  equations; ``_compiled``: every numba kernel, registered against its equation of record;
  ``layout``: the named layouts of the kernels' flat arrays.
- ``openwrist``: the real robot through ``quanser.hardware``; ``owparams``: its numbers.
- ``estimator``: the human-torque estimate from current sense (the authors' program).
- ``participants``: ideal, actual, realistic and virtual-spring simulated people.
- ``safety``: the ``Supervisor`` below every strategy; ``safety_checks``: its per-tick checks.
- ``realtime`` (``ControllerProcess``, the parent's side), ``loop`` (the child's 1 kHz loop),
  ``loop_status`` (the status block they share) and ``ring``: the loop in its own process;
  ``motion``: hold / go-to between trials.
- ``samples``: the per-tick record; ``trial``: the picklable ``TrialSpec``.
"""
