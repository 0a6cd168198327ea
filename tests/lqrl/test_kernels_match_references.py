"""Every compiled kernel of lqrl/_compiled.py is registered against its NumPy reference (the
``KERNELS`` dicts beside the references), and both give the same results on random inputs, to
rounding: the kernels' sums run in index order, NumPy's BLAS in its own."""

import importlib
import math
from functools import partial

import numpy as np
import pytest

from lqrl import _compiled
from lqrl.layouts import PARAMETER, RULE, SHARE
from lqrl.strategies.deform import deformation_shape
from lqrl.strategies.lqr_learning import lqrl_tick
from lqrl.trajectories import WristFamily

MODULES = ("lqrl.learning", "lqrl.lqr", "lqrl.trajectories", "lqrl.strategies.base",
           "lqrl.strategies.share", "lqrl.strategies.deform", "lqrl.strategies.lqr_learning")
#: helpers that only other kernels call, and what stands for them: GoTo's set point
#: (``hardware.control.motion``, not a strategy of lqrl/) is tested inside ``strategy_step``
#: against ``GoTo.step`` (tests/hardware/test_hw_compiled_tick.py)
HELPERS = {"_pushing", "goto_point"}
TOL = dict(rtol=1e-12, atol=1e-14)


def _registered():
    out = {}
    for name in MODULES:
        for reference, kernel in importlib.import_module(name).KERNELS.items():
            out[kernel.__name__] = (reference, kernel)
    return out


def test_every_kernel_is_registered_against_a_reference():
    kernels = {name for name, obj in vars(_compiled).items()
               if callable(obj) and getattr(obj, "__module__", None) == _compiled.__name__
               and not name.startswith("_kernel")}
    assert kernels - HELPERS == set(_registered())


def _rule(rng, m, timed=None, sparse=0, lambda2=None):
    params = np.zeros(m, dtype=PARAMETER)
    params["alpha"] = rng.uniform(0, 2, m)
    params["lower"] = rng.uniform(-2, -0.5, m)
    params["upper"] = rng.uniform(0.5, 2.5, m)
    if timed is not None:
        params["timed"][timed] = True
    rule = np.array([(rng.uniform(0, 2), rng.uniform(0, 1) if lambda2 is None else lambda2,
                      sparse, 0.002, 0.1, 2.0)], dtype=RULE)
    for a in (params, rule):
        a.setflags(write=False)
    return params, rule


def _wrist_theta(rng):
    theta = rng.uniform(-0.5, 0.5, 7)
    theta[6] = rng.uniform(0.3, 1.8)
    return theta


@pytest.mark.parametrize("seed", range(20))
@pytest.mark.parametrize("options", ["plain", "sparse", "timed", "lambda2=0"])
def test_eq9(seed, options):
    rng = np.random.default_rng(seed)
    n, m = 3, 7
    J, u_h, theta = rng.normal(size=(2 * n, m)), rng.normal(size=n), rng.uniform(-1, 2, m)
    theta[6] = rng.uniform(0.2, 1.9)
    params, rule = _rule(rng, m, timed=6 if options == "timed" else None,
                         sparse=3 if options == "sparse" else 0,
                         lambda2=0.0 if options == "lambda2=0" else None)
    tau, dt = rng.uniform(0, 30), 1e-2
    want, got = np.empty(m), np.empty(m)
    ref, kernel = _registered()["eq9"]
    assert kernel(J, u_h, theta, tau, dt, params, rule, got) == pytest.approx(
        ref(J, u_h, theta, tau, dt, params, rule, want), rel=1e-14)
    np.testing.assert_allclose(got, want, **TOL)


@pytest.mark.parametrize("seed", range(10))
def test_eq12_and_input_problem(seed):
    rng = np.random.default_rng(seed)
    K, xi, x, scale = rng.normal(size=(3, 6)), rng.normal(size=6), rng.normal(size=6), rng.random()
    want, got = np.empty(3), np.empty(3)
    registered = _registered()
    registered["eq12"][0](K, xi, x, scale, want)
    registered["eq12"][1](K, xi, x, scale, got)
    np.testing.assert_allclose(got, want, **TOL)
    ref, kernel = registered["input_problem"]
    for x_, u_h in ((x, xi[:3]), (x[:5], xi[:3]), (x, xi[:2]), (np.where(x > 0, np.nan, x), xi[:3]),
                    (x, np.array([0.0, math.inf, 0.0]))):
        assert kernel(x_, u_h, 3) == ref(x_, u_h, 3)


@pytest.mark.parametrize("seed", range(10))
def test_family_kernels(seed):
    rng = np.random.default_rng(seed)
    registered = _registered()
    theta, t = _wrist_theta(rng), rng.uniform(0, 35)
    for name, shape in (("wrist_state", (6,)), ("wrist_jacobian", (6, 7))):
        ref, kernel = registered[name]
        got = np.zeros(shape)
        kernel(theta, t, got)
        np.testing.assert_allclose(got, ref(theta, t), **TOL)
    times = rng.uniform(0, 35, 5)
    ref, kernel = registered["wrist_states"]
    got = np.empty((5, 6))
    kernel(theta, times, got)
    np.testing.assert_allclose(got, ref(theta, times), **TOL)
    ref, kernel = registered["stirring_basis"]
    got = np.zeros((4, 4))
    kernel(t, got)
    np.testing.assert_allclose(got, ref(t), **TOL)


@pytest.mark.parametrize("seed", range(10))
@pytest.mark.parametrize("family_type", [WristFamily, "stirring"])
def test_lqrl_ticks(seed, family_type):
    from lqrl.strategies.lqr_learning import KERNELS
    from lqrl.trajectories import Stirring

    family = WristFamily() if family_type is WristFamily else Stirring()
    kernel = KERNELS[type(family)]
    ref = partial(lqrl_tick, family.state, family.jacobian)
    rng = np.random.default_rng(seed)
    n, m = family.n_joints, family.n_params
    theta = _wrist_theta(rng) if m == 7 else rng.uniform(-0.5, 0.5, m)
    params, rule = _rule(rng, m, timed=family.rate_index)
    K = rng.normal(size=(n, 2 * n))
    for u_h in (rng.normal(size=n), np.zeros(n), np.full(n, np.nan)):
        x, tau = rng.normal(size=2 * n), rng.uniform(0, 30)
        outs = [(np.empty(m), np.empty(2 * n), np.empty(n)) for _ in range(2)]
        taus = [f(u_h, x, K, params, rule, theta, tau, 1e-2, *out)
                for f, out in zip((ref, kernel), outs, strict=True)]
        if np.isnan(u_h).any():
            assert np.isnan(taus).all()
            continue
        assert taus[1] == pytest.approx(taus[0], rel=1e-14)
        for want, got in zip(*outs, strict=True):
            np.testing.assert_allclose(got, want, **TOL)


@pytest.mark.parametrize("seed", range(10))
def test_share_tick(seed):
    rng = np.random.default_rng(seed)
    ref, kernel = _registered()["share_tick"]
    K, xi, x = rng.normal(size=(3, 6)), rng.normal(size=6), rng.normal(size=6)
    state = np.array([(0.01**2, 1.0, 2.5, rng.uniform(-1, 3), rng.random())], dtype=SHARE)
    states = [state.copy(), state.copy()]
    for t, u_h in ((3.0, rng.normal(0, 0.005, 3)), (3.5, np.zeros(3)), (4.2, np.full(3, 0.1)),
                   (6.0, np.zeros(3)), (7.0, np.full(3, np.inf))):
        outs = [np.zeros(3), np.zeros(3)]
        oks = [f(K, xi, x, u_h, t, s, out)
               for f, s, out in zip((ref, kernel), states, outs, strict=True)]
        assert oks[0] == oks[1]
        np.testing.assert_allclose(outs[1], outs[0], **TOL)
        np.testing.assert_array_equal(states[1], states[0])


@pytest.mark.parametrize("seed", range(5))
def test_deform_tick(seed):
    rng = np.random.default_rng(seed)
    ref, kernel = _registered()["deform_tick"]
    n, N, dt = 3, 20, 1e-3
    H = deformation_shape(N)
    K = rng.normal(size=(n, 2 * n))
    buffer = rng.normal(size=(n, 2 * N))
    buffers = [buffer.copy(), buffer.copy()]
    starts = [0, 0]
    for k in range(3 * N):  # through two compactions of the buffer
        u_h = rng.normal(size=n) if k % 3 else np.zeros(n)
        x, new_point = rng.normal(size=2 * n), rng.normal(size=2 * n)
        outs = [(np.empty(2 * n), np.empty(n)) for _ in range(2)]
        starts = [f(b, s, H, u_h, 1e-3, dt, new_point, K, x, *out)
                  for f, b, s, out in zip((ref, kernel), buffers, starts, outs, strict=True)]
        assert starts[0] == starts[1]
        np.testing.assert_allclose(buffers[1], buffers[0], **TOL)
        for want, got in zip(*outs, strict=True):
            np.testing.assert_allclose(got, want, **TOL)
    assert kernel(buffers[1], starts[1], H, np.full(n, np.nan), 1e-3, dt, new_point, K, x,
                  *outs[1]) == ref(buffers[0], starts[0], H, np.full(n, np.nan), 1e-3, dt,
                                   new_point, K, x, *outs[0]) == -1
