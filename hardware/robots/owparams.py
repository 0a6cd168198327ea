"""The OpenWrist's numbers (docs/design.md §4, from mahilab/OpenWrist ``OwParameters.hpp``),
one place for the real robot and its twin. Joints 0 PS, 1 FE, 2 RU; SI units.
"""

from __future__ import annotations

import math

import numpy as np

from hardware.robots.robot import Limits

JOINTS = ("PS", "FE", "RU")

Q_MIN = np.radians([-86.1123, -63.2490, -42.0321])
Q_MAX = np.radians([86.1123, 68.2490, 30.9087])
QD_MAX = np.radians([400.0, 400.0, 400.0])

KT = np.array([0.0603, 0.0603, 0.0538])  # motor torque constant, N·m/A
I_CONT = np.array([3.17, 3.17, 1.74])  # continuous current, A
I_PEAK = np.array([4.0, 4.0, 4.0])  # peak current, A
ETA = np.array([0.4706 / 8.75, 0.4735 / 9.0, 0.2210 / 6.0])  # motor → joint (capstan) ratio
COUNTS_PER_REV = 500 * 4  # motor encoder counts per motor revolution (×4 quadrature)

FRICTION_KINETIC = np.array([0.1891, 0.0541, 0.1339])  # N·m
FRICTION_STATIC = np.array([0.2250, 0.0720, 0.1180])  # N·m
DAMPING = np.array([0.0252, 0.0019, 0.0029])  # N·m·s/rad
ROTOR_INERTIA = np.array([1.37e-5, 1.37e-5, 3.47e-6])  # kg·m², at the motor
LINK_MASS = np.array([1.7927, 0.8914, 0.1921])  # kg

#: joint torque per amp: joint torque = kt·i/η
TORQUE_PER_AMP = KT / ETA
TAU_PEAK = TORQUE_PER_AMP * I_PEAK  # ≈ [4.48, 4.58, 5.84] N·m
TAU_CONT = TORQUE_PER_AMP * I_CONT  # ≈ [3.55, 3.63, 2.54] N·m
#: joint angle per encoder count (rad)
RAD_PER_COUNT = 2.0 * math.pi / COUNTS_PER_REV * ETA
#: rotor inertia seen at the joint, Jm/η² (kg·m²)
REFLECTED_INERTIA = ROTOR_INERTIA / ETA**2

LIMITS = Limits(q_min=Q_MIN, q_max=Q_MAX, qd_max=QD_MAX, tau_max=TAU_PEAK)
