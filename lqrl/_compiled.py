"""The numba kernels behind the equations of record: the same operations as the NumPy references,
in loops, compiled ahead (explicit signatures, on-disk cache, bounds-checked) for the 1 kHz loop.

Each kernel is registered against its reference in the reference's module (a ``KERNELS``
dict: ``lqrl.learning``, ``lqrl.lqr``, ``lqrl.trajectories``, ``lqrl.strategies.*``) and tested
equal to it on random inputs (tests/lqrl/test_kernels_match_references.py). Read the references
for the method; read this file for how it is made fast. ``NUMBA_DISABLE_JIT=1`` runs these
as Python.
"""

from __future__ import annotations

import math

import numpy as np
from numba import from_dtype, njit, types

from lqrl.layouts import CEDES, PARAMETER, RULE, SHARE, STEP_CLOCKS, InputProblem, StepKind

_F64, _I64 = types.float64, types.int64
_VEC, _MAT, _OUT, _MAT_OUT = types.float64[:], types.float64[:, :], types.float64[::1], \
    types.float64[:, ::1]
_PARAMETERS = types.Array(from_dtype(PARAMETER), 1, "C", readonly=True)
_RULE = types.Array(from_dtype(RULE), 1, "C", readonly=True)
_SHARE = types.Array(from_dtype(SHARE), 1, "C")
_CONST_VEC = types.Array(types.float64, 1, "C", readonly=True)


def _kernel(signature):
    return njit(signature, cache=True, boundscheck=True)


@_kernel(_I64(_VEC, _VEC, _I64))
def input_problem(x, u_h, n):
    """``lqrl.strategies.base.input_problem``: an ``InputProblem`` code."""
    if x.shape[0] != 2 * n or u_h.shape[0] != n:
        return InputProblem.WRONG_SIZE
    for v in x:
        if not math.isfinite(v):
            return InputProblem.NOT_FINITE
    for v in u_h:
        if not math.isfinite(v):
            return InputProblem.NOT_FINITE
    return InputProblem.NONE


@_kernel(types.void(_MAT, _VEC, _VEC, _F64, _OUT))
def eq12(K, xi, x, scale, out):
    """``lqrl.lqr.eq12``: out = scale · K (ξ − x), the sums in index order."""
    for i in range(K.shape[0]):
        u = 0.0
        for k in range(K.shape[1]):
            u += K[i, k] * (xi[k] - x[k])
        out[i] = scale * u


@_kernel(_F64(_MAT, _VEC, _VEC, _F64, _F64, _PARAMETERS, _RULE, _OUT))
def eq9(J, u_h, theta, tau, dt, params, rule, out):
    """``lqrl.learning.eq9``: θ into ``out``, returns τ."""
    n, m = u_h.shape[0], J.shape[1]
    lambda1, lambda2 = rule[0]["lambda1"], rule[0]["lambda2"]
    grad = np.empty(m)  # Jᵀ [λ1 I; λ2 I] u_h
    for i in range(m):
        g = 0.0
        for j in range(n):
            g += u_h[j] * J[j, i]
        if lambda2 != 0.0:
            v = 0.0
            for j in range(n):
                v += u_h[j] * J[n + j, i]
            g = lambda1 * g + lambda2 * v
        else:
            g = lambda1 * g
        grad[i] = g
    keep = rule[0]["sparse"]
    if 0 < keep < m:  # only the ``keep`` largest |gradient| entries
        order = np.argsort(np.abs(grad), kind="mergesort")
        for i in order[: m - keep]:
            grad[i] = 0.0
    for i in range(m):
        out[i] = params[i]["alpha"] * grad[i] * dt
    for r in range(m):
        if params[r]["timed"]:  # ``lqrl.learning.timing_rule``
            g, d = theta[r], out[r]
            g_new = g if d == 0.0 else g + math.copysign(rule[0]["g_step"], d)
            lo, hi = rule[0]["g_lo"], rule[0]["g_hi"]
            g_new = lo if g_new < lo else (hi if g_new > hi else g_new)
            out[r] = g_new - g
            if g_new != g:
                tau = tau * g / g_new
    for i in range(m):
        v = theta[i] + out[i]
        lo, hi = params[i]["lower"], params[i]["upper"]
        out[i] = lo if v < lo else (hi if v > hi else v)
    return tau


@_kernel(types.void(_F64, _MAT_OUT))
def stirring_basis(t, P):
    """``lqrl.trajectories.stirring_basis`` into the zeroed 4 × 4 array ``P``."""
    s, c = math.sin(t), math.cos(t)
    P[0, 0], P[0, 1], P[0, 2] = t, s, 1.0
    P[1, 1], P[1, 3] = c, 1.0
    P[2, 0], P[2, 1] = 1.0, c
    P[3, 1] = -s


@_kernel(types.void(_VEC, _F64, _OUT))
def wrist_state(theta, t, out):
    """``lqrl.trajectories.wrist_state`` into ``out`` (6 values)."""
    a, b, c, d, e, f, g = theta[0], theta[1], theta[2], theta[3], theta[4], theta[5], theta[6]
    cf, sf = math.cos(f), math.sin(f)
    cg, sg = math.cos(g * t), math.sin(g * t)
    px, py = a * cg, b * sg
    vx, vy = -a * g * sg, b * g * cg
    out[0] = c
    out[1] = cf * px - sf * py + d
    out[2] = sf * px + cf * py + e
    out[3] = 0.0
    out[4] = cf * vx - sf * vy
    out[5] = sf * vx + cf * vy


@_kernel(types.void(_VEC, _VEC, _MAT_OUT))
def wrist_states(theta, times, out):
    """``wrist_state`` at each of ``times`` into the rows of ``out`` (len(times) × 6)."""
    for k in range(times.shape[0]):
        wrist_state(theta, times[k], out[k])


@_kernel(types.void(_VEC, _F64, _MAT_OUT))
def wrist_jacobian(theta, t, J):
    """``lqrl.trajectories.wrist_jacobian`` into the zeroed 6 × 7 array ``J``."""
    a, b, f, g = theta[0], theta[1], theta[5], theta[6]
    cf, sf = math.cos(f), math.sin(f)
    cg, sg = math.cos(g * t), math.sin(g * t)
    px, py = a * cg, b * sg
    vx, vy = -a * g * sg, b * g * cg
    pgx, pgy = -a * t * sg, b * t * cg  # d/dg of the unrotated position and velocity
    vgx, vgy = -a * sg - a * g * t * cg, b * cg - b * g * t * sg
    J[0, 2] = 1.0
    J[1, 0], J[1, 1], J[1, 3] = cf * cg, -sf * sg, 1.0
    J[1, 5], J[1, 6] = -sf * px - cf * py, cf * pgx - sf * pgy
    J[2, 0], J[2, 1], J[2, 4] = sf * cg, cf * sg, 1.0
    J[2, 5], J[2, 6] = cf * px - sf * py, sf * pgx + cf * pgy
    J[4, 0], J[4, 1] = -cf * g * sg, -sf * g * cg
    J[4, 5], J[4, 6] = -sf * vx - cf * vy, cf * vgx - sf * vgy
    J[5, 0], J[5, 1] = -sf * g * sg, cf * g * cg
    J[5, 5], J[5, 6] = cf * vx - sf * vy, sf * vgx + cf * vgy


@_kernel(types.boolean(_VEC))
def _pushing(u_h):
    for v in u_h:
        if v != 0.0:
            return True
    return False


_TICK = _F64(_VEC, _VEC, _MAT, _PARAMETERS, _RULE, _VEC, _F64, _F64, _OUT, _OUT, _OUT)


@_kernel(_TICK)
def wrist_lqrl_tick(u_h, x, K, params, rule, theta, tau, dt, theta_out, xi, u_r):
    """``lqrl.strategies.lqr_learning.lqrl_tick`` for the wrist family (its ξ and ∂ξ/∂θ)."""
    if input_problem(x, u_h, u_r.shape[0]):
        return math.nan
    if _pushing(u_h):
        J = np.zeros((6, 7))
        wrist_jacobian(theta, tau, J)
        tau = eq9(J, u_h, theta, tau, dt, params, rule, theta_out)
    else:
        theta_out[:] = theta
    wrist_state(theta_out, tau, xi)
    eq12(K, xi, x, 1.0, u_r)
    return tau


@_kernel(_TICK)
def stirring_lqrl_tick(u_h, x, K, params, rule, theta, tau, dt, theta_out, xi, u_r):
    """``lqrl.strategies.lqr_learning.lqrl_tick`` for the stirring family (ξ = Φ(τ) θ; it has
    no rate parameter, so τ is unchanged)."""
    if input_problem(x, u_h, u_r.shape[0]):
        return math.nan
    P = np.zeros((4, 4))
    stirring_basis(tau, P)
    if _pushing(u_h):
        tau = eq9(P, u_h, theta, tau, dt, params, rule, theta_out)
    else:
        theta_out[:] = theta
    for i in range(4):
        v = 0.0
        for k in range(4):
            v += P[i, k] * theta_out[k]
        xi[i] = v
    eq12(K, xi, x, 1.0, u_r)
    return tau


@_kernel(types.boolean(_MAT, _VEC, _VEC, _VEC, _F64, _SHARE, _OUT))
def share_tick(K, xi, x, u_h, t, share, u_r):
    """``lqrl.strategies.share.share_tick``."""
    if input_problem(x, u_h, u_r.shape[0]):
        return False
    s = share[0]
    size = 0.0
    for v in u_h:
        size += v * v
    if size > s["threshold_squared"]:
        s["last"] = t
        s["scale"] = 0.0
    else:
        since = t - s["last"] - s["quiet"]
        ramp = s["ramp"]
        s["scale"] = 1.0 if since >= ramp else (0.0 if since <= 0.0 else since / ramp)
    eq12(K, xi, x, s["scale"], u_r)
    return True


@_kernel(_I64(_MAT_OUT, _I64, _CONST_VEC, _VEC, _F64, _F64, _VEC, _MAT, _VEC, _OUT, _OUT))
def deform_tick(buffer, start, H, u_h, mu, dt, new_point, K, x, xi, u_r):
    """``lqrl.strategies.deform.deform_tick``: returns the window's new start."""
    n, N = buffer.shape[0], H.shape[0]
    if input_problem(x, u_h, n):
        return -1
    if _pushing(u_h):
        for j in range(n):
            u = u_h[j]
            window = buffer[j, start:start + N]  # a 1-D view: one index check per element
            for i in range(N):
                window[i] += u * H[i] * mu
    for j in range(n):
        w0, w1 = buffer[j, start], buffer[j, start + 1]
        xi[j] = w0
        xi[n + j] = (w1 - w0) / dt
    eq12(K, xi, x, 1.0, u_r)
    start += 1
    if start > N:  # no room after the window: move it to the buffer's start
        for j in range(n):
            for i in range(N - 1):
                buffer[j, i] = buffer[j, start + i]
        start = 0
    for j in range(n):
        buffer[j, start + N - 1] = new_point[j]
    return start


@_kernel(types.void(_CONST_VEC, _F64, _OUT))
def goto_point(H, tau, xi):
    """``hardware.control.motion.GoTo``'s set point at its clock τ into ξ (6 values): from
    start to goal (H = [start (3), goal (3), duration]) along the minimum-jerk path
    10s³ − 15s⁴ + 6s⁵, s = τ/duration, then the goal, held."""
    duration = H[6]
    if duration > 0 and tau < duration:
        s = tau / duration
        shape = s * s * s * (10 - 15 * s + 6 * s * s)
        rate = 30 * s * s * ((1 - s) * (1 - s)) / duration
    else:
        shape, rate = 1.0, 0.0
    for j in range(3):
        d = H[3 + j] - H[j]
        xi[j] = H[j] + d * shape
        xi[3 + j] = d * rate


_STEP_CLOCKS = {name: i for i, name in enumerate(STEP_CLOCKS.names)}
_TAU, _NEXT, _START = (_STEP_CLOCKS[k] for k in ("tau", "next", "start"))


#: the types of a strategy's state in ``strategy_step`` (``KernelState``'s params, rule, share,
#: buffer and H)
STEP_STATE = (_PARAMETERS, _RULE, _SHARE, _MAT_OUT, _CONST_VEC)


@_kernel(_I64(_I64, _F64, _VEC, _VEC, _F64, _MAT, _OUT, _OUT, *STEP_STATE, _F64, _F64, _VEC,
              _OUT, _OUT, _OUT))
def strategy_step(kind, t, x, u_h, dt, K, theta, clocks, params, rule, share, buffer, H, mu,
                  step_dt, theta0, work, xi, u_r):
    """One ``Strategy.step`` of the strategy whose kernel and state are ``kind`` (a
    ``StepKind``) and the arrays of its ``kernel_state``, for compiled loops
    (``hardware.control.compiled_tick``): the same kernels, in the same order, as the strategy's own
    ``step``. θ moves in place, ``clocks`` (``STEP_CLOCKS``) on by dt (Deform's next point by
    its own ``step_dt``). ``work``: scratch of θ's size. Returns ``CEDES`` or 0; −1, having
    changed nothing, if x or u_h is refused."""
    n = u_r.shape[0]
    tau = clocks[_TAU]
    if kind == StepKind.LQRL_WRIST:
        tau = wrist_lqrl_tick(u_h, x, K, params, rule, theta, tau, dt, work, xi, u_r)
        if tau != tau:
            return -1
        theta[:] = work
        clocks[_TAU] = tau + dt
        return 0
    if kind == StepKind.DEFORM:
        wrist_state(theta0, clocks[_NEXT], work[:2 * n])
        start = deform_tick(buffer, int(clocks[_START]), H, u_h, mu, step_dt, work[:2 * n], K,
                            x, xi, u_r)
        if start < 0:
            return -1
        clocks[_START] = start
        clocks[_NEXT] += step_dt
        clocks[_TAU] = tau + dt
        return 0
    if kind == StepKind.GOTO:
        goto_point(H, tau, xi)
        theta[:] = 0.0
        theta[2], theta[3], theta[4], theta[6] = xi[0], xi[1], xi[2], 1.0
        eq12(K, xi, x, 1.0, u_r)
        clocks[_TAU] = tau + dt
        return 0
    wrist_state(theta0, tau, xi)  # Share and Impedance track ξ(θ0)
    if kind == StepKind.SHARE:
        if not share_tick(K, xi, x, u_h, t, share, u_r):
            return -1
        clocks[_TAU] = tau + dt
        return CEDES if share[0]["scale"] == 0.0 else 0
    if input_problem(x, u_h, n):
        return -1
    eq12(K, xi, x, 1.0, u_r)
    clocks[_TAU] = tau + dt
    return 0
