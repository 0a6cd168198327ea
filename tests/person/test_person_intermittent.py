import numpy as np
import pytest

from lqrl.errors import InputError
from person.models import IdealParticipant, Intermittent


def test_intermittent_person_starts_above_and_lets_go_below_thresholds():
    p = Intermittent(IdealParticipant(kp=10.0), start=0.5, stop=0.1)
    x = np.zeros(2)
    star = np.zeros(2)
    out = []
    for e in (0.03, 0.06, 0.03, 0.011, 0.009, 0.03, 0.06):  # error → torque 10 e
        out.append(float(p.torque(0.0, x, np.array([0.0, 0.0]), star + [e, 0.0])[0]))
    # 0.3 N·m: not yet; 0.6: starts; 0.3 and 0.11: keeps pushing; 0.09: lets go; 0.3: waits
    assert out == [0.0, 0.6, 0.3, pytest.approx(0.11), 0.0, 0.0, 0.6]
    p.reset()
    assert not p.pushing


def test_intermittent_refuses_thresholds_in_the_wrong_order():
    with pytest.raises(InputError):
        Intermittent(IdealParticipant(kp=1.0), start=0.1, stop=0.5)
