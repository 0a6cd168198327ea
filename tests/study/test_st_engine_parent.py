"""A local Dask worker dies with the process that started it (study.engine.die_with_parent):
a killed ``simulate study`` or ``power`` leaves no worker running its compiled trial, which
holds the GIL for seconds so distributed's own watch of the parent cannot run; and it never
sees the terminal's Ctrl-C, which is its parent's to handle."""

import ctypes
import json
import logging
import signal
import subprocess
import sys

import pytest

from study.engine import Engine

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="prctl is Linux's")


def _parent_death_signal(_item) -> int:
    value = ctypes.c_int()
    ctypes.CDLL(None, use_errno=True).prctl(2, ctypes.byref(value))  # 2 = PR_GET_PDEATHSIG
    return value.value


def _logs_critical(_item) -> bool:
    return logging.getLogger("distributed.protocol.core").isEnabledFor(logging.CRITICAL)


def test_each_local_worker_asks_to_be_killed_with_its_parent_and_logs_nothing():
    """Read in each worker's main thread (the setting is the thread's; ``client.run`` runs
    there, a task runs in the worker's pool thread). Its log would be on the person's
    terminal: nothing from distributed's loggers, not even CRITICAL (CI, stop 34: a worker
    closed by Ctrl-C logged "Failed to Serialize" tracebacks)."""
    with Engine(workers=2) as engine:
        deaths = engine.client.run(_parent_death_signal, 0)
        logs = engine.client.run(_logs_critical, 0)
    assert list(deaths.values()) == [signal.SIGKILL] * 2
    assert list(logs.values()) == [False, False]
    assert _logs_critical(0)  # this process's own loggers are left alone


FRESH_PROCESS = """
import json, os, signal, sys
import psutil
from study.engine import Engine

def worker(_item):
    masks = {}  # every thread of this worker process: is SIGINT (bit 1 of SigBlk) blocked?
    for tid in os.listdir("/proc/self/task"):
        with open(f"/proc/self/task/{tid}/status") as f:
            line = next(l for l in f if l.startswith("SigBlk:"))
        masks[tid] = bool(int(line.split()[1], 16) & 1 << (signal.SIGINT - 1))
    parent = psutil.Process().parent()
    return {"masks": masks, "preloaded": "colorsys" in sys.modules,
            "forked": "multiprocessing.forkserver" in " ".join(parent.cmdline()),
            "parent": parent.pid}

def fork_servers():
    return [p.pid for p in psutil.Process().children()
            if "multiprocessing.forkserver" in " ".join(p.cmdline())]

engine = Engine(workers=1, preload=["colorsys"])
early = []
if sys.argv[1] == "prefork":
    engine.prefork()
    early = fork_servers()
with engine:
    (got,) = engine.client.run(worker, 0).values()
    print(json.dumps(got | {"early": early}))
"""


@pytest.mark.parametrize("start", ["prefork", "with-the-cluster"])
def test_the_workers_of_a_fresh_process_are_forked_with_sigint_blocked_and_the_preload(start):
    """In a fresh process (its fork server not started yet by anything else; nothing imported
    colorsys): the worker is a fork of the fork server, which imported the engine's preload
    (study.dask_adapter.fork_workers: distributed does not replace the list), and every one of
    its threads has SIGINT blocked although starting the cluster also started
    multiprocessing's resource tracker, whose start unblocks SIGINT in its caller
    (hardware.realtime.children): a worker that can take Ctrl-C prints tracebacks over the
    run's one line (CI, stop 34). The same when ``Engine.prefork`` started the fork server
    before distributed was imported (``simulate study``): the worker is that server's fork."""
    done = subprocess.run([sys.executable, "-c", FRESH_PROCESS, start], capture_output=True,
                          text=True, timeout=120, check=True)
    worker = json.loads(done.stdout)
    assert worker["masks"] and all(worker["masks"].values()), worker
    assert worker["forked"] and worker["preloaded"], worker
    if start == "prefork":
        assert worker["early"] == [worker["parent"]], worker
