"""The 2-DoF arm of the paper's simulations (Section 6): a planar two-link arm, a ``Robot``.

Model (chosen here; the paper gives none). Two uniform rods on revolute joints, joint 2 measured
relative to link 1, each joint driven through a geared motor:

| | link 1 | link 2 |
| --- | --- | --- |
| length (m) | 0.45 | 0.40 |
| mass (kg) | 1.6 | 1.0 |
| reflected rotor inertia (kg·m²) | 0.010 | 0.010 |
| viscous joint damping (N·m·s/rad) | 0.05 | 0.05 |
| torque limit (N·m) | 30 | 30 |
| joint range (rad) | ±π | ±2.8 |
| velocity limit (rad/s) | 6 | 6 |

The safety supervisor (attached to every run) works on these limits, chosen with the model: a
shoulder that turns half a revolution either way, an elbow that folds to about ±160° before
link 2 would meet link 1, 6 rad/s (about 340°/s, the order of a collaborative arm's joint speed
limits and above every Section 6 run: the fastest, Replan's best case, moves at 2.6 rad/s) and
30 N·m (the motors' limit above; Section 6's LQR asks at most ~2 N·m outside Replan's jumps).

    M(q) q̈ + C(q, q̇) q̇ + b q̇ + G(q) = τ_r + τ_h                      (Eq. 1 with gravity)

with the textbook M, C for two rods (centre of mass at mid-link, I = m l²/12). By default the arm
moves in the horizontal plane (``g = 0``), like a robot reaching over a kitchen counter seen from
above: gravity acts along the joint axes, so G = 0 and the arm is gravity compensated by
construction, Eq. 1 exactly. With ``g = 9.81`` it hangs in the vertical plane (q1 from the
horizontal) and ``gravity(q)`` reports G(q) for the controller to compensate. Integration: one
classical Runge-Kutta step per ``advance`` with the torques held (zero-order hold).
"""

from __future__ import annotations

import math

import numpy as np

from hardware.robots.robot import Limits, RobotState
from hardware.robots.sim import SimulatedRobot
from lqrl.errors import InputError


class ArmDiverged(RuntimeError):
    """The simulation blew up (speeds beyond 1000 rad/s or non-finite values)."""


class PlanarArm(SimulatedRobot):
    """The two-link arm; ``fk``/``jacobian`` give the end effector in the arm's plane (m)."""

    def __init__(
        self,
        dt: float = 1e-3,
        lengths=(0.45, 0.40),
        masses=(1.6, 1.0),
        rotor=(0.010, 0.010),
        damping=(0.05, 0.05),
        g: float = 0.0,
        tau_max: float = 30.0,
    ):
        self.l1, self.l2 = (float(v) for v in lengths)
        self.m1, self.m2 = (float(v) for v in masses)
        if min(self.l1, self.l2, self.m1, self.m2) <= 0:
            raise InputError("PlanarArm: link lengths and masses must be > 0")
        self.jm1, self.jm2 = (float(v) for v in rotor)
        self.b1, self.b2 = (float(v) for v in damping)
        self.g = float(g)
        limits = Limits(
            q_min=np.array([-math.pi, -2.8]), q_max=np.array([math.pi, 2.8]),
            qd_max=np.array([6.0, 6.0]), tau_max=np.array([tau_max, tau_max]),
        )
        super().__init__(2, limits, dt)
        lc2 = self.l2 / 2
        # constant parts of M: M11 = a + 2 c cos q2, M12 = d + c cos q2, M22 = d + jm2
        i1, i2 = self.m1 * self.l1**2 / 12, self.m2 * self.l2**2 / 12
        self._a = i1 + i2 + self.m1 * (self.l1 / 2) ** 2 + self.m2 * (self.l1**2 + lc2**2)
        self._a += self.jm1
        self._c = self.m2 * self.l1 * lc2
        self._d = i2 + self.m2 * lc2**2
        self._g1 = (self.m1 * self.l1 / 2 + self.m2 * self.l1) * self.g
        self._g2 = self.m2 * lc2 * self.g

    # -- model -----------------------------------------------------------------------------
    def mass_matrix(self, q) -> np.ndarray:
        c2 = math.cos(q[1])
        m12 = self._d + self._c * c2
        return np.array([[self._a + 2 * self._c * c2, m12], [m12, self._d + self.jm2]])

    def gravity(self, q) -> np.ndarray:
        if self.g == 0.0:
            return np.zeros(2)
        c12 = math.cos(q[0] + q[1])
        return np.array([self._g1 * math.cos(q[0]) + self._g2 * c12, self._g2 * c12])

    def linearized(self, q) -> tuple[np.ndarray, np.ndarray]:
        """A, B of Eq. 1 linearised at rest at q (gravity compensated): ẋ = A x + B u."""
        Minv = np.linalg.inv(self.mass_matrix(q))
        A = np.zeros((4, 4))
        A[:2, 2:] = np.eye(2)
        A[2:, 2:] = -Minv @ np.diag([self.b1, self.b2])
        B = np.zeros((4, 2))
        B[2:] = Minv
        return A, B

    def fk(self, q) -> np.ndarray:
        """End-effector position (m) for joint angles q (rad); works on (..., 2) arrays."""
        q = np.asarray(q, dtype=float)
        q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
        x = self.l1 * np.cos(q1) + self.l2 * np.cos(q12)
        y = self.l1 * np.sin(q1) + self.l2 * np.sin(q12)
        return np.stack([x, y], axis=-1)

    def ik(self, p, elbow: int = 1) -> np.ndarray:
        """Joint angles (rad) that put the end effector at p (m); ``elbow`` ±1 picks the branch."""
        x, y = float(p[0]), float(p[1])
        c2 = (x * x + y * y - self.l1**2 - self.l2**2) / (2 * self.l1 * self.l2)
        if not -1.0 <= c2 <= 1.0:
            raise InputError(f"PlanarArm: point ({x:.3f}, {y:.3f}) m is out of reach")
        q2 = elbow * math.acos(c2)
        q1 = math.atan2(y, x) - math.atan2(self.l2 * math.sin(q2), self.l1 + self.l2 * math.cos(q2))
        return np.array([q1, q2])

    def jacobian(self, q) -> np.ndarray:
        """∂fk/∂q at q, 2 × 2."""
        s1, c1 = math.sin(q[0]), math.cos(q[0])
        s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
        return np.array(
            [[-self.l1 * s1 - self.l2 * s12, -self.l2 * s12],
             [self.l1 * c1 + self.l2 * c12, self.l2 * c12]]
        )

    def _accel(self, q1, q2, v1, v2, t1, t2):
        c2, s2 = math.cos(q2), math.sin(q2)
        m11 = self._a + 2 * self._c * c2
        m12 = self._d + self._c * c2
        m22 = self._d + self.jm2
        h = self._c * s2
        r1 = t1 + h * v2 * (2 * v1 + v2) - self.b1 * v1
        r2 = t2 - h * v1 * v1 - self.b2 * v2
        if self.g != 0.0:
            c12 = math.cos(q1 + q2)
            r1 -= self._g1 * math.cos(q1) + self._g2 * c12
            r2 -= self._g2 * c12
        det = m11 * m22 - m12 * m12
        return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det

    def _integrate(self, dt, tau):
        t1, t2 = float(tau[0]), float(tau[1])
        q1, q2 = float(self.q[0]), float(self.q[1])
        v1, v2 = float(self.qd[0]), float(self.qd[1])
        if not math.isfinite(t1 + t2 + q1 + q2 + v1 + v2) or abs(v1) + abs(v2) > 1e3:
            self.state = RobotState.FAULT
            raise ArmDiverged(
                f"the simulated arm diverged at t = {self.t:.3f} s (q = {self.q}, q̇ = {self.qd},"
                f" τ = {tau}): the controller or the simulated person is unstable"
            )
        f = self._accel
        a1, a2 = f(q1, q2, v1, v2, t1, t2)
        h = dt / 2
        b1, b2 = f(q1 + h * v1, q2 + h * v2, v1 + h * a1, v2 + h * a2, t1, t2)
        w1, w2 = v1 + h * a1, v2 + h * a2
        c1, c2 = f(q1 + h * w1, q2 + h * w2, v1 + h * b1, v2 + h * b2, t1, t2)
        u1, u2 = v1 + h * b1, v2 + h * b2
        z1, z2 = v1 + dt * c1, v2 + dt * c2
        d1, d2 = f(q1 + dt * u1, q2 + dt * u2, z1, z2, t1, t2)
        s = dt / 6
        self.q[0] = q1 + s * (v1 + 2 * w1 + 2 * u1 + z1)
        self.q[1] = q2 + s * (v2 + 2 * w2 + 2 * u2 + z2)
        self.qd[0] = v1 + s * (a1 + 2 * b1 + 2 * c1 + d1)
        self.qd[1] = v2 + s * (a2 + 2 * b2 + 2 * c2 + d2)

    def energy(self) -> float:
        """Kinetic plus potential energy (J): conserved without damping and torques (a check)."""
        T = 0.5 * self.qd @ self.mass_matrix(self.q) @ self.qd
        if self.g == 0.0:
            return float(T)
        lc1, lc2 = self.l1 / 2, self.l2 / 2
        y1 = lc1 * math.sin(self.q[0])
        y2 = self.l1 * math.sin(self.q[0]) + lc2 * math.sin(self.q[0] + self.q[1])
        return float(T + self.g * (self.m1 * y1 + self.m2 * y2))
