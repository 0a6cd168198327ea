"""Dynamic movement primitives (Section 4.3) as a trajectory family whose parameters θ are the
forcing-term weights; the learning rule for them is Eq. 11.

Per joint j (Ijspeert et al. 2013), with τ the movement's duration:

    τ ṡ = −α_s s                                      (phase, s: 1 → s_end)
    τ ż = α_z (β_z (g − y) − z) + f_j(s),  τ ẏ = z     (transformation system)
    f(s) = D W ψ̄(s) s,  ψ̄_i = ψ_i / Σ_k ψ_k,  ψ_i = exp(−h_i (s − c_i)²)   (forcing term)

W (k × n_basis) are the weights, θ = W flattened row by row. D (n × k) maps the k forcing
channels to the joints: D = I is the classical DMP (one weight row per joint); other columns
make the forcing push along chosen joint-space directions (a feature, like "away from the stove").

The transformation system is linear in y and f, so the desired state is affine in θ:
ξ(θ, t) = ξ₀(t) + Ψ(t) θ, where ξ₀ is the unforced movement from y0 to g and column (d, i) of Ψ
is the response of the transformation system to the forcing-term derivative ∂f/∂W_di = D_d ψ̄_i s,
integrated from t0. That integral of the forcing-term derivative is exactly the Jacobian ∂ξ/∂θ
of Eq. 11; with it the one learning rule (``lqrl.learning.LearningRule``) learns DMP weights.
The responses are integrated once (scipy's solve_ivp, tight tolerances) onto a time grid and
interpolated linearly, which keeps state and Jacobian exactly consistent.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from lqrl.errors import InputError
from lqrl.trajectories import Trajectory


def rbf_centres(n_basis: int, alpha_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Centres c_i in phase (spaced evenly in time) and widths h_i of the basis functions."""
    c = np.exp(-alpha_s * np.linspace(0.0, 1.0, n_basis))
    if n_basis == 1:
        return c, np.ones(1)
    d = np.diff(c)
    h = 1.0 / np.append(d, d[-1]) ** 2
    return c, h


class DMP(Trajectory):
    """A DMP from y0 to goal over ``duration`` s with ``n_basis`` basis functions per channel.

    directions: (n_joints × k) forcing directions D; None is the identity (k = n_joints).
    alpha_z, beta_z: the transformation system's gains (β_z = α_z/4: critically damped).
    s_end: the phase at t = duration (α_s = −ln s_end).
    resolution: grid step (s) of the integrated responses; beyond the grid the last value holds.
    """

    def __init__(
        self,
        y0,
        goal,
        duration: float,
        n_basis: int = 10,
        directions=None,
        alpha_z: float = 25.0,
        beta_z: float | None = None,
        s_end: float = 0.01,
        resolution: float = 1e-3,
        horizon: float = 1.5,
    ):
        self.y0 = np.atleast_1d(np.asarray(y0, dtype=float))
        self.goal = np.atleast_1d(np.asarray(goal, dtype=float))
        if self.y0.shape != self.goal.shape or self.y0.ndim != 1:
            raise InputError("DMP: y0 and goal must be vectors of the same length (one per joint)")
        if not duration > 0 or n_basis < 1 or not 0 < s_end < 1 or not resolution > 0:
            raise InputError("DMP: need duration > 0, n_basis >= 1, 0 < s_end < 1, resolution > 0")
        n = self.y0.shape[0]
        D = np.eye(n) if directions is None else np.asarray(directions, dtype=float)
        if D.ndim != 2 or D.shape[0] != n:
            raise InputError(f"DMP: directions must be {n} x k (one row per joint)")
        self.n_joints = n
        self.directions = D
        self.n_channels = D.shape[1]
        self.n_basis = int(n_basis)
        self.n_params = self.n_channels * self.n_basis
        self.duration = float(duration)
        self.alpha_z = float(alpha_z)
        self.beta_z = self.alpha_z / 4.0 if beta_z is None else float(beta_z)
        self.alpha_s = -math.log(s_end)
        self.centres, self.widths = rbf_centres(self.n_basis, self.alpha_s)
        self.resolution = float(resolution)
        self._grid = np.arange(0.0, horizon * self.duration + resolution / 2, resolution)
        self._tables()

    # -- the model -------------------------------------------------------------------------
    def phase(self, t):
        """s(t) = exp(−α_s t / τ)."""
        return np.exp(-self.alpha_s * np.asarray(t, dtype=float) / self.duration)

    def basis(self, s) -> np.ndarray:
        """The normalised, phase-gated basis ψ̄_i(s)·s, shape (..., n_basis)."""
        s = np.asarray(s, dtype=float)[..., None]
        psi = np.exp(-self.widths * (s - self.centres) ** 2)
        return psi / psi.sum(axis=-1, keepdims=True) * s

    def forcing(self, theta, t) -> np.ndarray:
        """f(s(t)) = D W ψ̄ s for weights θ, shape (n_joints,)."""
        W = np.asarray(theta, dtype=float).reshape(self.n_channels, self.n_basis)
        return self.directions @ (W @ self.basis(self.phase(t)))

    def _rhs(self, t, z):
        # z holds (r, ṙ) for the unforced response h (first pair) and each basis response
        tau2 = self.duration**2
        r, rd = z[0::2], z[1::2]
        u = np.concatenate(([0.0], self.basis(self.phase(t))))
        out = np.empty_like(z)
        out[0::2] = rd
        out[1::2] = (-self.alpha_z * self.beta_z * r - self.alpha_z * self.duration * rd + u) / tau2
        return out

    def _tables(self) -> None:
        m = self.n_basis + 1
        z0 = np.zeros(2 * m)
        z0[0] = 1.0  # the unforced response starts at 1 (fraction of y0 − g left)
        sol = solve_ivp(
            self._rhs, (0.0, self._grid[-1]), z0, t_eval=self._grid, method="DOP853",
            rtol=1e-10, atol=1e-12,
        )
        if not sol.success:  # pragma: no cover - the system is linear and stable
            raise RuntimeError(f"DMP: integration failed: {sol.message}")
        r, rd = sol.y[0::2].T, sol.y[1::2].T  # (T, m)
        n, D = self.n_joints, self.directions
        amp = self.y0 - self.goal
        # ξ₀(t) = [g + (y0 − g) h(t); (y0 − g) ḣ(t)]
        self._base = np.hstack([self.goal + np.outer(r[:, 0], amp), np.outer(rd[:, 0], amp)])
        # Ψ(t)[:, d*n_basis + i] = [D_d r_i(t); D_d ṙ_i(t)]
        T = len(self._grid)
        pos = np.einsum("jd,ti->tjdi", D, r[:, 1:]).reshape(T, n, self.n_params)
        vel = np.einsum("jd,ti->tjdi", D, rd[:, 1:]).reshape(T, n, self.n_params)
        self._jac = np.concatenate([pos, vel], axis=1)  # (T, 2n, m)
        self._last = T - 1

    def _locate(self, t: float) -> tuple[int, float]:
        k = t / self.resolution
        if k <= 0.0:
            return 0, 0.0
        i = int(k)
        if i >= self._last:
            return self._last - 1, 1.0
        return i, k - i

    # -- the Trajectory interface ----------------------------------------------------------
    def state(self, theta, t):
        i, a = self._locate(float(t))
        J0, J1 = self._jac[i], self._jac[i + 1]
        b0, b1 = self._base[i], self._base[i + 1]
        return (b0 + a * (b1 - b0)) + (J0 + a * (J1 - J0)) @ theta

    def jacobian(self, theta, t):
        """Eq. 11's Jacobian: the forcing-term derivative integrated through the DMP."""
        i, a = self._locate(float(t))
        J0 = self._jac[i]
        return J0 + a * (self._jac[i + 1] - J0)

    def weights_for(self, path, times) -> np.ndarray:
        """Weights θ that make the DMP follow ``path`` (len(times) × n positions at ``times``,
        starting at y0): the standard imitation fit. The forcing the path needs,
        f = τ²ÿ − α_z(β_z(g − y) − τẏ) (derivatives by finite differences), is regressed on the
        basis in the least-squares sense, which is well conditioned (a partition of unity)."""
        times = np.asarray(times, dtype=float)
        y = np.asarray(path, dtype=float)
        if y.shape != (times.size, self.n_joints):
            raise InputError(f"DMP: path must be {times.size} x {self.n_joints}")
        yd = np.gradient(y, times, axis=0)
        ydd = np.gradient(yd, times, axis=0)
        tau = self.duration
        f = tau**2 * ydd - self.alpha_z * (self.beta_z * (self.goal - y) - tau * yd)
        b = self.basis(self.phase(times))  # (T, n_basis)
        A = np.einsum("jd,ti->tjdi", self.directions, b).reshape(-1, self.n_params)
        return np.linalg.lstsq(A, f.reshape(-1), rcond=None)[0]
