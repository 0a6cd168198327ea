"""Waypoints as trajectory parameters: the local case of Section 5.3.

θ holds the joint positions at fixed times t_0 < … < t_{K−1} (θ[j·K + k] = joint j at t_k), and
ξ(θ, t) is the C¹ cubic Hermite curve through them with Catmull-Rom tangents
m_k = (p_{k+1} − p_{k−1}) / (t_{k+1} − t_{k−1}) and zero velocity at the first and last waypoint.
The curve is linear in θ, so this is a linear-regression family (Eq. 10) whose basis functions are
local: waypoint k shapes only the curve on [t_{k−2}, t_{k+2}]. Learning with Eq. 9 then moves the
nearby waypoints in the direction of the push, a local trajectory modification. Before t_0 and
after t_{K−1} the curve rests at the first and last waypoint.
"""

from __future__ import annotations

import bisect

import numpy as np

from lqrl.errors import InputError
from lqrl.trajectories import LinearRegression


class Waypoints(LinearRegression):
    """ξ(θ, t) = Φ(t) θ through waypoints at ``times`` for ``n_joints`` joints."""

    def __init__(self, times, n_joints: int):
        times = np.asarray(times, dtype=float)
        if times.ndim != 1 or times.size < 2 or np.any(np.diff(times) <= 0):
            raise InputError("waypoints: need at least two strictly increasing times")
        if n_joints < 1:
            raise InputError("waypoints: n_joints must be >= 1")
        self.times = times
        self._t = times.tolist()
        K = times.size
        self.n_waypoints = K
        # tangents as a linear map of the waypoints: m = T p (zero at both ends)
        T = np.zeros((K, K))
        for k in range(1, K - 1):
            span = times[k + 1] - times[k - 1]
            T[k, k + 1], T[k, k - 1] = 1.0 / span, -1.0 / span
        self._tangent = T
        super().__init__(self._basis, n_joints=n_joints, n_params=n_joints * K)

    def weights(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Position and velocity weights over the K waypoints at time t (each shape (K,))."""
        K = self.n_waypoints
        w, wd = np.zeros(K), np.zeros(K)
        if t <= self._t[0]:
            w[0] = 1.0
            return w, wd
        if t >= self._t[-1]:
            w[-1] = 1.0
            return w, wd
        k = bisect.bisect_right(self._t, t) - 1
        t0, t1 = self._t[k], self._t[k + 1]
        h = t1 - t0
        u = (t - t0) / h
        u2, u3 = u * u, u * u * u
        h00, h10, h01, h11 = 2 * u3 - 3 * u2 + 1, u3 - 2 * u2 + u, -2 * u3 + 3 * u2, u3 - u2
        d00, d10, d01, d11 = 6 * u2 - 6 * u, 3 * u2 - 4 * u + 1, -6 * u2 + 6 * u, 3 * u2 - 2 * u
        Tk, Tk1 = self._tangent[k], self._tangent[k + 1]
        w += h10 * h * Tk + h11 * h * Tk1
        w[k] += h00
        w[k + 1] += h01
        wd += d10 * Tk + d11 * Tk1
        wd[k] += d00 / h
        wd[k + 1] += d01 / h
        return w, wd

    def _basis(self, t: float) -> np.ndarray:
        n, K = self.n_joints, self.n_waypoints
        w, wd = self.weights(float(t))
        Phi = np.zeros((2 * n, n * K))
        for j in range(n):
            Phi[j, j * K:(j + 1) * K] = w
            Phi[n + j, j * K:(j + 1) * K] = wd
        return Phi

    def through(self, points) -> np.ndarray:
        """θ for waypoint positions ``points`` of shape (K, n_joints)."""
        points = np.asarray(points, dtype=float)
        if points.shape != (self.n_waypoints, self.n_joints):
            raise InputError(
                f"waypoints: expected {self.n_waypoints} x {self.n_joints} points, got "
                f"{points.shape}"
            )
        return points.T.reshape(-1).copy()
