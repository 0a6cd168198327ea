"""Every compiled kernel of hardware/ computes its equation of record: both run on random
inputs (random models too: a lab's centres of mass off the axes; readings with NaN and inf)
and agree to rounding."""

import importlib

import numpy as np
import pytest

from hardware import _compiled as kernels
from hardware._compiled import TWIN_READING, TWIN_VARS
from hardware.robots import wrist_model as wm
from hardware.robots.twin import OpenWristTwin, control_period, encoder_reading
from hardware.safety import checks as safety_checks
from lqrl.layouts import flat_layout, named
from person import kernel as person_kernel

RNG = np.random.default_rng(20261215)


def _random_model():
    base = wm.WristModel()
    return wm.WristModel(mass=tuple(np.asarray(base.mass) * RNG.uniform(0.7, 1.3, 3)),
                         com=tuple(map(tuple, RNG.uniform(-0.06, 0.06, (3, 3)))),
                         inertia=tuple(map(tuple, RNG.uniform(1e-5, 3e-3, (3, 3)))),
                         gravity=9.81)


def _full(m6):
    m11, m22, m33, m12, m13, m23 = m6
    return np.array([[m11, m12, m13], [m12, m22, m23], [m13, m23, m33]])


def test_dynamics_is_the_mass_matrix_and_bias_of_the_model():
    for model in [wm.WristModel()] + [_random_model() for _ in range(20)]:
        p = model.params()
        for _ in range(10):
            q, v = RNG.uniform(-1.5, 1.5, 3), RNG.uniform(-6, 6, 3)
            M, bias = kernels.dynamics(p, *q, *v)
            np.testing.assert_allclose(_full(M), wm.mass_matrix(model, q), rtol=1e-12,
                                       atol=1e-17)
            np.testing.assert_allclose(bias, wm.bias(model, q, v), rtol=1e-11, atol=1e-14)


def test_gravity_torque_is_the_models():
    for model in [wm.WristModel()] + [_random_model() for _ in range(20)]:
        q = RNG.uniform(-1.5, 1.5, 3)
        np.testing.assert_allclose(kernels.gravity_torque(model.params(), *q),
                                   wm.gravity_torque(model, q), rtol=1e-12, atol=1e-15)


def _random_twin():
    tw = OpenWristTwin(model=_random_model(), substeps=int(RNG.integers(1, 4)))
    v = named(tw._w, TWIN_VARS)
    v["x"] = np.concatenate((RNG.uniform(-1.6, 1.6, 3), RNG.uniform(-4, 4, 3)))  # some beyond
    v["i2t"] = RNG.uniform(0.0, 1.5, 3)  # a stop, some with the i²t budget used
    v["cmd"], v["ext"] = RNG.uniform(-6, 6, 3), RNG.uniform(-2, 2, 3)
    return tw, v


def test_advance_is_one_control_period():
    for _ in range(200):
        tw, v = _random_twin()
        dt = float(RNG.choice([1e-3, 1e-3, 4.5e-3]))  # a late tick now and then
        expected = control_period(tw.model, tw.params, v.copy(), dt, tw.dt, tw.substeps,
                                  tw.i2t_time_constant)
        tw.advance(dt)
        for field, value in expected.items():
            np.testing.assert_allclose(v[field], value, rtol=1e-9, atol=1e-12, err_msg=field)


def test_read_is_the_encoder_reading():
    for _ in range(200):
        tw, v = _random_twin()
        out = np.empty(flat_layout(TWIN_READING).size)
        kernels.read(tw._w, tw._p, out)
        got, expected = named(out, TWIN_READING), encoder_reading(tw.params["res"], v, tw.model)
        np.testing.assert_array_equal(got["x"], expected["x"])  # whole counts, the same ones
        np.testing.assert_allclose(got["g"], expected["g"], rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(got["tau_h"], expected["tau_h"])


def _sometimes_bad(values, rng):
    """The values, one of them NaN or ±inf now and then."""
    if rng.random() < 0.15:
        values[rng.integers(len(values))] = rng.choice([np.nan, np.inf, -np.inf])
    return values


def test_reading_fault_is_the_supervisors_reading_check():
    codes = set()
    for _ in range(2000):
        n = int(RNG.integers(2, 4))
        q, qd = _sometimes_bad(RNG.uniform(-2, 2, n), RNG), _sometimes_bad(RNG.normal(0, 4, n), RNG)
        tau_h = _sometimes_bad(RNG.normal(0, 1, n), RNG) if RNG.random() < 0.8 else np.empty(0)
        prev = q + RNG.normal(0, 0.01, n) if RNG.random() < 0.8 else np.empty(0)
        elapsed, rate, floor = RNG.uniform(0, 2e-3), RNG.uniform(5, 10, n), 1e-3
        lo, hi, qd_max = -RNG.uniform(1, 2, n), RNG.uniform(1, 2, n), RNG.uniform(4, 10, n)
        joint = np.zeros(1, np.int64)
        bounds = np.array([{"lo": lo, "hi": hi, "qd_max": qd_max, "jump_rate": rate}[row]
                           for row in kernels.BOUND_ROWS])
        got = kernels.reading_fault(np.concatenate((q, qd)), tau_h, prev, elapsed, bounds, floor,
                                    joint)
        expected = safety_checks.reading_fault(q, qd, tau_h, prev, elapsed, rate, floor, lo, hi,
                                               qd_max)
        assert (got, int(joint[0])) == expected
        codes.add(got)
    P = safety_checks.Problem
    assert codes == set(P) - {P.TORQUE_NOT_FINITE, P.CLAMPED, P.STALLED, P.HEARTBEAT_LOST}


def test_clamp_is_the_supervisors_torque_clamp():
    codes = set()
    for _ in range(500):
        tau, tau_max = _sometimes_bad(RNG.normal(0, 4, 3), RNG), RNG.uniform(1, 6, 3)
        out = np.zeros(3)
        got = kernels.clamp(tau, tau_max, out)
        expected, clamped = safety_checks.clamp(tau, tau_max)
        assert got == expected
        if got == safety_checks.Problem.CLAMPED:
            np.testing.assert_array_equal(out, clamped)
        codes.add(got)
    assert len(codes) == 3


def test_realistic_torque_is_the_persons_push():
    from person.kernel import Need
    from person.models import RealisticParticipant, realistic_push
    from person.population import Traits

    outcomes = set()
    for k in range(300):
        n = int(RNG.integers(2, 4))
        base = Traits.sample(k)
        traits = Traits(base.delay, base.kp[:n], base.kv[:n], base.strength[:n], base.engage,
                        base.release, base.hold, base.pause, base.muscle, base.noise,
                        base.noise_rel, base.predict)
        person = RealisticParticipant(seed=k, traits=traits)
        t = 0.0
        for _ in range(int(RNG.integers(0, 400))):  # a history: ring, holding, lag, draws
            t += 1e-3
            xs = RNG.normal(0, 0.3, 2 * n)
            person.torque(t, RNG.normal(0, 0.3, 2 * n), xs, xs)
        args = [t + 1e-3, RNG.normal(0, 0.3, 2 * n), RNG.normal(0, 0.3, 2 * n), person._seen,
                person._state, person._clock, person._p, person._gains, person._lag,
                person._draws]
        if RNG.random() < 0.1:  # the draws used up
            args[9] = np.zeros((0, n))
        elif RNG.random() < 0.1:  # the ring full
            args[4] = args[4].copy()
            args[4][person_kernel.COUNTER.count] = len(args[3])
        mine = [a.copy() if isinstance(a, np.ndarray) else a for a in args] + [np.zeros(n)]
        ref = [a.copy() if isinstance(a, np.ndarray) else a for a in args] + [np.zeros(n)]
        got, expected = person_kernel.realistic_torque(*mine), realistic_push(*ref)
        assert got == expected
        for a, b in zip(mine, ref, strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15)
        outcomes.add((int(got), bool(person._state[person_kernel.COUNTER.holding])))
    assert {o for o, _ in outcomes} == set(Need) and {h for _, h in outcomes} == {0, 1}


def test_estimate_is_the_filter_and_deadband_of_record():
    from hardware.control.estimator import HumanTorqueEstimator, estimate

    for _ in range(50):
        est = HumanTorqueEstimator(dt=1e-3, cutoff=float(RNG.uniform(5, 200)),
                                   deadband=RNG.uniform(0, 0.5, 3), order=int(RNG.integers(1, 5)))
        z_ref = RNG.normal(size=est._z.shape)
        est._z[:] = z_ref
        for _ in range(40):
            tau = RNG.normal(0, 2, 3)
            tau[RNG.random(3) < 0.05] = RNG.choice([np.nan, np.inf, -np.inf, 0.0])
            f_ref, u_ref = np.empty(3), np.empty(3)
            with np.errstate(invalid="ignore"):  # inf - inf: NaN, as in the kernel
                estimate(est.b, est.a, z_ref, tau, est.deadband, f_ref, u_ref)
            u_h = est.update(tau)
            # the same scalar operations in the same order: equal here; a compiler that fused a
            # multiply-add elsewhere could round the last bit differently, so within 1e-13
            for got, ref in ((est.filtered, f_ref), (u_h, u_ref), (est._z, z_ref)):
                np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-15)
            if not np.all(np.isfinite(z_ref)):
                break


def test_follow_limits_is_the_recovery_of_record():
    outcomes = set()
    for _ in range(2000):
        q_lo, q_hi = -RNG.uniform(0.8, 1.2, 3), RNG.uniform(0.8, 1.2, 3)
        lo, hi = q_lo - RNG.uniform(0, 0.3, 3), q_hi + RNG.uniform(0, 0.3, 3)
        q = RNG.uniform(-1.5, 1.5, 3)
        tol = float(RNG.uniform(0.01, 0.05))
        bounds = np.array([lo, hi, np.ones(3), np.ones(3)])
        still = kernels.follow_limits(bounds, np.array([q_lo, q_hi]), q, tol)
        lo_ref, hi_ref, still_ref = safety_checks.follow_limits(lo, hi, q_lo, q_hi, q, tol)
        np.testing.assert_array_equal(bounds[:2], [lo_ref, hi_ref])
        assert still == still_ref
        outcomes.add(still)
    assert outcomes == {True, False}


def test_spring_torque_is_the_hand_on_its_spring():
    from person.kernel import SPRING_ROWS
    from person.models import spring_push

    clipped = held = 0
    for _ in range(2000):
        parts = {"handle": RNG.uniform(-1, 1, 3), "k": RNG.uniform(1, 20, 3),
                 "b": RNG.uniform(0, 1, 3), "max_torque": RNG.uniform(0.5, 3, 3)}
        parts["handle"][RNG.random(3) < 0.3] = np.nan
        x = RNG.normal(0, 0.5, 6)
        out = np.empty(3)
        person_kernel.spring_torque(np.array([parts[r] for r in SPRING_ROWS]), x, out)
        ref = spring_push(parts["handle"], parts["k"], parts["b"], parts["max_torque"], x)
        # the same elementwise operations, each correctly rounded (numba without fast-math):
        # equal on any machine, as the compiled tick's test against the Python tick needs
        np.testing.assert_array_equal(out, ref)
        clipped += int(np.sum(np.abs(ref) == parts["max_torque"]))
        held += int(np.sum(ref != 0))
    assert clipped and held


COVERED = {"estimate": test_estimate_is_the_filter_and_deadband_of_record,
           "dynamics": test_dynamics_is_the_mass_matrix_and_bias_of_the_model,
           "gravity_torque": test_gravity_torque_is_the_models,
           "advance": test_advance_is_one_control_period,
           "read": test_read_is_the_encoder_reading,
           "reading_fault": test_reading_fault_is_the_supervisors_reading_check,
           "clamp": test_clamp_is_the_supervisors_torque_clamp,
           "realistic_torque": test_realistic_torque_is_the_persons_push,
           "follow_limits": test_follow_limits_is_the_recovery_of_record,
           "spring_torque": test_spring_torque_is_the_hand_on_its_spring}


#: every registered kernel of hardware/ and person/ with the equations of record it computes
REFERENCES = {**kernels.REFERENCES, **person_kernel.REFERENCES}


@pytest.mark.parametrize("name", sorted(REFERENCES))
def test_every_kernel_has_a_reference_and_a_test_against_it(name):
    assert name in COVERED, f"kernel {name}: add a test against its reference here"
    for ref in REFERENCES[name]:
        module, function = ref.split(":")
        assert callable(getattr(importlib.import_module(module), function))
