"""The simulated OpenWrist: its 3-DoF rigid-body dynamics with the robot's numbers.

    (M(q) + Jm/η²) q̈ + c(q, q̇) = τ_m + τ_ext + τ_g(q) − b q̇ − F_k tanh(10 q̇) + τ_stop(q, q̇)

- M(q): the three links as rigid bodies rotating about the wrist centre, where the PS (x), FE
  (z after PS) and RU (y after FE) axes meet. Link masses are the OpenWrist's; the centres of
  mass (on the joint axes) and the inertias are assumptions chosen so that the joint inertias
  fall in the DESIGN's ranges (PS 0.005-0.011, FE 0.0014-0.0046, RU 0.0002-0.0005 kg·m²). Plus
  the rotor inertia reflected through the capstans, Jm/η² (≈ 0.0048, 0.0051, 0.0023 kg·m²).
- c(q, q̇): Coriolis and centrifugal torques, from the closed-form partials of M.
- τ_g(q): gravity (−z in the world, the forearm axis horizontal). ``gravity(q)`` = −τ_g(q) is
  the compensation the controller adds.
- viscous b and Coulomb F_k·tanh(10 q̇) friction (the DESIGN's values; ``friction_scale=0.5``
  gives the authors' simulator).
- hard stops at the joint limits: a spring-damper (``hard_stop`` = (N·m/rad, N·m·s/rad)).
- motors: joint torque = kt·i/η with the current saturated at the peak current and an i²t
  limit (2 s time constant) that falls back to the continuous rating once the budget is used.
- reading: encoder quantisation (2000 counts per motor revolution → 1.7e-4 rad at PS) and a
  hardware velocity quantised to one count per second.

Integration: ``substeps`` steps per control period (default 1) of a semi-implicit scheme: the
velocity step takes the stiff velocity terms (damping, the tanh friction's slope, the hard
stop) implicitly by one linearisation, the position step the trapezoid of old and new velocity.
M, c and τ_g are evaluated once per period. The period's step (``_advance``), the encoder
reading and the gravity compensation are compiled with numba (the same IEEE operations as the
Python they are written in: a trial's samples are bit for bit those of the interpreted code, and
a step takes a few µs instead of ~30). Against a tight-tolerance ODE solution of the same
model the error is ~0.7 mrad after 2 s of tracking at 1 kHz (~0.2 mrad with 2 substeps, about
one encoder count).

``sensor`` chooses what the reading reports as tau_h: "ideal" (the external torque that acted,
as a perfect force sensor would) or "current" (the OpenWrist's own signal: the motors' torque
from current sense, kt·i/η with seeded noise, minus the gravity compensation — estimated into
u_h by ``hardware.estimator.HumanTorqueEstimator`` as on the real robot).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hardware import owparams as ow
from hardware.robot import Reading
from hardware.sim import SimulatedRobot
from lqrl.errors import InputError

GRAVITY = 9.81

# links: mass (kg), centre of mass in the link frame (m), principal inertia about it (kg·m²)
_LINKS = (
    (ow.LINK_MASS[0], (0.0, 0.0, -0.05), (1.0e-3, 2.0e-3, 2.0e-3)),  # PS: motor below the axis
    (ow.LINK_MASS[1], (0.0, 0.03, 0.0), (1.5e-3, 1.0e-3, 1.2e-3)),  # FE
    (ow.LINK_MASS[2], (0.045, 0.0, 0.0), (2.0e-5, 5.0e-5, 5.0e-5)),  # RU: the handle
)


def _about_centre(m, p, ic):
    """Inertia about the wrist centre (parallel axis) as (xx, yy, zz, xy, xz, yz)."""
    x, y, z = p
    return (ic[0] + m * (y * y + z * z), ic[1] + m * (x * x + z * z), ic[2] + m * (x * x + y * y),
            -m * x * y, -m * x * z, -m * y * z)


_I = tuple(_about_centre(*link) for link in _LINKS)
# the closed forms below need each link's inertia about the wrist centre to be diagonal in its
# frame (centre of mass on a joint axis, principal axes along the axes)
assert all(abs(v) < 1e-15 for inertia in _I for v in inertia[3:]), "link inertias: diagonal"
(_A1, _, _), (_A2, _B2, _C2), (_A3, _B3, _C3) = (inertia[:3] for inertia in _I)
_JR = tuple(float(v) for v in ow.REFLECTED_INERTIA)
_M11_0 = _A1 + _JR[0]
_M22_0 = _C2 + _JR[1]
_M33 = _B3 + _JR[2]
_MP = tuple(tuple(float(m) * c for c in p) for m, p, _ in _LINKS)  # m·p per link


def mass_matrix(q2: float, q3: float):
    """M(q) with the reflected rotor inertia, as (m11, m22, m33, m12, m13, m23).

    Each link's inertia projected on the joint axes that move it, in that link's frame: link 2
    sees the PS axis as (c2, −s2, 0) and FE as z; link 3 sees PS as (c3 c2, −s2, s3 c2), FE as
    (−s3, 0, c3) and RU as y. M does not depend on q1 (PS turns the whole chain about itself).
    """
    c2, s2, c3, s3 = math.cos(q2), math.sin(q2), math.cos(q3), math.sin(q3)
    c22, s22, c33, s33 = c2 * c2, s2 * s2, c3 * c3, s3 * s3
    m11 = _M11_0 + (_A2 + _A3 * c33 + _C3 * s33) * c22 + (_B2 + _B3) * s22
    m22 = _M22_0 + _A3 * s33 + _C3 * c33
    m12 = (_C3 - _A3) * s3 * c3 * c2
    m13 = -_B3 * s2
    return m11, m22, _M33, m12, m13, 0.0


def coriolis(q2: float, q3: float, v1: float, v2: float, v3: float):
    """c(q, q̇) = Ṁ q̇ − ½ [q̇ᵀ (∂M/∂q_i) q̇]_i with the partials of ``mass_matrix`` in closed
    form (∂M/∂q1 = 0; m33 and m23 are constant)."""
    c2, s2, c3, s3 = math.cos(q2), math.sin(q2), math.cos(q3), math.sin(q3)
    d3 = _C3 - _A3
    # ∂M/∂q2: entries 11, 12, 13
    p11 = 2.0 * s2 * c2 * (_B2 + _B3 - _A2 - _A3 * c3 * c3 - _C3 * s3 * s3)
    p12 = -d3 * s3 * c3 * s2
    p13 = -_B3 * c2
    # ∂M/∂q3: entries 11, 22, 12
    r11 = 2.0 * c2 * c2 * s3 * c3 * d3
    r22 = -2.0 * s3 * c3 * d3
    r12 = d3 * (c3 * c3 - s3 * s3) * c2
    # Ṁ = v2 ∂M/∂q2 + v3 ∂M/∂q3
    n11 = v2 * p11 + v3 * r11
    n12 = v2 * p12 + v3 * r12
    n13 = v2 * p13
    mdv1 = n11 * v1 + n12 * v2 + n13 * v3
    mdv2 = n12 * v1 + v3 * r22 * v2
    mdv3 = n13 * v1
    e2 = p11 * v1 * v1 + 2.0 * (p12 * v1 * v2 + p13 * v1 * v3)
    e3 = r11 * v1 * v1 + r22 * v2 * v2 + 2.0 * r12 * v1 * v2
    return mdv1, mdv2 - 0.5 * e2, mdv3 - 0.5 * e3


@njit("UniTuple(float64, 3)(float64, float64, float64)", cache=True, boundscheck=True)
def gravity_torque(q1: float, q2: float, q3: float):
    """τ_g(q), the generalised gravity force on each joint (N·m), as a tuple.

    Q_j = a_j · Σ_{k≥j} (m_k p_k) × g_k, with gravity g_k and the axes a_j in link k's frame.
    """
    c1, s1 = math.cos(q1), math.sin(q1)
    c2, s2 = math.cos(q2), math.sin(q2)
    c3, s3 = math.cos(q3), math.sin(q3)
    g1y, g1z = -GRAVITY * s1, -GRAVITY * c1  # g1x = 0
    g2x, g2y, g2z = s2 * g1y, c2 * g1y, g1z
    g3x, g3y, g3z = c3 * g2x - s3 * g2z, g2y, s3 * g2x + c3 * g2z
    (_, ay, az), (bx, by, bz), (cx, cy, cz) = _MP
    n1x = ay * g1z - az * g1y
    n2x, n2y, n2z = by * g2z - bz * g2y, bz * g2x - bx * g2z, bx * g2y - by * g2x
    n3x, n3y, n3z = cy * g3z - cz * g3y, cz * g3x - cx * g3z, cx * g3y - cy * g3x
    t3 = n3y
    t2 = n2z - s3 * n3x + c3 * n3z
    t1 = n1x + c2 * n2x - s2 * n2y + c3 * c2 * n3x - s2 * n3y + s3 * c2 * n3z
    return t1, t2, t3


def potential_energy(q1: float, q2: float, q3: float) -> float:
    """Gravity's potential V(q) = −Σ_k (m_k p_k)·g_k (J); τ_g = −∂V/∂q."""
    c1, s1 = math.cos(q1), math.sin(q1)
    c2, s2 = math.cos(q2), math.sin(q2)
    c3, s3 = math.cos(q3), math.sin(q3)
    g1 = (0.0, -GRAVITY * s1, -GRAVITY * c1)
    g2 = (s2 * g1[1], c2 * g1[1], g1[2])
    g3 = (c3 * g2[0] - s3 * g2[2], g2[1], s3 * g2[0] + c3 * g2[2])
    return -sum(mp[i] * gk[i] for mp, gk in zip(_MP, (g1, g2, g3), strict=True) for i in range(3))


def _solve3(m, b0, b1, b2):
    """Solve the symmetric 3×3 system M x = b (M as (m11, m22, m33, m12, m13, m23))."""
    a, e, i, b, c, f = m  # [[a b c], [b e f], [c f i]]
    A, B, C = e * i - f * f, c * f - b * i, b * f - c * e
    E, F, Ii = a * i - c * c, b * c - a * f, a * e - b * b
    det = a * A + b * B + c * C
    return ((A * b0 + B * b1 + C * b2) / det, (B * b0 + E * b1 + F * b2) / det,
            (C * b0 + F * b1 + Ii * b2) / det)


# the closed forms of ``dynamics`` also use where the centres of mass sit: PS's on its z axis,
# FE's on its y axis, RU's on its x axis (the other products of m·p are zero)
assert _MP[0][:2] == (0.0, 0.0) and _MP[1][0] == _MP[1][2] == 0.0 and _MP[2][1:] == (0.0, 0.0)
_AZ, _BY, _CX = _MP[0][2], _MP[1][1], _MP[2][0]
_D3 = _C3 - _A3
_P11 = _B2 + _B3 - _A2
_M11_2 = _B2 + _B3


@njit("Tuple((UniTuple(float64, 6), UniTuple(float64, 3)))"
      "(float64, float64, float64, float64, float64, float64)", cache=True,
      boundscheck=True)
def dynamics(q0: float, q1: float, q2: float, v0: float, v1: float, v2: float):
    """M(q) and the bias τ_g(q) − c(q, q̇) in one pass, the trigonometry shared and the zero
    terms dropped: the same numbers as ``mass_matrix``, ``gravity_torque`` and ``coriolis``
    (the tests check it), for the integrator's hot path."""
    s1, c1 = math.sin(q0), math.cos(q0)
    c2, s2, c3, s3 = math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2)
    c22, c33, s33, sc3, s2c2 = c2 * c2, c3 * c3, s3 * s3, s3 * c3, s2 * c2
    w = _A3 * c33 + _C3 * s33
    m11 = _M11_0 + (_A2 + w) * c22 + _M11_2 * (1.0 - c22)
    m22 = _M22_0 + _A3 * s33 + _C3 * c33
    m12 = _D3 * sc3 * c2
    m13 = -_B3 * s2
    # Coriolis / centrifugal: ∂M/∂q2 (p··) and ∂M/∂q3 (r··), see ``coriolis``
    p11 = 2.0 * s2c2 * (_P11 - w)
    p12 = -_D3 * sc3 * s2
    p13 = -_B3 * c2
    r11 = 2.0 * c22 * sc3 * _D3
    r22 = -2.0 * sc3 * _D3
    r12 = _D3 * (c33 - s33) * c2
    n12 = v1 * p12 + v2 * r12
    n13 = v1 * p13
    k1 = (v1 * p11 + v2 * r11) * v0 + n12 * v1 + n13 * v2
    k2 = n12 * v0 + v2 * r22 * v1 - 0.5 * (p11 * v0 * v0 + 2.0 * v0 * (p12 * v1 + p13 * v2))
    k3 = n13 * v0 - 0.5 * (r11 * v0 * v0 + r22 * v1 * v1 + 2.0 * r12 * v0 * v1)
    # gravity, see ``gravity_torque``
    g1y, g1z = -GRAVITY * s1, -GRAVITY * c1
    g2x, g2y = s2 * g1y, c2 * g1y
    g3z = s3 * g2x + c3 * g1z
    t1 = -_AZ * g1y + _BY * c2 * g1z + _CX * (s2 * g3z + s3 * c2 * g2y)
    t2 = -_BY * g2x + _CX * c3 * g2y
    t3 = -_CX * g3z
    return (m11, m22, _M33, m12, m13, 0.0), (t1 - k1, t2 - k2, t3 - k3)


# ``_advance``'s per-step constants, packed in one float array (``OpenWristTwin._p``):
# damping b, tanh-friction slope 10·F_k, Coulomb F_k, lower and upper joint limits (3 each),
# hard-stop stiffness and damping, peak and continuous joint torques, encoder resolution (3 each)
_B, _SLOPE, _FK, _LO, _HI, _KS, _BS, _PEAK, _CONT, _RES = 0, 3, 6, 9, 12, 15, 16, 17, 20, 23
# the twin's variables, packed in one float array (``OpenWristTwin._w``): the state [q; q̇],
# the i²t budget, the motors' torque and the external torque that acted over the last step,
# the commanded and the external torque for the next (3 each)
_S, _I2T, _TAU_M, _ACTED, _CMD, _EXT, _W = 0, 6, 9, 12, 15, 18, 21
# a reading, in one float array: [q; q̇] from the encoders, the compensation there, tau_h
_X, _G, _TAU_H, _R = 0, 6, 9, 12


@njit("void(float64[:], float64[:])", cache=True, boundscheck=True)
def _compensation(q, out):
    """−τ_g(q) into ``out``: the torque that holds the robot still at q."""
    t1, t2, t3 = gravity_torque(q[0], q[1], q[2])
    out[0], out[1], out[2] = -t1, -t2, -t3


@njit("void(float64[::1], float64[::1], float64[::1])", cache=True, boundscheck=True)
def _read(w, p, out):
    """The reading of the state into ``out``: whole encoder counts (floor(x + 0.5) rounds to
    the nearest), the hardware velocity to one count per second, the gravity compensation at
    the read q (``_compensation``), and the external torque that acted (an ideal sensor's
    tau_h)."""
    for j in range(6):
        r = p[_RES + j % 3]
        out[_X + j] = np.floor(w[_S + j] / r + 0.5) * r
    _compensation(out[_X:_X + 3], out[_G:_G + 3])
    for j in range(3):
        out[_TAU_H + j] = w[_ACTED + j]


@njit("void(float64[::1], float64[::1], float64[::1], float64, float64, int64, float64)",
      cache=True, boundscheck=True)
def _advance(w, p, reading, dt, nominal_dt, substeps, i2t_tc):
    """One control period of the twin, in place on its variables w (the state s = [q; q̇], the
    i²t budget, …), then its new reading into ``reading`` (``_read``).

    Motors: the command saturated at the peak torque, or at the continuous one once the i²t
    budget is used; the budget low-passes (τ/τ_cont)² with time constant ``i2t_tc``. Then
    ``substeps`` steps of the semi-implicit scheme of the module docstring (a period longer than
    the nominal one, a late tick of the real-time loop, is cut into nominal-length pieces).
    Compiled by numba: the same IEEE operations as in Python, without the interpreter.
    """
    k = dt / i2t_tc
    for j in range(3):
        lim = p[_CONT + j] if w[_I2T + j] >= 1.0 else p[_PEAK + j]
        u = w[_CMD + j]
        u = lim if u > lim else (-lim if u < -lim else u)
        r = u / p[_CONT + j]
        w[_I2T + j] += k * (r * r - w[_I2T + j])
        w[_TAU_M + j] = u
        w[_ACTED + j] = w[_EXT + j]
    q0, q1, q2, v0, v1, v2 = w[0], w[1], w[2], w[3], w[4], w[5]
    (m11, m22, m33, m12, m13, m23), (k0, k1, k2) = dynamics(q0, q1, q2, v0, v1, v2)
    d0 = w[_TAU_M] + w[_EXT] + k0
    d1 = w[_TAU_M + 1] + w[_EXT + 1] + k1
    d2 = w[_TAU_M + 2] + w[_EXT + 2] + k2
    steps = substeps if dt <= nominal_dt * 1.001 else \
        substeps * math.ceil(dt / nominal_dt - 1e-9)
    h = dt / steps
    b0, b1, b2 = p[_B], p[_B + 1], p[_B + 2]
    s0, s1, s2 = p[_SLOPE], p[_SLOPE + 1], p[_SLOPE + 2]
    f0, f1, f2 = p[_FK], p[_FK + 1], p[_FK + 2]
    lo0, lo1, lo2 = p[_LO], p[_LO + 1], p[_LO + 2]
    hi0, hi1, hi2 = p[_HI], p[_HI + 1], p[_HI + 2]
    ks, bs = p[_KS], p[_BS]
    hks = h * ks
    for _ in range(steps):
        # forces at (q, v) and their slope −∂F/∂v (taken implicitly)
        t0, t1, t2 = math.tanh(10.0 * v0), math.tanh(10.0 * v1), math.tanh(10.0 * v2)
        F0 = d0 - b0 * v0 - f0 * t0
        F1 = d1 - b1 * v1 - f1 * t1
        F2 = d2 - b2 * v2 - f2 * t2
        D0 = b0 + s0 * (1.0 - t0 * t0)
        D1 = b1 + s1 * (1.0 - t1 * t1)
        D2 = b2 + s2 * (1.0 - t2 * t2)
        if q0 < lo0 or q0 > hi0:
            lim = lo0 if q0 < lo0 else hi0
            F0 += ks * (lim - q0 - h * v0) - bs * v0
            D0 += bs + hks
        if q1 < lo1 or q1 > hi1:
            lim = lo1 if q1 < lo1 else hi1
            F1 += ks * (lim - q1 - h * v1) - bs * v1
            D1 += bs + hks
        if q2 < lo2 or q2 > hi2:
            lim = lo2 if q2 < lo2 else hi2
            F2 += ks * (lim - q2 - h * v2) - bs * v2
            D2 += bs + hks
        # (M + h D) a = F, solved by the adjugate (``_solve3``, written out)
        a, e, i = m11 + h * D0, m22 + h * D1, m33 + h * D2
        A, B, C = e * i - m23 * m23, m13 * m23 - m12 * i, m12 * m23 - m13 * e
        inv = 1.0 / (a * A + m12 * B + m13 * C)
        a0 = (A * F0 + B * F1 + C * F2) * inv
        a1 = (B * F0 + (a * i - m13 * m13) * F1 + (m12 * m13 - a * m23) * F2) * inv
        a2 = (C * F0 + (m12 * m13 - a * m23) * F1 + (a * e - m12 * m12) * F2) * inv
        # position by the trapezoid of the old and new velocity
        q0 += h * (v0 + 0.5 * h * a0)
        q1 += h * (v1 + 0.5 * h * a1)
        q2 += h * (v2 + 0.5 * h * a2)
        v0 += h * a0
        v1 += h * a1
        v2 += h * a2
    w[0], w[1], w[2], w[3], w[4], w[5] = q0, q1, q2, v0, v1, v2
    _read(w, p, reading)


class OpenWristTwin(SimulatedRobot):
    """The simulated OpenWrist (the module docstring gives the model)."""

    def __init__(
        self,
        seed: int = 0,
        dt: float = 1e-3,
        *,
        substeps: int = 1,
        friction_scale: float = 1.0,
        hard_stop: tuple[float, float] = (200.0, 0.5),
        sensor: str = "ideal",
        current_noise: float = 0.01,
        q0=None,
    ):
        self._w = np.zeros(_W)  # the twin's variables (see ``_W``), q and q̇ first
        self._s = self._w[_S:_S + 6]  # q, q̇ (rad, rad/s)
        super().__init__(3, ow.LIMITS, dt)
        # the command and the external torque the base class keeps live in ``_w`` too
        self.tau_cmd, self.tau_ext = self._w[_CMD:_CMD + 3], self._w[_EXT:_EXT + 3]
        if int(substeps) < 1:
            raise InputError(f"twin substeps must be >= 1, got {substeps}")
        if sensor not in ("ideal", "current"):
            raise InputError(f"twin sensor must be 'ideal' or 'current', got {sensor!r}")
        if friction_scale < 0:
            raise InputError(f"twin friction_scale must be >= 0, got {friction_scale}")
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.substeps = int(substeps)
        self.sensor = sensor
        self.current_noise = float(current_noise)  # A, standard deviation of current sense
        self._b = tuple(float(v) for v in ow.DAMPING * friction_scale)
        self._fk = tuple(float(v) for v in ow.FRICTION_KINETIC * friction_scale)
        self._k_stop, self._b_stop = (float(v) for v in hard_stop)
        self._qmin = tuple(float(v) for v in ow.Q_MIN)
        self._qmax = tuple(float(v) for v in ow.Q_MAX)
        self._peak = tuple(float(v) for v in ow.TAU_PEAK)
        self._cont = tuple(float(v) for v in ow.TAU_CONT)
        self._i2t = self._w[_I2T:_I2T + 3]  # low-passed (τ/τ_cont)²: >= 1: budget used
        self.i2t_time_constant = 2.0  # s
        self._tau_m = self._w[_TAU_M:_TAU_M + 3]
        self._read_q = self._read_g = None  # the last reading's q and the compensation there
        self._p = np.concatenate((self._b, [10.0 * f for f in self._fk], self._fk, self._qmin,
                                  self._qmax, hard_stop, self._peak, self._cont,
                                  ow.RAD_PER_COUNT)).astype(float)
        assert self._p.shape == (_RES + 3,)
        self._reading = None  # the reading the last advance left (None: read the state now)
        if q0 is not None:
            self.set_state(q0)

    # -- model -----------------------------------------------------------------------------
    def gravity(self, q) -> np.ndarray:
        """The compensation torque −τ_g(q) that holds the robot still at q (for the last
        reading's q, the one ``read`` computed with it: do not modify it)."""
        if q is self._read_q:
            return self._read_g
        out = np.empty(3)
        _compensation(np.asarray(q, dtype=float), out)
        return out

    def passive(self, q, v) -> list[float]:
        """Friction, damping and hard-stop torques at (q, q̇)."""
        out = []
        for j in range(3):
            f = -self._b[j] * v[j] - self._fk[j] * math.tanh(10.0 * v[j])
            if q[j] < self._qmin[j]:
                f += self._k_stop * (self._qmin[j] - q[j]) - self._b_stop * v[j]
            elif q[j] > self._qmax[j]:
                f += self._k_stop * (self._qmax[j] - q[j]) - self._b_stop * v[j]
            out.append(f)
        return out

    def acceleration(self, q, qd, tau) -> np.ndarray:
        """q̈ of the continuous model for a total applied torque (motor + external): the ODE the
        integrator approximates, everything evaluated at (q, q̇)."""
        q1, q2, q3 = (float(v) for v in q)
        v = [float(x) for x in qd]
        c = coriolis(q2, q3, *v)
        g = gravity_torque(q1, q2, q3)
        f = self.passive((q1, q2, q3), v)
        b = [float(tau[j]) + g[j] - c[j] + f[j] for j in range(3)]
        return np.array(_solve3(mass_matrix(q2, q3), *b))

    # -- simulation ------------------------------------------------------------------------
    # the state lives in one array that the compiled integrator updates; q and qd are copies
    @property
    def q(self) -> np.ndarray:
        return self._s[:3].copy()

    @q.setter
    def q(self, value) -> None:
        self._s[:3] = value
        self._reading = None

    @property
    def qd(self) -> np.ndarray:
        return self._s[3:].copy()

    @qd.setter
    def qd(self, value) -> None:
        self._s[3:] = value
        self._reading = None

    def set_state(self, q, qd=None) -> None:
        self.q = q
        self.qd = 0.0 if qd is None else qd
        self._i2t[:] = 0.0

    def advance(self, dt: float | None = None) -> None:
        dt = self.dt if dt is None else float(dt)
        self._reading = np.empty(_R)
        _advance(self._w, self._p, self._reading, dt, self.dt, self.substeps,
                 self.i2t_time_constant)
        self.t += dt

    @property
    def tau_motor(self) -> np.ndarray:
        """The torque the motors produced over the last step (N·m)."""
        return np.array(self._tau_m)

    def read(self) -> Reading:
        buf = self._reading
        if buf is None:  # nothing advanced since the state was set
            buf = self._reading = np.empty(_R)
            _read(self._w, self._p, buf)
        x, g = buf[_X:_X + 6], buf[_G:_G + 3]
        if self.sensor == "ideal":
            tau_h = buf[_TAU_H:_TAU_H + 3]
        else:
            amps = self.tau_motor / ow.TORQUE_PER_AMP + self.rng.normal(0.0, self.current_noise, 3)
            tau_h = amps * ow.TORQUE_PER_AMP - g
        r = Reading.of_state(self.t, x, tau_h)
        self._read_q, self._read_g = r.q, g
        return r if self.reading_fault is None else self.reading_fault(r)

    def make_estimator(self):
        """The current-sense estimator when the twin reports current (else None)."""
        if self.sensor != "current":
            return None
        from hardware.estimator import HumanTorqueEstimator

        return HumanTorqueEstimator(dt=self.dt)
