"""The compiled kernels of hardware/, apart from the equations they implement.

Each kernel is registered (``REFERENCES``) against its equations of record, plain NumPy
functions named ``"module:function"`` (``hardware.robots.wrist_model``, ``hardware.robots.twin``,
``hardware.safety.checks``), and tests/hardware/test_hw_compiled.py runs both on random inputs
and asserts they agree. Kernels take flat float64 arrays whose fields are named by structured
dtypes (``lqrl.layouts``): the wrist model's ``MODEL_PARAMS``, and the twin's
``TWIN_PARAMS`` (the model first, then the rest), ``TWIN_VARS`` and ``TWIN_READING``; the
supervisor's checks return a ``safety_checks.Problem``. Compiled by numba, ahead, with bounds
checks: the same IEEE operations as the Python they are written in, without the interpreter.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from hardware.robots.wrist_model import MODEL_PARAMS
from hardware.safety.checks import Problem
from lqrl.layouts import flat_layout, indices

#: kernel name → the equations of record it computes ("module:function")
REFERENCES: dict[str, tuple[str, ...]] = {}


def _of(*references: str):
    def register(kernel):
        REFERENCES[kernel.__name__] = references
        return kernel
    return register


# --- the twin's layouts ---------------------------------------------------------------------

#: the twin's constants: the wrist model, then per joint damping b, tanh-friction slope 10·F_k,
#: Coulomb F_k, the joint limits, the hard stop's stiffness and damping, peak and continuous
#: joint torques and the encoder's resolution (rad per count)
TWIN_PARAMS = np.dtype(MODEL_PARAMS.descr + [
    ("b", "f8", (3,)), ("slope", "f8", (3,)), ("fk", "f8", (3,)), ("lo", "f8", (3,)),
    ("hi", "f8", (3,)), ("k_stop", "f8"), ("b_stop", "f8"), ("peak", "f8", (3,)),
    ("cont", "f8", (3,)), ("res", "f8", (3,))])
#: the twin's variables: the state x = [q; q̇], the i²t budget, the motors' torque and the
#: external torque that acted over the last step, the command and the external torque for the next
TWIN_VARS = np.dtype([("x", "f8", (6,)), ("i2t", "f8", (3,)), ("tau_m", "f8", (3,)),
                      ("acted", "f8", (3,)), ("cmd", "f8", (3,)), ("ext", "f8", (3,))])
#: a reading: [q; q̇] from the encoders, the gravity compensation there, tau_h
TWIN_READING = np.dtype([("x", "f8", (6,)), ("g", "f8", (3,)), ("tau_h", "f8", (3,))])

_M = flat_layout(MODEL_PARAMS, "ModelLayout")
_P = flat_layout(TWIN_PARAMS, "TwinParamsLayout")
_W = flat_layout(TWIN_VARS, "TwinVarsLayout")
_R = flat_layout(TWIN_READING, "TwinReadingLayout")
assert _P[:4] == _M[:4], "the twin's constants start with the model's"

_V3 = types.UniTuple(types.float64, 3)
_F = types.float64


# --- the wrist model ------------------------------------------------------------------------


_I6 = types.UniTuple(_F, 6)


@njit(_F(_I6, _V3, _V3), cache=True, boundscheck=True, inline="always")
def _quad(i, u, w):
    """uᵀ I w for a symmetric I given as (xx, yy, zz, xy, xz, yz)."""
    xx, yy, zz, xy, xz, yz = i
    return (u[0] * (xx * w[0] + xy * w[1] + xz * w[2]) + u[1] * (xy * w[0] + yy * w[1] + yz * w[2])
            + u[2] * (xz * w[0] + yz * w[1] + zz * w[2]))


@njit(_V3(_I6, _V3, _V3, _V3, _V3), cache=True, boundscheck=True, inline="always")
def _euler(i, mp, om, al, g):
    """n = I ω̇ + ω × I ω − m p × g, all in the link's frame."""
    xx, yy, zz, xy, xz, yz = i
    h0 = xx * om[0] + xy * om[1] + xz * om[2]
    h1 = xy * om[0] + yy * om[1] + yz * om[2]
    h2 = xz * om[0] + yz * om[1] + zz * om[2]
    a, b, c = mp
    return (xx * al[0] + xy * al[1] + xz * al[2] + om[1] * h2 - om[2] * h1 - (b * g[2] - c * g[1]),
            xy * al[0] + yy * al[1] + yz * al[2] + om[2] * h0 - om[0] * h2 - (c * g[0] - a * g[2]),
            xz * al[0] + yz * al[1] + zz * al[2] + om[0] * h1 - om[1] * h0 - (a * g[1] - b * g[0]))


@_of("hardware.robots.wrist_model:mass_matrix", "hardware.robots.wrist_model:bias")
@njit(types.Tuple((types.UniTuple(_F, 6), _V3))(types.float64[::1], _F, _F, _F, _F, _F, _F),
      cache=True, boundscheck=True)
def dynamics(p, q0, q1, q2, v0, v1, v2):
    """M(q) as (m11, m22, m33, m12, m13, m23) and the bias τ_g − c (``wrist_model``), in the
    links' own frames, where each inertia is constant: link 1 turns about x, link 2 about z after
    it, link 3 about y after that; a vector goes from frame k−1 to frame k by R_kᵀ."""
    k = _M.inertia
    i1 = (p[k], p[k + 1], p[k + 2], p[k + 3], p[k + 4], p[k + 5])
    i2 = (p[k + 6], p[k + 7], p[k + 8], p[k + 9], p[k + 10], p[k + 11])
    i3 = (p[k + 12], p[k + 13], p[k + 14], p[k + 15], p[k + 16], p[k + 17])
    k = _M.mp
    mp1, mp2, mp3 = (p[k], p[k + 1], p[k + 2]), (p[k + 3], p[k + 4], p[k + 5]), \
        (p[k + 6], p[k + 7], p[k + 8])
    s0, c0 = math.sin(q0), math.cos(q0)
    s1, c1 = math.sin(q1), math.cos(q1)
    s2, c2 = math.sin(q2), math.cos(q2)
    # the joints' axes in each link's frame (the columns of its angular Jacobian)
    x1 = (1.0, 0.0, 0.0)
    x2, z2 = (c1, -s1, 0.0), (0.0, 0.0, 1.0)
    x3, z3, y3 = (c2 * c1, -s1, s2 * c1), (-s2, 0.0, c2), (0.0, 1.0, 0.0)
    m11 = _quad(i1, x1, x1) + _quad(i2, x2, x2) + _quad(i3, x3, x3) + p[_M.rotor]
    m22 = _quad(i2, z2, z2) + _quad(i3, z3, z3) + p[_M.rotor + 1]
    m33 = _quad(i3, y3, y3) + p[_M.rotor + 2]
    m12 = _quad(i2, x2, z2) + _quad(i3, x3, z3)
    m13 = _quad(i3, x3, y3)
    m23 = _quad(i3, z3, y3)
    # Newton-Euler with q̈ = 0: angular velocity and acceleration outwards, moments inwards
    gz = -p[_M.gravity]
    g1 = (0.0, s0 * gz, c0 * gz)  # R_x(q0)ᵀ (0, 0, −g)
    g2 = (c1 * g1[0] + s1 * g1[1], -s1 * g1[0] + c1 * g1[1], g1[2])
    g3 = (c2 * g2[0] - s2 * g2[2], g2[1], s2 * g2[0] + c2 * g2[2])
    w1 = (v0, 0.0, 0.0)
    w2 = (c1 * v0, -s1 * v0, v1)
    w3 = (c2 * w2[0] - s2 * w2[2], w2[1] + v2, s2 * w2[0] + c2 * w2[2])
    a1 = (0.0, 0.0, 0.0)
    a2 = (w2[1] * v1, -w2[0] * v1, 0.0)  # ω_2 × z q̇_FE
    a3 = (c2 * a2[0] - s2 * a2[2] - w3[2] * v2, a2[1], s2 * a2[0] + c2 * a2[2] + w3[0] * v2)
    n1, n2 = _euler(i1, mp1, w1, a1, g1), _euler(i2, mp2, w2, a2, g2)
    n3 = _euler(i3, mp3, w3, a3, g3)
    f2 = (n2[0] + c2 * n3[0] + s2 * n3[2], n2[1] + n3[1], n2[2] - s2 * n3[0] + c2 * n3[2])
    f1x = n1[0] + c1 * f2[0] - s1 * f2[1]
    return (m11, m22, m33, m12, m13, m23), (-f1x, -f2[2], -n3[1])


@_of("hardware.robots.wrist_model:gravity_torque")
@njit(_V3(types.float64[::1], _F, _F, _F), cache=True, boundscheck=True)
def gravity_torque(p, q0, q1, q2):
    """τ_g(q) (N·m) of the model in ``p`` (``MODEL_PARAMS``, or a twin's constants)."""
    return dynamics(p, q0, q1, q2, 0.0, 0.0, 0.0)[1]


# --- the twin -------------------------------------------------------------------------------


@_of("hardware.robots.twin:encoder_reading")
@njit(types.void(types.float64[::1], types.float64[::1], types.float64[::1]), cache=True,
      boundscheck=True)
def read(w, p, out):
    """The reading of the twin's variables w into ``out`` (``TWIN_READING``): whole encoder
    counts (floor(x + 0.5) rounds to the nearest), the hardware velocity to one count per
    second, the compensation −τ_g at the read q, the external torque that acted."""
    for j in range(6):
        r = p[_P.res + j % 3]
        out[_R.x + j] = np.floor(w[_W.x + j] / r + 0.5) * r
    t = gravity_torque(p, out[_R.x], out[_R.x + 1], out[_R.x + 2])
    for j in range(3):
        out[_R.g + j] = -t[j]
        out[_R.tau_h + j] = w[_W.acted + j]


@_of("hardware.robots.twin:control_period")
@njit(types.void(types.float64[::1], types.float64[::1], types.float64[::1], _F, _F, types.int64,
                 _F), cache=True, boundscheck=True)
def advance(w, p, reading, dt, nominal_dt, substeps, i2t_tc):
    """One control period of the twin (``hardware.robots.twin.control_period``), in place on its
    variables w (``TWIN_VARS``), then its new reading into ``reading`` (``read``)."""
    k = dt / i2t_tc
    for j in range(3):
        lim = p[_P.cont + j] if w[_W.i2t + j] >= 1.0 else p[_P.peak + j]
        u = w[_W.cmd + j]
        u = lim if u > lim else (-lim if u < -lim else u)
        r = u / p[_P.cont + j]
        w[_W.i2t + j] += k * (r * r - w[_W.i2t + j])
        w[_W.tau_m + j] = u
        w[_W.acted + j] = w[_W.ext + j]
    x = _W.x
    q0, q1, q2, v0, v1, v2 = w[x], w[x + 1], w[x + 2], w[x + 3], w[x + 4], w[x + 5]
    (m11, m22, m33, m12, m13, m23), (k0, k1, k2) = dynamics(p, q0, q1, q2, v0, v1, v2)
    d0 = w[_W.tau_m] + w[_W.ext] + k0
    d1 = w[_W.tau_m + 1] + w[_W.ext + 1] + k1
    d2 = w[_W.tau_m + 2] + w[_W.ext + 2] + k2
    steps = substeps if dt <= nominal_dt * 1.001 else \
        substeps * math.ceil(dt / nominal_dt - 1e-9)
    h = dt / steps
    b0, b1, b2 = p[_P.b], p[_P.b + 1], p[_P.b + 2]
    s0, s1, s2 = p[_P.slope], p[_P.slope + 1], p[_P.slope + 2]
    f0, f1, f2 = p[_P.fk], p[_P.fk + 1], p[_P.fk + 2]
    lo0, lo1, lo2 = p[_P.lo], p[_P.lo + 1], p[_P.lo + 2]
    hi0, hi1, hi2 = p[_P.hi], p[_P.hi + 1], p[_P.hi + 2]
    ks, bs = p[_P.k_stop], p[_P.b_stop]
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
        # (M + h D) a = F, solved by the adjugate of the symmetric 3 × 3
        a, e, i = m11 + h * D0, m22 + h * D1, m33 + h * D2
        A, B, C = e * i - m23 * m23, m13 * m23 - m12 * i, m12 * m23 - m13 * e
        E, F, Ii = a * i - m13 * m13, m12 * m13 - a * m23, a * e - m12 * m12
        inv = 1.0 / (a * A + m12 * B + m13 * C)
        a0 = (A * F0 + B * F1 + C * F2) * inv
        a1 = (B * F0 + E * F1 + F * F2) * inv
        a2 = (C * F0 + F * F1 + Ii * F2) * inv
        # position by the trapezoid of the old and new velocity
        q0 += h * (v0 + 0.5 * h * a0)
        q1 += h * (v1 + 0.5 * h * a1)
        q2 += h * (v2 + 0.5 * h * a2)
        v0 += h * a0
        v1 += h * a1
        v2 += h * a2
    w[x], w[x + 1], w[x + 2], w[x + 3], w[x + 4], w[x + 5] = q0, q1, q2, v0, v1, v2
    read(w, p, reading)


# --- the supervisor's checks ----------------------------------------------------------------

_A = types.float64[:]


#: the rows of the supervisor's per-joint bounds, as ``reading_fault`` takes them (one array:
#: numba's dispatch costs ~75 ns per array, every tick)
BOUND_ROWS = ("lo", "hi", "qd_max", "jump_rate")
BOUND = indices("BoundRows", BOUND_ROWS)


@_of("hardware.safety.checks:reading_fault")
@njit(types.int64(_A, _A, _A, _F, types.float64[:, ::1], _F, types.int64[::1]), cache=True,
      boundscheck=True)
def reading_fault(x, tau_h, prev_q, elapsed, bounds, jump_floor, joint):
    """``safety_checks.reading_fault`` of the reading x = [q; q̇] with the bounds' rows
    ``BOUND_ROWS``: returns the problem, its joint into ``joint[0]``."""
    joint[0] = -1
    n = x.shape[0] // 2
    for j in range(n):
        if not math.isfinite(x[j]):
            return Problem.Q_NOT_FINITE
    for j in range(n):
        if not math.isfinite(x[n + j]):
            return Problem.QD_NOT_FINITE
    for j in range(tau_h.shape[0]):
        if not math.isfinite(tau_h[j]):
            return Problem.TAU_H_NOT_FINITE
    worst = -math.inf
    for j in range(prev_q.shape[0]):
        step = abs(x[j] - prev_q[j])
        allowed = bounds[BOUND.jump_rate, j] * elapsed + jump_floor
        if step > allowed and step - allowed > worst:
            worst, joint[0] = step - allowed, j
    if joint[0] >= 0:
        return Problem.JUMP
    for j in range(n):
        if x[j] < bounds[BOUND.lo, j] or x[j] > bounds[BOUND.hi, j]:
            joint[0] = j
            return Problem.SOFT_LIMIT
    for j in range(n):
        if abs(x[n + j]) > bounds[BOUND.qd_max, j]:
            joint[0] = j
            return Problem.TOO_FAST
    return Problem.NONE


@_of("hardware.safety.checks:clamp")
@njit(types.int64(_A, _A, types.float64[::1]), cache=True, boundscheck=True)
def clamp(tau, tau_max, out):
    """``safety_checks.clamp``: returns the problem; the clamped torque into ``out``."""
    clamped = False
    for j in range(tau.shape[0]):
        u = tau[j]
        if not math.isfinite(u):
            return Problem.TORQUE_NOT_FINITE
        if u > tau_max[j]:
            u, clamped = tau_max[j], True
        elif u < -tau_max[j]:
            u, clamped = -tau_max[j], True
        out[j] = u
    return Problem.CLAMPED if clamped else Problem.NONE


@_of("hardware.safety.checks:follow_limits")
@njit(types.boolean(types.float64[:, ::1], types.float64[:, ::1], _A, _F), cache=True,
      boundscheck=True)
def follow_limits(bounds, soft, q, tol):
    """``safety_checks.follow_limits`` in place: the rows lo and hi of ``bounds``
    (``BOUND_ROWS``) follow q inwards, ``soft`` = [q_lo; q_hi] the normal soft limits; returns
    whether a joint is still outside them."""
    recovering = False
    for j in range(q.shape[0]):
        lo = max(bounds[BOUND.lo, j], q[j] - tol)
        lo = soft[0, j] if soft[0, j] < lo else lo
        hi = min(bounds[BOUND.hi, j], q[j] + tol)
        hi = soft[1, j] if soft[1, j] > hi else hi
        bounds[BOUND.lo, j], bounds[BOUND.hi, j] = lo, hi
        recovering = recovering or lo < soft[0, j] or hi > soft[1, j]
    return recovering


# --- the human-torque estimator -------------------------------------------------------------

@_of("hardware.control.estimator:estimate")
@njit(types.void(types.float64[::1], types.float64[::1], types.float64[:, ::1], _A,
                 types.float64[::1], types.float64[::1], types.float64[::1]), cache=True,
      boundscheck=True)
def estimate(b, a, z, tau_motor, width, filtered, u_h):
    order = z.shape[1]
    for j in range(z.shape[0]):
        x = -tau_motor[j]
        y = b[0] * x + z[j, 0]
        for k in range(order - 1):
            z[j, k] = b[k + 1] * x - a[k + 1] * y + z[j, k + 1]
        z[j, order - 1] = b[order] * x - a[order] * y
        filtered[j] = y
        m = abs(y) - width[j]
        m = m if m > 0.0 else 0.0
        sign = 1.0 if y > 0.0 else (-1.0 if y < 0.0 else (0.0 if y == 0.0 else y))
        u_h[j] = sign * m
