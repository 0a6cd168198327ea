"""Every use of ``distributed``'s internals, in one place; ``study.engine`` calls the small
functions here (and distributed's public API: ``LocalCluster``, ``Client``, ``wait``, plugins).

Tested with dask and distributed 2026.11.0 (pyproject.toml: ``dask[distributed]>=2026.11,<2027``);
each internal below has a contract test (tests/study/test_dask_adapter_contract.py) that names
this module when an upgrade changes it.

What it relies on, and what breaks if that changes:

- ``distributed.comm.addressing.parse_address(address, strict=True)`` and ``parse_host_port``
  (``split_address``): ``(scheme, location)``, then ``(host, port)``, TypeError or ValueError
  for what is not an address. Changed: a bad ``--scheduler`` is no longer one clear line.
- ``distributed.security.Security().get_connection_args("client")``, a dict with
  ``ssl_context`` (None without a TLS configuration; ``connection_args``, ``has_tls``).
- ``distributed.comm.connect(address, timeout=..., **connection_args)``, a comm whose
  ``write({"op": "identity", "reply": True})`` is answered by a scheduler with a dict whose
  ``type`` is "Scheduler", then ``abort()`` (``ask_identity``, ``is_scheduler``). Changed: a
  scheduler that does not answer is no longer found within ``CONNECT_TIMEOUT`` (distributed's
  own connect waits forever on a silent listener) or a scheduler is taken for a stranger.
- ``Client.sync(fn, ..., callback_timeout=...)`` with ``Client.scheduler.identity(n_workers=0)``
  (an rpc to the scheduler, a dict with ``n_workers``) (``worker_count``); ``Client.scheduler.
  address``, the address the client connected to (``scheduler_address``). Changed: the run
  no longer sees that its last worker was lost, or its report names no scheduler.
- ``LocalCluster.workers`` (name → its ``Nanny``), ``Nanny.close(timeout=...)`` (a coroutine)
  and ``LocalCluster.sync(coroutine function)`` run on the cluster's loop (``close_workers``).
  Changed: Ctrl-C waits for the running tasks (4 s) or leaves workers behind.
- ``distributed.utils.get_mp_context()``, called by a nanny to start its worker, replaces the
  fork server's preload list with its own the first time it is called with the
  ``distributed.worker.multiprocessing-method`` "forkserver", once per process
  (``fork_workers``; tested in a fresh process by tests/study/test_st_engine_parent.py).
  Changed: the workers are still forked, but import the tasks' modules themselves, or the
  controllers' fork server loses its preload.
"""

from __future__ import annotations

import asyncio
from collections.abc import Iterable

from hardware.realtime.children import fork_context, has_fork_server, start_fork_server

METHOD = "distributed.worker.multiprocessing-method"


def split_address(address: str) -> tuple[str, str, int]:
    """``(scheme, host, port)`` of a Dask address; TypeError or ValueError if it is none."""
    from distributed.comm.addressing import parse_address, parse_host_port

    scheme, location = parse_address(address, strict=True)
    host, port = parse_host_port(location)
    return scheme, host, port


def connection_args() -> dict:
    """The keyword arguments of a client's connection under Dask's configuration (TLS)."""
    from distributed.security import Security

    return Security().get_connection_args("client")


def has_tls() -> bool:
    """Whether Dask's configuration holds a client TLS context."""
    return connection_args()["ssl_context"] is not None


async def ask_identity(address: str, timeout: float):
    """What answers at ``address`` to an ``identity`` request (one connection, one request,
    its reply); OSError or TimeoutError if nothing connects within ``timeout`` s."""
    from distributed.comm import connect

    comm = await connect(address, timeout=timeout, **connection_args())
    try:
        await comm.write({"op": "identity", "reply": True})
        return await comm.read()
    finally:
        comm.abort()


def is_scheduler(reply) -> bool:
    """Whether an ``ask_identity`` reply is a Dask scheduler's."""
    return isinstance(reply, dict) and reply.get("type") == "Scheduler"


def worker_count(client, timeout: float) -> int:
    """How many workers the client's scheduler has now; OSError, TimeoutError, CancelledError
    or RuntimeError when it does not answer within ``timeout`` s."""
    return int(client.sync(client.scheduler.identity, n_workers=0,
                           callback_timeout=timeout)["n_workers"])


def scheduler_address(client) -> str:
    """The address the client connected to its scheduler by."""
    return client.scheduler.address


def close_workers(cluster, timeout: float) -> None:
    """Close (not kill: a nanny would restart it) each worker of a local cluster through its
    nanny, giving a running task ``timeout`` s to end before its process is terminated."""
    nannies = list(cluster.workers.values())

    async def close_nannies():
        await asyncio.gather(*(n.close(timeout=timeout) for n in nannies),
                             return_exceptions=True)

    cluster.sync(close_nannies)


def fork_workers(preload: Iterable[str]) -> dict:
    """The Dask configuration under which a local cluster's nannies fork their workers from this
    process's fork server (``hardware.realtime.children``), which imports distributed and
    ``preload`` when it starts; {} (spawned workers) where the platform has no fork server."""
    if not has_fork_server():
        return {}
    import dask
    from distributed.utils import get_mp_context

    with dask.config.set({METHOD: "forkserver"}):
        get_mp_context()  # distributed sets its preload list now, not over ours later
    fork_context(_worker_preload(preload))
    return {METHOD: "forkserver"}


def start_worker_fork_server(preload: Iterable[str]) -> None:
    """Start the fork server that ``fork_workers`` forks the workers from now, before this
    process imports distributed (which then finds it running and leaves its preload alone)."""
    start_fork_server(_worker_preload(preload))


def _worker_preload(preload: Iterable[str]) -> list[str]:
    return ["distributed", *preload]
