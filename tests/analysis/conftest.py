"""Fixtures of the analysis tests: synthetic trials and a shared synthetic study folder."""

import pytest
from an_synthetic import synthetic_samples, write_study


@pytest.fixture
def samples():
    return synthetic_samples


@pytest.fixture(scope="session")
def study_dir(tmp_path_factory):
    """A small synthetic study folder, shared read-only by the tests that analyse it."""
    folder = tmp_path_factory.mktemp("study")
    write_study(folder / "study.sqlite", n=5, seed=1)
    return folder
