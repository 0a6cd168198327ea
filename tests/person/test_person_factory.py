"""``person.models.make_participant``: the one place a simulated person is made by name."""

import dataclasses

import numpy as np
import pytest

from lqrl.errors import InputError
from person.models import RealisticParticipant, VirtualSpringParticipant, make_participant
from person.population import Traits, population


def test_none_and_spring():
    assert make_participant("none", seed=1, dt=1e-3) is None
    assert isinstance(make_participant("spring", seed=1, dt=1e-3), VirtualSpringParticipant)


def test_realistic_is_the_seeded_person_of_the_population_given():
    person = make_participant("realistic", seed=7, dt=2e-3)
    default = RealisticParticipant(seed=7, dt=2e-3)
    assert isinstance(person, RealisticParticipant) and person.dt == 2e-3
    for field in dataclasses.fields(Traits):
        np.testing.assert_array_equal(getattr(person.traits, field.name),
                                      getattr(default.traits, field.name))
    slower = make_participant("realistic", seed=7, dt=2e-3, person=(("delay", (0.29, 0.0)),))
    assert slower.traits.delay == pytest.approx(0.29)
    expected = Traits.sample(7, population({"delay": (0.29, 0.0)}))
    np.testing.assert_array_equal(slower.traits.kp, expected.kp)


def test_an_unknown_participant_is_one_line():
    with pytest.raises(InputError) as info:
        make_participant("robot", seed=0, dt=1e-3)
    assert str(info.value) == ("unknown participant 'robot'; choose 'spring', 'realistic' or "
                               "'none'")
