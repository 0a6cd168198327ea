"""LQR+L's step over a run of pushes and rests gives the results of the plain numpy formulas
(Eq. 9, 12, written out again here) to the last bits, on a family with a compiled tick and on
one without (``lqrl_tick`` made of the compiled equations): the compiled sums run in index
order, numpy's BLAS in its own (and may fuse multiply-adds), so they may differ by an ulp or so,
never more."""

import numpy as np
import pytest

from lqrl.learning import LearningRule, TimingRule
from lqrl.strategies import LQRLearning
from lqrl.trajectories import WristFamily, stirring


def reference_run(family, theta0, gain, rule, inputs, dt=1e-3):
    theta, tau = np.array(theta0, float), 0.0
    out = []
    for x, u_h in inputs:
        if np.any(u_h != 0):
            J = family.jacobian(theta, tau)
            dtheta = dt * rule.rates(family.n_params) * (
                rule.lambda1 * (u_h @ J[: family.n_joints])
                + rule.lambda2 * (u_h @ J[family.n_joints:])
            )
            r = family.rate_index if rule.timing is not None else None
            if r is not None:
                g = theta[r]
                dg = 0.0 if dtheta[r] == 0 else np.copysign(rule.timing.step, dtheta[r])
                g_new = min(max(g + dg, rule.timing.bounds[0]), rule.timing.bounds[1])
                dtheta[r] = g_new - g
                if g_new != g:
                    tau = tau * g / g_new
            theta = theta + dtheta
        xi = family.state(theta, tau)
        tau += dt
        out.append((gain @ (xi - x), xi, theta.copy()))
    return out


class UncompiledWrist(WristFamily):
    """The wrist family as a family with no compiled LQR+L tick of its own."""


@pytest.mark.parametrize("case", ["stirring", "wrist", "wrist-timing", "uncompiled-timing"])
def test_fast_step_equals_the_plain_formulas_to_rounding(case):
    rng = np.random.default_rng(3)
    if case == "stirring":
        family, theta0 = stirring(), [0.0, 0.3, 0.0, 0.0]
        gain = np.hstack([np.eye(2) * 10, np.eye(2)])
        rule = LearningRule(alpha=0.5)
    else:
        family = UncompiledWrist() if case.startswith("uncompiled") else WristFamily()
        theta0 = [0.2, 0.2, 0.0, 0.0, 0.0, 0.0, 1.0]
        gain = np.hstack([np.diag([6.25, 5.0, 5.0]), np.diag([0.29, 0.25, 0.0625])])
        rule = LearningRule(alpha=1.0, timing=TimingRule() if case.endswith("timing") else None)
    n = family.n_joints
    inputs = []
    for k in range(600):
        u_h = rng.normal(0, 0.5, n) if (k // 100) % 2 else np.zeros(n)
        inputs.append((rng.normal(0, 0.1, 2 * n), u_h))
    expected = reference_run(family, theta0, gain, rule, inputs)
    s = LQRLearning(family, theta0, gain, rule=rule)
    for k, (x, u_h) in enumerate(inputs):
        u_r, xi = s.step(k * 1e-3, x, u_h, 1e-3)
        for got, want in zip((u_r, xi, s.theta), expected[k], strict=True):
            np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-15)

