"""Where many simulations run: a Dask cluster (``dask.distributed``), local or by address.

``Engine(workers=K)`` starts a ``LocalCluster`` on 127.0.0.1 with K worker processes of one
thread each (K defaults to the core count); ``Engine(scheduler="tcp://HOST:PORT")``, or the
``DASK_SCHEDULER_ADDRESS`` environment variable, uses a cluster started elsewhere with
``dask scheduler`` and ``dask worker``. ``engine.map(fn, items)`` runs one task per item and
yields ``(key, result)`` as tasks finish. Tasks carry their inputs and return results; whoever
calls ``map`` does any writing. Each worker process lives for the whole engine, so its numba
kernels are compiled (or loaded from their on-disk cache) once per worker, not once per task.

Stopping. The terminal's Ctrl-C goes to the whole foreground process group, workers included;
a worker interrupted mid-task prints tracebacks. So SIGINT is blocked while the local cluster
starts, and the worker processes inherit that mask (it survives fork and exec): only this
process sees Ctrl-C. A Ctrl-C or SIGTERM that came during the start is delivered as soon as
the cluster is up. Ctrl-C inside ``map`` cancels the futures, closes the cluster (its nannies
end the worker processes) and raises ``EngineStopped``. If this process is killed outright
(SIGKILL), each local worker sees the pipe from its parent close and exits at once
(distributed's ``AsyncProcess``), so nothing is left behind. On a cluster started elsewhere
a task already running finishes on its worker and its result is dropped.
"""

from __future__ import annotations

import asyncio
import logging
import os
import signal
import threading
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from lqrl.errors import InputError

ADDRESS_VARIABLE = "DASK_SCHEDULER_ADDRESS"
CONNECT_TIMEOUT = 10.0  # s to reach a scheduler given by address
WORKER_TIMEOUT = 30.0  # s to wait for that scheduler's first worker
STOP_GRACE = 0.5  # s a stopped local worker has to end its task before it is terminated


class EngineStopped(KeyboardInterrupt):
    """A run stopped by Ctrl-C (or SIGTERM): the tasks were cancelled, the cluster closed."""


class Engine:
    """A Dask client on a local cluster (default) or on a scheduler given by address."""

    def __init__(self, workers: int | None = None, scheduler: str | None = None):
        if workers is not None and workers < 1:
            raise InputError(f"workers must be >= 1, got {workers}")
        if workers is not None and scheduler:
            raise InputError("--workers sets the size of a local cluster; a scheduler given "
                             "by address has the workers started for it")
        self.workers = workers
        self.scheduler = scheduler or os.environ.get(ADDRESS_VARIABLE) or None
        self.client = None
        self.cluster = None
        self._futures: list = []  # the tasks of the current ``map``

    # --- life -------------------------------------------------------------------------------
    def __enter__(self) -> Engine:
        try:
            if self.scheduler is None:
                self._start_local()
            else:
                self._connect(self.scheduler)
        except KeyboardInterrupt:
            self.close()
            raise EngineStopped("stopped while the Dask cluster started") from None
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None and self.client is not None:
            self._stop()  # Ctrl-C or an error in the caller while tasks may still run
        self.close()

    def _start_local(self) -> None:
        from distributed import Client, LocalCluster

        n = self.workers or os.cpu_count() or 1
        main = threading.current_thread() is threading.main_thread()
        if main:  # the workers (and the cluster's own threads) inherit the blocked SIGINT;
            # SIGTERM waits too (a recording handler: exec resets it in the workers), since a
            # cluster stopped half-built fails its own close
            old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
            terms: list = []
            old_term = signal.signal(signal.SIGTERM, lambda *a: terms.append(a))
        try:
            self.cluster = LocalCluster(
                n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                dashboard_address=None, silence_logs=logging.CRITICAL,
                # the scheduler's HTTP server (health, metrics) runs even without a dashboard,
                # on 8787 by default: keep it on loopback, on a free port
                scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
            self.client = Client(self.cluster)
        finally:
            if main:  # a Ctrl-C pressed meanwhile is delivered here, as KeyboardInterrupt
                signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
                signal.signal(signal.SIGTERM, old_term)
                if terms and callable(old_term):
                    old_term(*terms[0])
                elif terms and old_term == signal.SIG_DFL:
                    os.kill(os.getpid(), signal.SIGTERM)

    def _connect(self, address: str) -> None:
        from distributed import Client

        if "://" not in address:
            raise InputError(f"Dask scheduler address must look like tcp://HOST:PORT, "
                             f"got {address!r}")
        logging.getLogger("distributed").setLevel(logging.CRITICAL)
        try:
            self.client = Client(address, timeout=CONNECT_TIMEOUT)
        except OSError as exc:
            raise InputError(f"cannot reach the Dask scheduler at {address} "
                             f"(is `dask scheduler` running there?): {exc}") from None
        try:
            self.client.wait_for_workers(1, timeout=WORKER_TIMEOUT)
        except TimeoutError:
            raise InputError(f"the Dask scheduler at {address} has no workers after "
                             f"{WORKER_TIMEOUT:.0f} s; start some with "
                             f"`dask worker {address}`") from None

    def close(self) -> None:
        """Close the client and, for a local cluster, the cluster (idempotent)."""
        client, cluster = self.client, self.cluster
        self.client = self.cluster = None
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()

    def _stop(self) -> None:
        """Cancel this engine's tasks and close at once: a local cluster's nannies end their
        worker processes after ``STOP_GRACE`` s (a plain close waits 4 s for running tasks)."""
        self.client.cancel(self._futures, force=True)
        if self.cluster is not None:
            nannies = list(self.cluster.workers.values())

            async def close_nannies():  # closing (not killing): a nanny would restart it
                await asyncio.gather(*(n.close(timeout=STOP_GRACE) for n in nannies),
                                     return_exceptions=True)

            self.cluster.sync(close_nannies)
        self.close()

    # --- use --------------------------------------------------------------------------------
    @property
    def info(self) -> dict:
        """``{"scheduler": address, "workers": N}``: the engine a run used, for its report."""
        workers = self.client.scheduler_info()["workers"]
        return {"scheduler": self.client.scheduler.address, "workers": len(workers)}

    def map(self, fn: Callable[[Any], Any], items: Iterable, keys: Iterable | None = None,
            on_done: Callable[[int, int], None] | None = None) -> Iterator[tuple[Any, Any]]:
        """Run ``fn(item)`` for every item as one task each; yield ``(key, result)`` in the
        order tasks finish. ``keys`` name the items (default: their positions);
        ``on_done(n_done, n_total)`` is called at the start and after each task.
        A task's exception is raised here, and the other tasks are cancelled.
        """
        from distributed import as_completed

        items = list(items)
        keys = list(range(len(items))) if keys is None else list(keys)
        if len(keys) != len(items):
            raise ValueError(f"{len(keys)} keys for {len(items)} items")
        futures = self._futures = self.client.map(fn, items, pure=False)
        name = {f.key: k for f, k in zip(futures, keys, strict=True)}
        total, done = len(futures), 0
        finished = False
        try:
            if on_done is not None:
                on_done(done, total)
            for future in as_completed(futures):
                result = future.result()
                future.release()  # the worker may drop it now: results can be large
                done += 1
                if on_done is not None:
                    on_done(done, total)
                yield name[future.key], result
            finished = True
        except KeyboardInterrupt:
            self._stop()
            raise EngineStopped("stopped: tasks cancelled, Dask cluster closed") from None
        finally:
            if not finished and self.client is not None:  # a task failed, or the caller left
                self.client.cancel(futures, force=True)
