"""The Dask engine at its edges: addresses a person can get wrong (InputError, checked before
anything starts), and a cluster that is not there, not Dask, or loses its only worker or its
scheduler mid-run (a Fault, within the engine's stated bounds, never a hang)."""

import http.server
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from lqrl.errors import Fault, InputError
from study import engine as engine_module
from study.engine import Engine, check_address, usable_cores

DASK = str(Path(sys.executable).with_name("dask"))


@pytest.mark.parametrize("address, says", [
    ("foo://bar", "expected tcp://HOST:PORT"),
    ("inproc://x", "expected tcp://HOST:PORT"),
    ("tcp://127.0.0.1:18979/../x", "expected tcp://HOST:PORT"),
    ("tcp://", "expected tcp://HOST:PORT"),
    ("tcp://[::1", "expected tcp://HOST:PORT"),
    ("tcp://127.0.0.1:0", "expected tcp://HOST:PORT"),
    ("tcp://127.0.0.1:70000", "expected tcp://HOST:PORT"),
    ("127.0.0.1:8786", "expected tcp://HOST:PORT"),
    ("tcp://127.0.0.1:8786\n", "expected tcp://HOST:PORT"),
    ("ucx://127.0.0.1:8786", "ucx:// transport is not supported"),
    ("tls://127.0.0.1:8786", "needs a TLS configuration"),
])
def test_a_bad_address_is_one_line_naming_where_it_came_from(address, says, monkeypatch):
    with pytest.raises(InputError, match=says) as err:
        Engine(scheduler=address)
    assert "--scheduler" in str(err.value) and "\n" not in str(err.value)
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", address)
    with pytest.raises(InputError, match="DASK_SCHEDULER_ADDRESS"):
        Engine()


def test_good_addresses_pass():
    for address in ("tcp://127.0.0.1:8786", "tcp://[::1]:8786", "tcp://lab-pc.local:1"):
        assert check_address(address) == address


@pytest.fixture
def http_server():
    """An HTTP server on loopback: a listener that accepts and never speaks Dask."""
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.BaseHTTPRequestHandler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"tcp://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()


def test_a_listener_that_is_not_a_scheduler_is_a_fault_not_a_hang(http_server, monkeypatch):
    monkeypatch.setattr(engine_module, "CONNECT_TIMEOUT", 1.0)
    with pytest.raises(Fault, match=f"cannot reach the Dask scheduler at {http_server}"):
        with Engine(scheduler=http_server):
            pass


def test_nothing_listening_is_a_fault(monkeypatch):
    monkeypatch.setattr(engine_module, "CONNECT_TIMEOUT", 1.0)
    with pytest.raises(Fault, match="cannot reach the Dask scheduler at tcp://127.0.0.1:1"):
        with Engine(scheduler="tcp://127.0.0.1:1"):
            pass


def test_more_workers_than_cores_start_one_per_core_and_say_so(capfd):
    asked = usable_cores() + 3
    with Engine(workers=asked) as engine:
        assert engine.info["workers"] == usable_cores()
    err = capfd.readouterr().err
    assert f"{asked} workers asked for" in err and f"starting {usable_cores()}" in err


def _spawn(*argv, cwd):
    return subprocess.Popen([DASK, *argv], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True, cwd=cwd)


@pytest.fixture
def one_worker_cluster(tmp_path):
    """A scheduler and one worker without a nanny (so nothing restarts it), each its own
    process group; yields (address, scheduler, worker)."""
    info = tmp_path / "scheduler.json"
    scheduler = _spawn("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                       "--scheduler-file", str(info), cwd=tmp_path)
    procs = [scheduler]
    try:
        while not (info.exists() and info.read_text().strip()):
            assert scheduler.poll() is None, "dask scheduler did not start"
            time.sleep(0.2)
        address = json.loads(info.read_text())["address"]
        worker = _spawn("worker", address, "--host", "127.0.0.1", "--nthreads", "1",
                        "--no-nanny", "--no-dashboard", cwd=tmp_path)
        procs.append(worker)
        from distributed import Client

        with Client(address, timeout=60) as client:
            client.wait_for_workers(1, timeout=120)
        yield address, scheduler, worker
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def test_losing_the_only_worker_mid_run_is_a_fault(one_worker_cluster, monkeypatch):
    address, _, worker = one_worker_cluster
    monkeypatch.setattr(engine_module, "WORKER_TIMEOUT", 2.0)
    with Engine(scheduler=address) as engine:
        runs = engine.map(time.sleep, [600.0], on_done=lambda done, total: None)
        killer = threading.Thread(target=lambda: (_wait_running(engine),
                                                  os.killpg(worker.pid, signal.SIGKILL)))
        killer.start()
        with pytest.raises(Fault, match="has had no worker for 2 s"):
            list(runs)
        killer.join()


def test_losing_the_scheduler_mid_run_is_a_fault(one_worker_cluster):
    address, scheduler, _ = one_worker_cluster
    with Engine(scheduler=address) as engine:
        runs = engine.map(time.sleep, [600.0])
        killer = threading.Thread(target=lambda: (_wait_running(engine),
                                                  os.killpg(scheduler.pid, signal.SIGKILL)))
        killer.start()
        with pytest.raises(Fault, match="lost the connection to the Dask scheduler"):
            list(runs)
        killer.join()


def _wait_running(engine):
    """Until the engine's one task runs on a worker."""
    while not engine.client.processing() or not any(engine.client.processing().values()):
        time.sleep(0.1)
