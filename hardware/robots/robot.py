"""The one interface every robot implements: the real OpenWrist, its twin, the 2-DoF arm."""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np


class RobotState(enum.Enum):
    DISABLED = "disabled"
    ENABLED = "enabled"
    FAULT = "fault"


@dataclass(frozen=True)
class Limits:
    """Joint limits in SI units (rad, rad/s, N·m), one entry per joint."""

    q_min: np.ndarray
    q_max: np.ndarray
    qd_max: np.ndarray
    tau_max: np.ndarray


@dataclass
class Reading:
    """One read of the robot: time (s), q (rad), q̇ (rad/s) and the measured human torque (N·m).

    ``tau_h`` is the robot's own estimate of the human's torque (current sense on the OpenWrist,
    the applied torque on a simulation); None when the robot cannot measure it. ``x`` is the
    state [q; q̇] the controller works on.
    """

    t: float
    q: np.ndarray
    qd: np.ndarray
    tau_h: np.ndarray | None = None
    _x: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)

    @classmethod
    def of_state(cls, t: float, x: np.ndarray, tau_h: np.ndarray | None = None) -> Reading:
        """A reading of the state x = [q; q̇] (q and q̇ are views of it): for a robot that
        measures the whole state into one array, so that ``x`` costs nothing."""
        n = x.shape[0] // 2
        r = cls(t, x[:n], x[n:], tau_h)
        r._x = x
        return r

    @property
    def x(self) -> np.ndarray:
        """[q; q̇] (a robot that reads q and q̇ separately pays one concatenation here)."""
        if self._x is None:
            self._x = np.concatenate((self.q, self.qd))
        return self._x


class Robot(ABC):
    """enable/disable, read, write joint torques, limits, a clear state."""

    n_joints: int
    limits: Limits
    state: RobotState = RobotState.DISABLED
    #: what the safety supervisor does on a fault: "damp" (zero torque plus damping, for
    #: simulations) or "disable" (amplifiers off, for real robots)
    safe_action: str = "damp"
    #: why the robot is in its FAULT state, in one line, when it can say (the OpenWrist's
    #: amplifier fault lines, its watchdog); None: it does not say
    fault: str | None = None
    #: the longest gap between two control ticks (s) before the supervisor calls the loop
    #: stalled and trips: 10 ms protects a physical robot (docs/design.md §3, the project's limit)
    stall_limit: float = 0.010

    @abstractmethod
    def enable(self) -> None:
        """Power the actuators (after a fault only once the cause is cleared)."""

    @abstractmethod
    def disable(self) -> None:
        """Zero torque, actuators off. Must be safe to call at any time, more than once."""

    @abstractmethod
    def read(self) -> Reading:
        """The current reading."""

    @abstractmethod
    def write(self, tau: np.ndarray) -> None:
        """Command joint torques (N·m): the controller's u_r plus ``gravity(q)``."""

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """The torque (N·m) that holds the robot still against gravity at q.

        The controller adds it to every command. Zero for gravity-compensated simulations.
        """
        return np.zeros(self.n_joints)

    def advance(self, dt: float) -> None:  # noqa: B027 - real robots move by themselves
        """Simulations integrate their dynamics over dt with the torques last written (and any
        external torque); a real robot ignores it: its world advances by itself."""

    def make_estimator(self):
        """The estimator that turns this robot's raw ``Reading.tau_h`` into u_h, or None when
        tau_h already is the human torque (the controller uses it unless given another)."""
        return None

    def close(self) -> None:
        """Release the robot; always leaves it disabled."""
        self.disable()
