"""LQR gains for the linearised, gravity-compensated robot (Eq. 1) and the control law (Eq. 12).

Names follow the textbook (and python-control): ``K, S, E = lqr(A, B, Q, R)``.
"""

from __future__ import annotations

import numpy as np
from scipy import linalg

from lqrl import _compiled
from lqrl.errors import InputError, one_line


def _check(A, B, Q, R):
    A, B, Q, R = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, Q, R))
    n, m = B.shape
    if A.shape != (n, n) or Q.shape != (n, n) or R.shape != (m, m):
        raise InputError(f"lqr: shapes do not fit: A{A.shape} B{B.shape} Q{Q.shape} R{R.shape}")
    if np.any(np.linalg.eigvalsh((R + R.T) / 2) <= 0):
        raise InputError("lqr: R must be positive definite")
    return A, B, Q, R


def _riccati(solve, *args) -> np.ndarray:
    """``solve(*args)`` (scipy's Riccati solver) or InputError when it has no finite solution:
    with weights too large for float64 scipy overflows, warns on the way ("invalid value
    encountered in cast", on a person's stderr before the one line) and then fails."""
    with np.errstate(all="ignore"):
        try:
            S = solve(*args)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise InputError(f"lqr: no finite Riccati solution for these weights "
                             f"({one_line(str(exc))})") from None
    if not np.all(np.isfinite(S)):
        raise InputError("lqr: no finite Riccati solution for these weights")
    return S


def lqr(A, B, Q, R) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous infinite-horizon LQR: K = R⁻¹BᵀS with S from the algebraic Riccati equation
    (scipy's ``solve_continuous_are``), the gains of Eq. 12.

    Parameters
    ----------
    A : ndarray, shape (2n, 2n)
        The state matrix of ẋ = Ax + Bu (x = [q; q̇]).
    B : ndarray, shape (2n, n)
        The input matrix (torque → acceleration, 1/(kg·m²)).
    Q : ndarray, shape (2n, 2n)
        The state weight, symmetric positive semi-definite.
    R : ndarray, shape (n, n)
        The input weight, symmetric positive definite.

    Returns
    -------
    K : ndarray, shape (n, 2n)
        The gain, so that u_r = −K (x − ξ) (Eq. 12); N·m/rad and N·m·s/rad.
    S : ndarray, shape (2n, 2n)
        The Riccati solution (the paper's P).
    E : ndarray, shape (2n,)
        The closed-loop eigenvalues of A − BK, 1/s.
    """
    A, B, Q, R = _check(A, B, Q, R)
    S = _riccati(linalg.solve_continuous_are, A, B, Q, R)
    K = np.linalg.solve(R, B.T @ S)
    return K, S, np.linalg.eigvals(A - B @ K)


def eq12(K, xi, x, scale, out) -> None:
    """Eq. 12, u_r = −R⁻¹GᵀP (x − ξ(θ, t)) = −K (x − ξ), into ``out``.

    Parameters
    ----------
    K : ndarray, shape (n, 2n)
        The LQR gain (``lqr``).
    xi : ndarray, shape (2n,)
        The desired state ξ(θ, t) = [q; q̇], rad and rad/s.
    x : ndarray, shape (2n,)
        The robot's state, rad and rad/s.
    scale : float
        The gains' scale: 1 for every strategy but Share, whose gains fall to 0 while the
        person pushes.
    out : ndarray, shape (n,)
        Receives the robot torque u_r, N·m.
    """
    out[:] = scale * (K @ (xi - x))


#: each equation of this module and its compiled kernel (``lqrl._compiled``)
KERNELS = {eq12: _compiled.eq12}


def dlqr(Ad, Bd, Q, R) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Discrete infinite-horizon LQR: K = (R + BᵀSB)⁻¹BᵀSA."""
    Ad, Bd, Q, R = _check(Ad, Bd, Q, R)
    S = _riccati(linalg.solve_discrete_are, Ad, Bd, Q, R)
    K = np.linalg.solve(R + Bd.T @ S @ Bd, Bd.T @ S @ Ad)
    return K, S, np.linalg.eigvals(Ad - Bd @ K)


def finite_horizon_dlqr(Ad, Bd, Q, R, steps: int, Qf=None) -> tuple[np.ndarray, np.ndarray]:
    """Finite-horizon discrete LQR by the backward Riccati recursion (Eq. 12, finite horizon).

    Returns time-varying gains K[k] (steps, m, n) and the cost-to-go S[k] (steps + 1, n, n).
    """
    Ad, Bd, Q, R = _check(Ad, Bd, Q, R)
    if steps < 1:
        raise InputError("finite_horizon_dlqr: steps must be >= 1")
    n, m = Bd.shape
    S = np.empty((steps + 1, n, n))
    K = np.empty((steps, m, n))
    S[steps] = Q if Qf is None else np.asarray(Qf, dtype=float)
    for k in range(steps - 1, -1, -1):
        Sk = S[k + 1]
        K[k] = np.linalg.solve(R + Bd.T @ Sk @ Bd, Bd.T @ Sk @ Ad)
        S[k] = Q + Ad.T @ Sk @ (Ad - Bd @ K[k])
    return K, S


def joint_space_model(inertia, damping=None) -> tuple[np.ndarray, np.ndarray]:
    """A, B of Eq. 1 for decoupled gravity-compensated joints: M q̈ = u − b q̇, x = [q; q̇]."""
    inertia = np.atleast_1d(np.asarray(inertia, dtype=float))
    n = inertia.shape[0]
    b = np.zeros(n) if damping is None else np.broadcast_to(np.asarray(damping, float), (n,))
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, n:] = np.diag(-b / inertia)
    B = np.zeros((2 * n, n))
    B[n:, :] = np.diag(1.0 / inertia)
    return A, B


def discretize(A, B, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation of (A, B) with period dt (matrix exponential)."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = linalg.expm(M * dt)
    return E[:n, :n], E[:n, n:]
