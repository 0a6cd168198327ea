"""The one place a robot is made by name: ``make_robot`` (serve's controller child and the
simulated studies both call it)."""

from __future__ import annotations

from lqrl.errors import InputError


def make_robot(kind: str, *, seed: int, dt: float, options: dict | None = None,
               plant: tuple | None = None):
    """A robot, ready to enable.

    Parameters
    ----------
    kind : str
        "twin" (``twin.OpenWristTwin``), "openwrist" (``openwrist.OpenWrist``, opened, and
        calibrated at its hard stops when ``options`` gives no offsets) or "linear"
        (``sim.LinearJoints``, the linearised plant of ``plant``).
    seed : int
        The twin's noise (its encoders and current sense); unused by the others.
    dt : float
        The control period, s (the OpenWrist's comes with ``options``).
    options : dict, optional
        Keyword arguments of the twin or the OpenWrist (e.g. the twin's ``sensor``, the
        OpenWrist's ``offsets`` from an earlier calibration).
    plant : tuple, optional
        ``(inertia, damping)`` of "linear", each of shape (n_joints,), kg·m² and N·m·s/rad.

    Returns
    -------
    hardware.robots.robot.Robot
    """
    options = options or {}
    if kind == "twin":
        from hardware.robots.twin import OpenWristTwin

        return OpenWristTwin(seed=seed, dt=dt, **options)
    if kind == "openwrist":
        from hardware.robots.openwrist import OpenWrist

        robot = OpenWrist(**options)
        robot.open()
        if not robot.calibrated:  # no offsets given: find them at the hard stops
            robot.calibrate()
        return robot
    if kind == "linear":
        from hardware.robots.sim import LinearJoints

        if plant is None:
            raise InputError("robot 'linear' needs its plant: (inertia, damping)")
        inertia, damping = plant
        return LinearJoints(inertia, damping, dt=dt, **options)
    raise InputError(f"unknown robot {kind!r}; choose 'twin' or 'openwrist'")
