"""Helpers shared by the lqrl tests (a module of its own: conftest is not importable by name)."""

import numpy as np


def numeric_jacobian(family, theta, t, h=1e-6):
    """∂ξ/∂θ by central differences, to check a family's analytic Jacobian."""
    J = np.zeros((2 * family.n_joints, family.n_params))
    for i in range(family.n_params):
        d = np.zeros(family.n_params)
        d[i] = h
        J[:, i] = (family.state(theta + d, t) - family.state(theta - d, t)) / (2 * h)
    return J
