"""Simulated participants: models of how a person pushes the robot.

Each returns the human torque u_h from what the person sees: the robot's state x, the robot's
desired state ξ(θ) and the correct state ξ(θ*).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np


class Participant(ABC):
    """A simulated person. ``reset(seed)`` starts a trial; ``torque`` is called every tick."""

    def reset(self, seed: int | None = None) -> None:  # noqa: B027 - stateless models need none
        """Start a new trial (seeded where the model is random)."""

    @abstractmethod
    def torque(self, t: float, x: np.ndarray, xi: np.ndarray, xi_star: np.ndarray) -> np.ndarray:
        """u_h at time t."""


class IdealParticipant(Participant):
    """The observation model (Eq. 5): u_h = k_p e_p + k_v e_v with e = ξ(θ*) − ξ(θ) (Eq. 4)."""

    def __init__(self, kp, kv=0.0):
        self.kp = np.asarray(kp, dtype=float)
        self.kv = np.asarray(kv, dtype=float)

    def torque(self, t, x, xi, xi_star):
        n = x.shape[0] // 2
        e = xi_star - xi
        return self.kp * e[:n] + self.kv * e[n:]


class ActualParticipant(Participant):
    """The human of Section 6.2: pushes by the actual error ξ(θ*) − x, not the trajectory error."""

    def __init__(self, kp, kv=0.0):
        self.kp = np.asarray(kp, dtype=float)
        self.kv = np.asarray(kv, dtype=float)

    def torque(self, t, x, xi, xi_star):
        n = x.shape[0] // 2
        e = xi_star - x
        return self.kp * e[:n] + self.kv * e[n:]


class Intermittent(Participant):
    """A person who corrects only when it matters: wraps a model, starts pushing once its torque
    exceeds ``start`` (N·m) and lets go once it falls below ``stop`` (hysteresis, stop < start).

    With it a simulated person makes distinct corrections that can be counted (Section 6.2-6.3).
    """

    def __init__(self, model: Participant, start: float, stop: float):
        if not 0 <= stop < start:
            raise ValueError("Intermittent: need 0 <= stop < start (N·m)")
        self.model, self.start, self.stop = model, float(start), float(stop)
        self.pushing = False

    def reset(self, seed: int | None = None) -> None:
        self.model.reset(seed)
        self.pushing = False

    def torque(self, t, x, xi, xi_star):
        u = self.model.torque(t, x, xi, xi_star)
        size = float(np.sqrt(np.dot(u, u)))
        self.pushing = size > (self.stop if self.pushing else self.start)
        return u if self.pushing else np.zeros_like(u)
