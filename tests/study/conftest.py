"""Small, fast protocols and study files for the study tests."""

import numpy as np
import pytest
from st_helpers import tiny_dict, to_toml

from hardware.robots.sim import LinearJoints
from person.models import ActualParticipant
from study.protocol import parse_protocol
from study.session import InProcessRunner
from study.store import Store


@pytest.fixture
def tiny_protocol():
    return parse_protocol(tiny_dict(), "tiny")


@pytest.fixture
def study(tmp_path, tiny_protocol):
    store = Store(tmp_path / "study.sqlite", create=True, protocol=tiny_protocol, durable=False)
    yield store
    store.close()


@pytest.fixture
def runner(tiny_protocol):
    p = tiny_protocol
    return InProcessRunner(lambda: LinearJoints(p.inertia, p.damping),
                           ActualParticipant(np.ones(3)))


@pytest.fixture
def tiny_toml(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(to_toml(tiny_dict()))
    return path
