"""Fixtures for the app tests; the helpers themselves are in app_helpers.py (a conftest is
not importable by name: every folder's conftest is a module called "conftest")."""

import pytest
from app_helpers import short_protocol


@pytest.fixture
def protocol_file(tmp_path):
    return short_protocol(tmp_path)
