"""Simulated people: the realistic participant's delayed decisions, lag-free aim, strength,
intermittent corrections, zero torque off the handle, individuality; the virtual spring of the
browser drag; a changed population (the person model's sensitivity analysis)."""

import math

import numpy as np
import pytest

from lqrl.errors import InputError
from person.models import RealisticParticipant, VirtualSpringParticipant
from person.population import POPULATION, Traits, population


def _traits(**kw):
    base = dict(delay=0.2, kp=np.full(3, 4.0), kv=np.full(3, 0.0), strength=np.full(3, 1.0),
                engage=0.1, release=0.04, hold=100.0, pause=0.0, muscle=0.04, noise=0.0,
                noise_rel=0.0)
    base.update(kw)
    return Traits(**base)


def _drive(p, error_at, seconds=1.0, dt=1e-3, t0=0.0, velocity_at=None):
    """Feed the participant a robot at rest and a correct point error_at(t) away; torques."""
    out = []
    for k in range(int(round(seconds / dt))):
        t = t0 + k * dt
        x = np.zeros(6)
        v = np.zeros(3) if velocity_at is None else velocity_at(t)
        xi_star = np.concatenate([error_at(t), v])
        out.append(p.torque(t, x, x, xi_star))
    return np.array(out)


def test_reaction_delay_then_a_push_towards_the_correct_point():
    p = RealisticParticipant(traits=_traits())
    u = _drive(p, lambda t: np.array([0.0, 0.2, -0.2]) if t >= 0.1 else np.zeros(3))
    assert np.all(u[:299] == 0.0)  # the step appears at 0.1 s, they decide 0.2 s later
    assert u[400, 1] > 0.3 and u[400, 2] < -0.3 and u[400, 0] == 0.0


def test_the_push_aims_at_the_target_now_not_where_it_was_a_delay_ago():
    # a target moving at 0.5 rad/s: once holding, the push follows the point shown now (the
    # old model pushed towards ξ*(t − delay), a self-made lag of 0.1 rad here)
    tr = _traits(kp=np.full(3, 10.0), strength=np.full(3, 50.0), muscle=0.001)
    p = RealisticParticipant(traits=tr)
    u = _drive(p, lambda t: np.array([0.0, 0.5 * t, 0.0]), seconds=1.5)
    t = 1.499
    assert u[-1, 1] == pytest.approx(10.0 * 0.5 * t, rel=1e-3)


def test_they_judge_and_push_on_the_error_they_expect_over_their_prediction_horizon():
    # the robot is on the target but the target moves at 1 rad/s: judged by position alone
    # nothing is wrong; predicting 0.2 s ahead they expect 0.2 rad and push kp·0.2
    moving = dict(error_at=lambda t: np.zeros(3), velocity_at=lambda t: np.array([1.0, 0, 0]))
    blind = _drive(RealisticParticipant(traits=_traits(muscle=0.001)), **moving)
    assert np.all(blind == 0.0)
    ahead = RealisticParticipant(traits=_traits(muscle=0.001, predict=0.2))
    u = _drive(ahead, **moving)
    assert np.all(u[:199] == 0.0)  # the decision still waits the delay
    assert u[-1, 0] == pytest.approx(4.0 * 0.2, rel=1e-6) and np.all(u[-1, 1:] == 0.0)
    assert Traits.sample(5).predict == Traits.sample(5).delay  # their horizon is their delay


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


def test_a_hand_off_the_handle_applies_exactly_zero_torque():
    # noisy, strong, slow muscles: the old model's push faded exponentially after letting go
    # (1e-7 ... 1e-18 N·m for seconds), which moved the timing rule's g every tick
    p = RealisticParticipant(traits=_traits(noise=0.05, noise_rel=0.1, muscle=0.2))
    far, near = np.array([0.0, 0.3, 0.0]), np.array([0.0, 0.02, 0.0])
    u = _drive(p, lambda t: far if t < 1.0 else near, seconds=3.0)
    assert u[1150, 1] > 0.5  # still holding during the reaction delay after the change
    released = np.flatnonzero(np.any(u != 0.0, axis=1))[-1] + 1
    assert 1.2 <= released * 1e-3 <= 1.21  # they let go one delay after the error fell
    assert p.holding is False and np.all(u[released:] == 0.0)
    u2 = _drive(p, lambda t: far, seconds=1.0, t0=3.0)
    assert p.holding and u2[-1, 1] > 0.5
    # inside the hysteresis band nothing changes: never taken hold of, never any torque
    q = RealisticParticipant(traits=_traits(noise=0.05))
    assert np.all(_drive(q, lambda t: np.array([0.0, 0.07, 0.0])) == 0.0)
    assert q.holding is False


def test_corrections_are_intermittent_bouts_with_pauses():
    # an error that never goes away: they push for at most ``hold``, let go, wait ``pause``
    p = RealisticParticipant(traits=_traits(hold=0.5, pause=0.3))
    u = _drive(p, lambda t: np.array([0.0, 0.3, 0.0]), seconds=4.0)
    on = np.any(u != 0.0, axis=1)
    starts = np.flatnonzero(np.diff(on.astype(int)) == 1) + 1
    stops = np.flatnonzero(np.diff(on.astype(int)) == -1) + 1
    assert len(starts) >= 4 and len(stops) >= 4
    bouts = (stops[: len(starts)] - starts[: len(stops)]) * 1e-3
    gaps = (starts[1:] - stops[: len(starts) - 1]) * 1e-3
    assert np.all(np.abs(bouts - 0.5) < 0.01) and np.all(gaps >= 0.3 - 1e-3)


def test_individual_differences_come_from_the_seed():
    a, b = Traits.sample(1), Traits.sample(2)
    assert a.delay != b.delay and not np.allclose(a.kp, b.kp)
    again = Traits.sample(1)
    assert again.delay == a.delay and np.array_equal(again.kp, a.kp)
    for seed in range(20):
        tr = Traits.sample(seed)
        assert 0.15 <= tr.delay <= 0.30 and tr.release < tr.engage
        assert np.all(tr.strength > 0) and np.all(tr.kp > 0) and tr.hold > 0 and tr.pause > 0


def test_every_population_parameter_states_its_source_or_that_it_was_calibrated():
    traits = set(Traits.__dataclass_fields__) - {"kv", "engage", "predict"}  # given as ratios
    assert traits | {"kv_over_kp", "engage_over_release", "predict_over_delay"} == set(POPULATION)
    calibrated = {k for k, (_, _, why) in POPULATION.items() if why.startswith("CALIBRATED")}
    assert calibrated == {"kp", "engage_over_release"}
    for name, (_, _, why) in POPULATION.items():
        assert len(why) > 20, name



def test_a_changed_population_holds_the_same_people_with_only_that_trait_moved():
    changed = population({"hold": (2.0, 0.6)})
    assert changed["hold"][:2] == (2.0, 0.6) and changed["hold"][2].startswith("CHANGED")
    assert POPULATION["hold"][:2] == (1.0, 0.3)  # the model itself is untouched
    holds = []
    for seed in range(20):
        a, b = Traits.sample(seed), Traits.sample(seed, changed)
        np.testing.assert_array_equal(a.kp, b.kp)
        assert (a.release, a.pause, a.predict) == (b.release, b.pause, b.predict)
        # the same normal draw, on the changed median and spread
        assert math.log(b.hold / 2.0) == pytest.approx(2.0 * math.log(a.hold / 1.0))
        holds.append(b.hold)
    assert np.median(holds) > 1.3


@pytest.mark.parametrize("change, says", [
    ({"nope": (1.0, 0.1)}, "no trait 'nope'"),
    ({"hold": (0.0, 0.1)}, "hold needs a median > 0"),
    ({"kp": (10.0, -0.1)}, "spread >= 0"),
    ({"delay": (0.4, 0.02)}, r"delay needs a median in \[0.15, 0.3\]"),
    ({"engage_over_release": (1.0, 0.1)}, "engage_over_release needs a median > 1"),
    ({"strength": (float("nan"), 0.1)}, "strength needs"),
])
def test_a_population_change_that_makes_no_person_is_refused(change, says):
    with pytest.raises(InputError, match=says):
        population(change)
    assert population({"predict_over_delay": (0.0, 0.0)})["predict_over_delay"][0] == 0.0

def test_noise_is_seeded_and_present_while_holding():
    def run(seed, trial):
        p = RealisticParticipant(seed=seed)
        p.reset(trial)
        return _drive(p, lambda t: np.array([0.0, 0.3, 0.0]))

    a, b, c = run(5, 0), run(5, 0), run(5, 1)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    held = np.any(a != 0.0, axis=1)
    assert np.std(np.diff(a[held, 0])) > 0  # PS has no error: what moves it is noise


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
        p.set_handle([0.0, np.inf, 0.0])
