"""Small, fast protocols and study files for the study tests."""

import copy
import tomllib

import numpy as np
import pytest

from hardware.participants import ActualParticipant
from hardware.sim import LinearJoints
from study.protocol import PAPER, parse_protocol
from study.session import InProcessRunner
from study.store import Store


def paper_dict():
    return tomllib.loads(PAPER.read_text())


def tiny_dict(duration=0.3, ramp=0.1):
    raw = copy.deepcopy(paper_dict())
    raw["study"]["name"] = "tiny"
    raw["study"]["duration"] = duration
    raw["study"]["ramp"] = ramp
    return raw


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
