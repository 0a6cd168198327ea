"""Replan: learn the objective's feature weights from corrections and re-solve an optimal
trajectory (after Bajcsy et al., CoRL 2017; the paper's Section 6.1 baseline).

The planner's trajectory is a set of knots q_k at times t_k (every 1/``knot_rate`` s over the
task), joined by the local C¹ waypoint curve of ``lqrl.waypoints``. Its cost, for feature weights
θ̂, is

    C(ξ) = θ̂ᵀ Φ(ξ) + Σ_k Δ ½‖q_k‖² + (λ/2) Σ_k ‖q_{k+1} − q_k‖² / Δ,   Φ(ξ) = −Σ_k Δ φ(t_k)ᵀ q_k

where φ(t) are the position rows of the family's Jacobian at θ0 (for a linear-regression family,
Eq. 10, the basis Φ(t) itself). The unconstrained optimum of the first two terms is ξ(θ̂, t), so
the planner "knows the right trajectory mapping" (Section 6.1); λ is the efficiency (smoothness)
term. The start and the goal are fixed at ξ(θ0, t0) and ξ(θ0, t0 + duration), and the joint
velocity between knots is limited to ``v_max``: a constrained problem solved by sequential
quadratic programming (scipy.optimize.minimize, SLSQP), like the TrajOpt planner of the
reference.

Learning (the reference's rule). A push u_h at time t deforms the trajectory ahead of t at once,
by Deform's minimum-jerk window: ξ_H = ξ_R + μ H u_h each tick; the robot tracks ξ_H, so the
person feels the correction take effect. Each solve first learns from the deformation D made
since the previous solve, θ̂ ← θ̂ − α ⊙ (Φ(ξ_H) − Φ(ξ_R)) = θ̂ + α ⊙ Σ_k Δt φ(t_k)ᵀ D(t_k), then
re-plans the rest of the task (knots already in use stay fixed) and, once the new plan is in
use, drops the deformation the plan absorbed. The update is bounded by the deformation, not by
how long the person pushed. α defaults to a diagonal Gauss-Newton scaling,
α_i = ``learn_gain`` / (window · max_t ‖φ_i(t)‖²) (``normalised_rates``): a deformation that is
a change of θ over one window is then learned by at most about ``learn_gain`` of it.

Replanning runs whenever there is new deformation and the last solve is done. A solve takes
time: with a ``timer`` (e.g. time.perf_counter) its measured duration is also the simulated time
before the new plan is used and before the next solve may start — the rate its solve time
allows. Without a timer the new plan is used ``latency`` s after the solve starts. Measured solve
times are kept in ``solve_seconds``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from lqrl.errors import InputError
from lqrl.learning import normalised_rates
from lqrl.strategies.base import Strategy
from lqrl.strategies.deform import deformation_shape
from lqrl.waypoints import Waypoints


class Replan(Strategy):
    """The offline-optimal baseline: learned objective, fixed start and goal, a real solve."""

    name = "replan"
    realtime = False  # a re-solve takes 0.2-0.6 s: the paper's offline optimum, simulation only

    def __init__(
        self,
        family,
        theta0,
        gain,
        duration: float = 20.0,
        alpha: float | np.ndarray | None = None,
        learn_gain: float = 0.5,
        mu: float = 1e-3,
        knot_rate: float = 10.0,
        smoothness: float = 1e-3,
        v_max: float = 3.0,
        window: float = 1.0,
        dt: float = 1e-3,
        latency: float = 0.1,
        timer: Callable[[], float] | None = None,
    ):
        if not duration > 0 or not knot_rate > 0 or not dt > 0 or not window > 0:
            raise InputError("replan: duration, knot_rate, window and dt must be > 0")
        if smoothness < 0 or not v_max > 0 or latency < 0 or mu < 0 or learn_gain < 0:
            raise InputError("replan: need smoothness, mu, learn_gain, latency >= 0 and v_max > 0")
        self.duration = float(duration)
        self.alpha = alpha
        self.learn_gain = float(learn_gain)
        self.mu = float(mu)
        self.window = float(window)
        self.knot_rate = float(knot_rate)
        self.smoothness = float(smoothness)
        self.v_max = float(v_max)
        self.dt = float(dt)
        self.latency = float(latency)
        self.timer = timer
        self.N = max(2, int(round(window / dt)))
        self._H = deformation_shape(self.N)
        self.solve_seconds: list[float] = []
        super().__init__(family, theta0, gain)

    # -- set-up ----------------------------------------------------------------------------
    def reset(self, t0: float = 0.0) -> None:
        super().reset(t0)
        fam, n, m = self.family, self.family.n_joints, self.family.n_params
        self.t0 = float(t0)
        K = max(2, int(math.ceil(self.duration * self.knot_rate)) + 1)
        self.knot_times = t0 + np.linspace(0.0, self.duration, K)
        self.delta = self.duration / (K - 1)
        self.curve = Waypoints(self.knot_times, n)
        self._phi = np.array([fam.jacobian(self.theta0, t)[:n] for t in self.knot_times])
        # the features on the tick grid (for Φ(ξ_H) − Φ(ξ_R)) and the deformation buffers
        self._ticks = int(round(self.duration / self.dt))
        ticks = t0 + self.dt * np.arange(self._ticks + self.N)
        self._F = np.array([fam.jacobian(self.theta0, t)[:n] for t in ticks])  # (T, n, m)
        if self.alpha is None:
            rates = normalised_rates(fam, self.theta0, self.knot_times, self.learn_gain)
            self._alpha = rates / self.window
        else:
            self._alpha = np.broadcast_to(np.asarray(self.alpha, dtype=float), (m,)).copy()
        if np.any(self._alpha < 0):
            raise InputError("replan: alpha must be >= 0 for every parameter")
        self._defo = np.zeros((len(ticks), n))  # what the robot tracks on top of the plan
        self._fresh = np.zeros((len(ticks), n))  # deformation not yet learned from
        self._fresh_span = None
        start = fam.state(self.theta0, t0)[:n]
        goal = fam.state(self.theta0, t0 + self.duration)[:n]
        init = np.linspace(start, goal, K)
        self.knots = self._solve(init, first_free=1)
        self._pending = None
        self._busy_until = t0
        self.solve_seconds = []

    # -- the trajectory optimisation -------------------------------------------------------
    def _solve(self, knots: np.ndarray, first_free: int, theta=None) -> np.ndarray:
        """Re-optimise knots[first_free:-1] (the rest fixed) for θ̂; returns all knots."""
        theta = self.theta if theta is None else theta
        K, n = knots.shape
        lo = min(max(first_free, 1), K - 1)
        if lo >= K - 1:
            return knots.copy()
        d, lam = self.delta, self.smoothness
        target = self._phi[lo:K - 1] @ theta  # φ(t_k) θ̂ for the free knots, (F, n)
        fixed_before, goal = knots[lo - 1], knots[K - 1]

        def cost(z):
            X = z.reshape(-1, n)
            full = np.vstack([fixed_before, X, goal])
            diff = np.diff(full, axis=0)
            f = d * (0.5 * np.sum(X * X) - np.sum(target * X)) + 0.5 * lam / d * np.sum(diff**2)
            g = d * (X - target) + lam / d * (diff[:-1] - diff[1:])
            return f, g.ravel()

        F = K - 1 - lo
        # velocity limit between consecutive knots: |s| <= v_max Δ for the differences
        # s = D x + offset (s_0 = x_0 − fixed_before, s_k = x_k − x_{k−1}, s_F = goal − x_{F−1})
        D = np.zeros((F + 1, F))
        D[np.arange(F), np.arange(F)] = 1.0
        D[np.arange(1, F + 1), np.arange(F)] = -1.0
        Dn = np.kron(D, np.eye(n))
        offset = np.zeros((F + 1) * n)
        offset[:n] = -fixed_before
        offset[-n:] += goal
        lim = self.v_max * d
        jac = np.vstack([-Dn, Dn])

        def con(z):
            s = Dn @ z + offset
            return np.concatenate([lim - s, lim + s])

        from scipy.optimize import minimize  # (0.2-0.4 s to import: only where Replan plans)

        res = minimize(
            cost, knots[lo:K - 1].ravel(), jac=True, method="SLSQP",
            constraints=[{"type": "ineq", "fun": con, "jac": lambda _z: jac}],
            options={"maxiter": 200, "ftol": 1e-12},
        )
        out = knots.copy()
        out[lo:K - 1] = res.x.reshape(-1, n)
        return out

    def _replan(self, t: float) -> None:
        lo, hi = self._fresh_span
        F, D = self._F[lo:hi], self._fresh[lo:hi]
        self.theta = self.theta + self._alpha * (self.dt * np.einsum("tnm,tn->m", F, D))
        absorbed = self._fresh.copy()
        self._fresh[lo:hi] = 0.0
        self._fresh_span = None
        lead = (self.solve_seconds[-1] if self.solve_seconds else self.latency) + 2 * self.delta
        first_free = int(np.searchsorted(self.knot_times, self.tau + lead, side="right")) + 2
        if first_free >= len(self.knot_times) - 1:
            return  # only the fixed goal is left: nothing to re-plan (θ̂ has still learned)
        start = self.timer() if self.timer is not None else 0.0
        knots = self._solve(self.knots, first_free, self.theta)
        if self.timer is not None:
            took = self.timer() - start
            self.solve_seconds.append(took)
        else:
            took = self.latency
        free_tick = None
        if first_free < len(self.knot_times) - 1:
            free_tick = int(round((self.knot_times[first_free - 2] - self.t0) / self.dt))
        self._pending = (t + took, knots, absorbed, free_tick)
        self._busy_until = t + took

    def _install(self) -> None:
        _, knots, absorbed, free_tick = self._pending
        self._pending = None
        self.knots = knots
        if free_tick is not None:  # the new plan already contains that deformation
            self._defo[free_tick:] -= absorbed[free_tick:]

    # -- the Strategy interface ------------------------------------------------------------
    def step(self, t, x, u_h, dt):
        self._check_inputs(x, u_h)
        if self._pending is not None and t >= self._pending[0]:
            self._install()
        n = self.family.n_joints
        last = len(self._defo) - 2
        i = min(max(int(round((self.tau - self.t0) / self.dt)), 0), last)
        if u_h.any():
            j = min(i + self.N, len(self._defo))
            d = self.mu * np.outer(self._H[: j - i], u_h)
            self._defo[i:j] += d
            self._fresh[i:j] += d
            lo, hi = self._fresh_span or (i, j)
            self._fresh_span = (min(lo, i), max(hi, j))
        if self._fresh_span is not None and t >= self._busy_until:
            self._replan(t)
        w, wd = self.curve.weights(self.tau)
        xi = np.empty(2 * n)
        xi[:n] = w @ self.knots + self._defo[i]
        xi[n:] = wd @ self.knots + (self._defo[i + 1] - self._defo[i]) / self.dt
        self.tau += dt
        return self._track(x, xi), xi

    def trajectory(self, times) -> np.ndarray:
        """Positions of the whole task re-planned for the current θ̂ (fixed start and goal)."""
        knots = self._solve(self.knots, 1)
        return np.array([self.curve.weights(float(t))[0] @ knots for t in np.asarray(times)])
