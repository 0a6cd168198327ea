"""What every simulated robot shares, and the simplest one: decoupled gravity-compensated joints.

A simulated robot keeps its state, takes the controller's torque with ``write`` and a (simulated)
person's torque with ``apply_external_torque``, and moves only when ``advance(dt)`` integrates
its dynamics. Its reading reports, as ``tau_h``, the external torque that acted over the last
step: what a torque sensor sampled at the tick would measure (one tick behind the push).
"""

from __future__ import annotations

import numpy as np

from hardware.robots.robot import Limits, Reading, Robot, RobotState
from lqrl.errors import InputError
from lqrl.lqr import discretize, joint_space_model

_ENABLED = RobotState.ENABLED  # every tick compares with it (a module name is 10x faster)


class SimulatedRobot(Robot):
    """Base of the simulations: state, enable/disable, torque command, external torque, reading.

    Subclasses implement ``_integrate(dt, tau)`` for the total joint torque ``tau`` (motor plus
    external) and may override ``gravity``. ``write`` while disabled or in fault commands zero.
    """

    def __init__(self, n_joints: int, limits: Limits, dt: float = 1e-3):
        if not dt > 0:
            raise InputError(f"simulation step dt must be > 0 s, got {dt}")
        self.n_joints = n_joints
        self.limits = limits
        self.dt = float(dt)
        self.t = 0.0
        self.q = np.zeros(n_joints)
        self.qd = np.zeros(n_joints)
        self.tau_cmd = np.zeros(n_joints)
        self.tau_ext = np.zeros(n_joints)
        self._tau_sensed = np.zeros(n_joints)
        self.state = RobotState.DISABLED
        #: fault injection for tests: a function Reading -> Reading applied to every read
        self.reading_fault = None

    # -- the Robot interface ---------------------------------------------------------------
    def enable(self) -> None:
        self.state = RobotState.ENABLED

    def disable(self) -> None:
        self.tau_cmd[:] = 0.0
        if self.state is not RobotState.FAULT:
            self.state = RobotState.DISABLED

    def read(self) -> Reading:
        r = Reading(self.t, self.q.copy(), self.qd.copy(), self._tau_sensed.copy())
        return r if self.reading_fault is None else self.reading_fault(r)

    def write(self, tau) -> None:
        if self.state is _ENABLED:
            self.tau_cmd[:] = tau
        else:
            self.tau_cmd[:] = 0.0

    def advance(self, dt: float | None = None) -> None:
        dt = self.dt if dt is None else float(dt)
        self._integrate(dt, self.tau_cmd + self.tau_ext)
        self._tau_sensed[:] = self.tau_ext
        self.t += dt

    # -- simulation only -------------------------------------------------------------------
    def apply_external_torque(self, tau) -> None:
        """The torque a (simulated) person applies at the handle, held until changed (N·m)."""
        self.tau_ext[:] = tau

    def set_state(self, q, qd=None) -> None:
        """Place the robot at q (rad) with velocity qd (rad/s, default 0)."""
        self.q[:] = q
        self.qd[:] = 0.0 if qd is None else qd

    def _integrate(self, dt: float, tau: np.ndarray) -> None:
        """Move the state on by dt under the total joint torque tau (what ``advance`` calls)."""
        raise NotImplementedError(f"{type(self).__name__} implements neither _integrate nor "
                                  "its own advance")


class LinearJoints(SimulatedRobot):
    """Decoupled, gravity-compensated joints: M q̈ = τ − b q̇ (Eq. 1 with a diagonal model).

    Integrated exactly (zero-order hold over each step), so any dt gives the true trajectory of
    a piecewise-constant torque. The minimal robot for tests and quick simulations.
    """

    def __init__(self, inertia, damping=0.0, dt: float = 1e-3, limits: Limits | None = None):
        inertia = np.atleast_1d(np.asarray(inertia, dtype=float))
        if np.any(inertia <= 0):
            raise InputError("LinearJoints: every inertia must be > 0 kg·m²")
        n = inertia.shape[0]
        if limits is None:
            big = np.full(n, np.inf)
            limits = Limits(-big, big.copy(), big.copy(), big.copy())
        super().__init__(n, limits, dt)
        self.inertia = inertia
        self.damping = np.broadcast_to(np.asarray(damping, dtype=float), (n,)).copy()
        self._A, self._B = joint_space_model(inertia, self.damping)
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def _integrate(self, dt, tau):
        Ad_Bd = self._cache.get(dt)
        if Ad_Bd is None:
            Ad_Bd = self._cache[dt] = discretize(self._A, self._B, dt)
            if len(self._cache) > 64:  # measured dts in a real-time loop all differ
                self._cache.pop(next(iter(self._cache)))
        Ad, Bd = Ad_Bd
        n = self.n_joints
        x = Ad @ np.concatenate((self.q, self.qd)) + Bd @ tau
        self.q[:] = x[:n]
        self.qd[:] = x[n:]
