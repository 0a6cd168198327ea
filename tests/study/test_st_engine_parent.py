"""A local Dask worker dies with the process that started it (study.engine.die_with_parent):
a killed ``simulate study`` or ``power`` leaves no worker running its compiled trial, which
holds the GIL for seconds so distributed's own watch of the parent cannot run."""

import ctypes
import signal
import sys

import pytest

from study.engine import Engine

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="prctl is Linux's")


def _parent_death_signal(_item) -> int:
    value = ctypes.c_int()
    ctypes.CDLL(None, use_errno=True).prctl(2, ctypes.byref(value))  # 2 = PR_GET_PDEATHSIG
    return value.value


def test_each_local_worker_asks_to_be_killed_with_its_parent():
    """Read in each worker's main thread (the setting is the thread's; ``client.run`` runs
    there, a task runs in the worker's pool thread)."""
    with Engine(workers=2) as engine:
        results = engine.client.run(_parent_death_signal, 0)
    assert list(results.values()) == [signal.SIGKILL] * 2
