"""The contract of study/dask_adapter.py: each internal of distributed that it relies on,
checked on the installed version with a real local cluster (one worker process under its
nanny, as ``study.engine`` starts them). A failure names the adapter: an upgrade changed
what it relies on."""

import asyncio
import concurrent.futures
import logging
import time

import dask
import distributed
import pytest

from study import dask_adapter


def relied(condition, what: str) -> None:
    assert condition, (f"study/dask_adapter.py relies on {what}; distributed "
                       f"{distributed.__version__} (dask {dask.__version__}) changed it: update "
                       "the adapter (and its docstring, and pyproject.toml's range)")


def test_addresses_and_the_tls_configuration():
    relied(dask_adapter.split_address("tcp://127.0.0.1:8786") == ("tcp", "127.0.0.1", 8786)
           and dask_adapter.split_address("tls://lab-host:9000") == ("tls", "lab-host", 9000),
           "parse_address(strict=True) and parse_host_port")
    for junk in ("127.0.0.1:8786", "tcp://host:port", "tcp://"):
        with pytest.raises((TypeError, ValueError)):
            dask_adapter.split_address(junk)
    relied("ssl_context" in dask_adapter.connection_args() and not dask_adapter.has_tls(),
           "Security().get_connection_args('client')['ssl_context'], None without TLS")


@pytest.fixture
def cluster():
    cluster = distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
        dashboard_address=None, silence_logs=logging.CRITICAL,
        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
    client = distributed.Client(cluster)
    try:
        yield cluster, client
    finally:
        client.close()
        cluster.close()


def test_a_scheduler_answers_identity_and_counts_its_workers(cluster):
    cluster, client = cluster
    address = cluster.scheduler_address
    # on a thread of its own: this test's thread may hold a running loop (Playwright's sync API
    # leaves one set after a browser test in the same xdist worker), where asyncio.run refuses
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        reply = pool.submit(asyncio.run, asyncio.wait_for(
            dask_adapter.ask_identity(address, 10.0), 10.0)).result()
    relied(dask_adapter.is_scheduler(reply),
           "comm.connect and the identity op: a dict whose type is 'Scheduler'")
    relied(not dask_adapter.is_scheduler({"type": "Worker"}), "the identity reply's type")
    relied(dask_adapter.worker_count(client, 10.0) == 1,
           "Client.sync(Client.scheduler.identity, n_workers=0)['n_workers']")
    relied(dask_adapter.scheduler_address(client) == address, "Client.scheduler.address")


def test_closing_the_workers_through_their_nannies(cluster):
    cluster, client = cluster
    relied(len(cluster.workers) == 1 and all(isinstance(n, distributed.Nanny)
                                             for n in cluster.workers.values()),
           "LocalCluster.workers: name → Nanny")
    nannies = list(cluster.workers.values())
    dask_adapter.close_workers(cluster, 0.5)
    deadline = time.monotonic() + 30
    while dask_adapter.worker_count(client, 10.0) and time.monotonic() < deadline:
        time.sleep(0.05)
    relied(dask_adapter.worker_count(client, 10.0) == 0
           and all(n.status.name == "closed" for n in nannies),
           "LocalCluster.sync(coroutine function) with Nanny.close(timeout=)")
