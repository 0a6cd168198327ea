"""The browser tests' fixtures and collection hook, defined in br_helpers.py (test modules
import helpers from there: a conftest is not importable by name)."""

from br_helpers import (  # noqa: F401 - pytest finds fixtures and hooks by name here
    _close_pages,
    browser,
    pytest_collection_modifyitems,
    served,
)
