"""Fixtures for the app tests; the helpers themselves are in app_helpers.py (a conftest is
not importable by name: every folder's conftest is a module called "conftest")."""

import re

import pytest
from app_helpers import AUTHORS, SerialEngine, short_protocol


@pytest.fixture
def protocol_file(tmp_path):
    return short_protocol(tmp_path)


@pytest.fixture(scope="session")
def bids_study(tmp_path_factory):
    """A simulated study of 3 participants (familiarisation and recorded trials of 1 s on the
    linearised joints, the questionnaire), exported as BIDS: built once a run (test process)."""
    from app.cli.main import main
    from study.protocol import PAPER, load_protocol
    from study.simulated import simulate_study

    root = tmp_path_factory.mktemp("bids-sim")
    text = PAPER.read_text()
    text = re.sub(r"(?m)^duration = .*$", "duration = 1.0", text)
    text = re.sub(r"(?m)^ramp = 5\.0.*$", "ramp = 0.2", text)
    (root / "short.toml").write_text(text)
    simulate_study(root / "data", participants=3, seed=4, protocol=load_protocol(
        root / "short.toml"), progress=False, robot="linear", engine=SerialEngine())
    assert main(["export", str(root / "data"), "--bids", str(root / "bids"),
                 "--authors", AUTHORS, "--license", "CC0-1.0"]) == 0
    return root
