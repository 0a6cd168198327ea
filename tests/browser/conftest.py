"""The browser tests' fixtures and collection hook, defined in br_helpers.py (test modules
import helpers from there: a conftest is not importable by name).

For a new browser test file: take ``browser`` (one Chromium for the run) and ``served`` (the
run's shared serve on 2 s trials: register a participant of your own with
``register(console)``, run its trials to their end with ``run_trial``, read its rows with
``trials(served, code)``) — or, for a test that watches or acts during a trial, ``served_live``
(trials that run until the test ends them with ``live_trial``; keep such tests in
test_br_live_trial.py); a test that needs its own protocol or flags starts a ``Served`` in a
module fixture. Wait with ``wait_until``/Playwright's waits up to ``PATIENCE`` for the
condition the test is about, never a fixed sleep. br_helpers.py's docstring says more.
"""

from br_helpers import (  # noqa: F401 - pytest finds fixtures and hooks by name here
    _close_pages,
    _serves,
    browser,
    pytest_collection_modifyitems,
    served,
    served_live,
)
