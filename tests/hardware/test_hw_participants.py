"""Simulated people: the realistic participant's delay, strength, letting go, individuality;
the virtual spring of the browser drag."""

import numpy as np
import pytest

from hardware.participants import RealisticParticipant, Traits, VirtualSpringParticipant
from lqrl.errors import InputError


def _traits(**kw):
    base = dict(delay=0.2, kp=np.full(3, 4.0), kv=np.full(3, 0.0), strength=np.full(3, 1.0),
                engage=0.1, release=0.04, muscle=0.04, noise=0.0, noise_rel=0.0)
    base.update(kw)
    return Traits(**base)


def _drive(p, error_at, seconds=1.0, dt=1e-3, t0=0.0):
    """Feed the participant a robot at rest and a correct point error_at(t) away; torques."""
    out = []
    for k in range(int(seconds / dt)):
        t = t0 + k * dt
        x = np.zeros(6)
        xi_star = np.concatenate([error_at(t), np.zeros(3)])
        out.append(p.torque(t, x, x, xi_star))
    return np.array(out)


def test_reaction_delay_then_a_push_towards_the_correct_point():
    p = RealisticParticipant(traits=_traits())
    u = _drive(p, lambda t: np.array([0.0, 0.2, -0.2]) if t >= 0.1 else np.zeros(3))
    assert np.all(u[:299] == 0.0)  # the step appears at 0.1 s, they react 0.2 s later
    assert u[400, 1] > 0.3 and u[400, 2] < -0.3 and u[400, 0] == 0.0


def test_the_delay_holds_when_ticks_come_faster_than_the_nominal_period():
    # the delay line starts with room for two delays at the nominal period and grows: at a
    # tenth of the period the person still reacts exactly one delay after the step
    for period in (1e-3, 0.1e-3):
        p = RealisticParticipant(traits=_traits(), dt=1e-3)
        u = _drive(p, lambda t: np.array([0.0, 0.2, 0.0]) if t >= 0.1 else np.zeros(3),
                   seconds=0.6, dt=period)
        first = np.flatnonzero(u[:, 1] != 0.0)[0] * period
        assert first == pytest.approx(0.3, abs=1.5 * period)
        assert u[-1, 1] > 0.3


def test_strength_is_limited():
    p = RealisticParticipant(traits=_traits(strength=np.array([0.5, 0.5, 0.2])))
    u = _drive(p, lambda t: np.array([2.0, -2.0, 2.0]))
    np.testing.assert_allclose(u[-1], [0.5, -0.5, 0.2], rtol=1e-6)


def test_they_let_go_once_close_enough_and_take_hold_again_when_far():
    p = RealisticParticipant(traits=_traits())
    far, near = np.array([0.0, 0.3, 0.0]), np.array([0.0, 0.02, 0.0])
    u = _drive(p, lambda t: far if t < 1.0 else near, seconds=2.5)
    assert p.holding is False
    assert abs(u[-1, 1]) < 1e-3  # the torque has faded
    assert u[1150, 1] > 0.5  # still holding during the reaction delay after the change
    u2 = _drive(p, lambda t: far, seconds=1.0, t0=2.5)
    assert p.holding and u2[-1, 1] > 0.5
    # inside the hysteresis band nothing changes
    q = RealisticParticipant(traits=_traits())
    _drive(q, lambda t: np.array([0.0, 0.07, 0.0]))
    assert q.holding is False


def test_individual_differences_come_from_the_seed():
    a, b = Traits.sample(1), Traits.sample(2)
    assert a.delay != b.delay and not np.allclose(a.kp, b.kp)
    again = Traits.sample(1)
    assert again.delay == a.delay and np.array_equal(again.kp, a.kp)
    for seed in range(20):
        tr = Traits.sample(seed)
        assert 0.12 <= tr.delay <= 0.35 and tr.release < tr.engage
        assert np.all(tr.strength > 0) and np.all(tr.kp > 0)


def test_noise_is_seeded_and_present_while_holding():
    def run(seed, trial):
        p = RealisticParticipant(seed=seed)
        p.reset(trial)
        return _drive(p, lambda t: np.array([0.0, 0.3, 0.0]))

    a, b, c = run(5, 0), run(5, 0), run(5, 1)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.std(np.diff(a[600:, 0])) > 0  # PS has no error: what moves it is noise


def test_release_must_be_below_engage():
    with pytest.raises(InputError, match="release"):
        RealisticParticipant(traits=_traits(engage=0.05, release=0.05))


def test_virtual_spring_pulls_towards_the_handle_and_stops_when_released():
    p = VirtualSpringParticipant(k=10.0, b=0.5, max_torque=2.0)
    x = np.array([0.0, 0.1, 0.0, 0.0, 1.0, 0.0])
    assert np.all(p.torque(0.0, x, x, x) == 0.0)  # nobody holds the handle
    p.set_handle([0.05, 0.0, 0.5])
    np.testing.assert_allclose(p.torque(0.0, x, x, x), [0.5, -1.5, 2.0])  # clipped at 2 N·m
    p.set_handle(None)
    assert np.all(p.torque(0.0, x, x, x) == 0.0)
    with pytest.raises(InputError, match="handle"):
        p.set_handle([0.0, np.nan, 0.0])
