"""Feature-weight trajectories for the kitchen task (Sections 5.3, 6.2-6.3): θ weighs features
of the hand's position (distance to the stove, distance to the person) and each feature's
gradient shapes the trajectory.

A feature φ_k(p) is a smooth function of the hand's position p = fk(q). Its *shape* along a
nominal movement y0(t) is the displacement that moves the movement up the feature's gradient,

    δ_k(t) = w(t) J(y0)ᵀ (I − v̂ v̂ᵀ) ∇_p φ_k(fk(y0)) / max_t ‖·‖,   w(t) = sin²(π t / T) on
    [0, T], 0 after

(J the arm's Jacobian, v̂ the hand's direction of motion; w holds the pick and place positions,
the task's fixed start and goal; the scale makes θ_k = 1 a bend of 1 rad at its peak,
joint-space norm). δ_k is the functional gradient of ∫φ_k(fk(q(t))) dt at y0 with its component
along the motion removed, as CHOMP does for its obstacle cost (Zucker et al., IJRR 2013: the
along-path part would only retime the movement): the first step of a trajectory optimisation
that trades the nominal movement for the weighted features (as Bajcsy et al.'s Replan does),
taken once instead of re-solved.

The trajectory is a DMP (``lqrl.dmp.DMP``, the family Section 6.2 names) whose forcing weights
are W(θ) = Σ_k θ_k C_k, where C_k are the weights that make the DMP follow y0 + δ_k (its
imitation fit ``DMP.weights_for``, minus the fit of y0 itself, so that C_k is linear in δ_k).
The DMP's state is affine in its weights, hence in θ:

    ξ(θ, t) = ξ_DMP(W(θ), t),    ∂ξ/∂θ = (∂ξ_DMP/∂W)(t) · C     (C = [C_1 … C_m])

the Jacobian being Eq. 11's integrated forcing term carried through the chain rule; Eq. 9 then
learns the feature weights directly.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from hardware.robots.arm import PlanarArm
from lqrl.dmp import DMP
from lqrl.trajectories import Trajectory


def ranged_distance(centre, reach: float) -> Callable[[np.ndarray], tuple[float, np.ndarray]]:
    """The feature "distance of the hand p to ``centre``, felt within ``reach``" (m):
    φ(p) = reach · tanh(‖p − centre‖ / reach), which is the distance near the centre and levels
    off beyond ``reach``. Returns p ↦ (φ(p), ∇_p φ(p)), ∇_p φ = sech²(d / reach) (p − c) / d."""
    centre = np.asarray(centre, dtype=float)

    def feature(p):
        diff = np.asarray(p, dtype=float) - centre
        d = float(np.linalg.norm(diff))
        grad = diff / d / np.cosh(d / reach) ** 2 if d > 0 else np.zeros_like(diff)
        return reach * np.tanh(d / reach), grad

    return feature


def feature_shape(arm: PlanarArm, feature, nominal: np.ndarray, times: np.ndarray,
                  duration: float) -> np.ndarray:
    """δ_k(t) at ``times`` (module docstring) of ``feature`` (p ↦ (φ, ∇_p φ)) along the joint
    path ``nominal`` (len(times) × n) of a movement ``duration`` s long; peak joint-space norm
    1 rad."""
    times = np.asarray(times, dtype=float)
    hand = arm.fk(nominal)
    v = np.gradient(hand, times, axis=0)
    speed = np.linalg.norm(v, axis=1, keepdims=True)
    v_hat = np.divide(v, speed, out=np.zeros_like(v), where=speed > 0)
    grad = []
    for q, p, u in zip(nominal, hand, v_hat, strict=True):
        g = feature(p)[1]
        grad.append(arm.jacobian(q).T @ (g - u * (u @ g)))
    window = np.where(times <= duration, np.sin(np.pi * np.clip(times / duration, 0, 1)) ** 2, 0)
    shape = window[:, None] * np.array(grad)
    return shape / np.max(np.linalg.norm(shape, axis=1))


class WeightedFeatures(Trajectory):
    """ξ(θ, t) = ξ_DMP(Σ_k θ_k C_k, t): a DMP whose forcing weights are set by feature weights θ
    (module docstring). ``columns`` is C, the DMP's weights per unit of each feature
    (dmp.n_params × m); ``names`` the features' names."""

    rate_index = None

    def __init__(self, dmp: DMP, columns: np.ndarray, names: Sequence[str]):
        self.dmp = dmp
        self.columns = np.asarray(columns, dtype=float)
        if self.columns.shape != (dmp.n_params, len(names)):
            raise ValueError(f"WeightedFeatures: columns must be {dmp.n_params} x {len(names)}")
        self.names = tuple(names)
        self.n_joints = dmp.n_joints
        self.n_params = len(self.names)

    @classmethod
    def fit(cls, dmp: DMP, shapes: dict[str, np.ndarray], times: np.ndarray) -> WeightedFeatures:
        """The family whose θ_k = 1 moves ``dmp``'s unforced movement by ``shapes[k]`` (each
        len(times) × n, rad), as the DMP's imitation fit renders it."""
        nominal = dmp.sample(np.zeros(dmp.n_params), times)[:, : dmp.n_joints]
        offset = dmp.weights_for(nominal, times)
        columns = [dmp.weights_for(nominal + s, times) - offset for s in shapes.values()]
        return cls(dmp, np.column_stack(columns), list(shapes))

    def weights(self, theta) -> np.ndarray:
        """The DMP's forcing weights W(θ) = C θ."""
        return self.columns @ np.asarray(theta, dtype=float)

    def state(self, theta, t):
        return self.dmp.state(self.weights(theta), t)

    def jacobian(self, theta, t):
        """∂ξ/∂θ = (∂ξ_DMP/∂W)(t) C (Eq. 11 through the chain rule; independent of θ)."""
        return self.dmp.jacobian(None, t) @ self.columns

    def sample(self, theta, times):
        return self.dmp.sample(self.weights(theta), times)
