"""Where many simulations run: a Dask cluster (``dask.distributed``), local or by address.

``Engine(workers=K)`` starts a ``LocalCluster`` on 127.0.0.1 with K worker processes of one
thread each (K defaults to the core count); ``Engine(workers=K, threads=True)`` a local cluster
of K worker threads in this process, for tasks that spend their time in compiled code that
releases the GIL (a simulated participant's trials: ``hardware.control.compiled_tick``, as
Dask advises for such work): then no worker process starts and imports the tasks' modules,
and a task's result reaches the caller without being serialised and copied over a socket (a
simulated participant's 85 MB of samples); ``Engine(scheduler="tcp://HOST:PORT")``, or the
``DASK_SCHEDULER_ADDRESS`` environment variable, uses a cluster started elsewhere with
``dask scheduler`` and ``dask worker``. ``engine.map(fn, items)`` runs one task per item and
yields ``(key, result)`` as tasks finish. Tasks carry their inputs and return results; whoever
calls ``map`` does any writing. Each worker process lives for the whole engine, so its numba
kernels are compiled (or loaded from their on-disk cache) once per worker, not once per task.
A local worker is forked from this process's fork server (``hardware.realtime.children``),
which imports distributed and the tasks' modules (``Engine(..., preload=[module names])``)
once for every worker this process starts, where a spawned worker imports them itself: a
2-participant ``simulate study`` on 2 workers takes 12 CPU-s instead of 14
(benchmarks/results/compiled_tick.md).

Addresses and faults. An address is checked before anything starts (``check_address``: a
``tcp://HOST:PORT``, or ``tls://HOST:PORT`` when Dask's configuration holds a TLS context);
a bad one is the person's mistake (``InputError``). What then goes wrong out there is a
``Fault``, raised within a stated bound: no Dask scheduler answering at the address within
``CONNECT_TIMEOUT`` (a port where nothing, or something else such as an HTTP server,
listens), no worker within ``WORKER_TIMEOUT``, the scheduler's connection lost mid-run (at
once: distributed cancels every future), or no worker left for ``WORKER_TIMEOUT`` while tasks
wait (checked every ``WATCH`` s). A local cluster gets at most one worker per core this process
may run on (``usable_cores``); asking for more says so in one line.

Stopping. The terminal's Ctrl-C goes to the whole foreground process group, workers included; a
worker interrupted mid-task prints tracebacks. So SIGINT is blocked while the local cluster
starts (``hardware.realtime.children``), and the worker processes inherit that mask (it survives
fork and exec): only this process sees Ctrl-C. Nor do local workers log
(``silence_distributed``): the person sees the engine's one line. A Ctrl-C or SIGTERM that came
during the start is delivered as soon as the cluster is up. Ctrl-C inside ``map`` cancels the
futures, closes the cluster (its nannies end the worker processes) and raises
``EngineStopped``. If this process is killed outright (SIGKILL), each local worker is killed
with it: on Linux every worker process asks the kernel for SIGKILL when its parent dies
(``die_with_parent``, ``prctl(PR_SET_PDEATHSIG)``; a forked worker's parent is the fork server,
which ends when this process is gone), since a worker inside a compiled trial
holds the GIL for seconds and distributed's own watch of the parent's pipe (``AsyncProcess``)
cannot run then; so nothing is left behind (no worker, and their semaphores in /dev/shm are
then released by their resource trackers). On a cluster started elsewhere a task already
running finishes on its worker and its result is dropped. A local cluster of threads has no
worker process to leave behind (a kill -9 ends it whole); its threads are daemons, so Ctrl-C
cancels the futures, closes the cluster and the process exits with a trial still running in
them (``lqrl-study simulate study``: exit 130 within 1.0-1.2 s, measured with a pty).

What this needs of distributed beyond its public API (the scheduler's identity, closing the
nannies, parsing an address) is in ``study.dask_adapter``, with its contract tests.
"""

from __future__ import annotations

import asyncio
import importlib
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import CancelledError
from typing import Any

from hardware.realtime.children import sigint_blocked
from lqrl.errors import Fault, InputError
from study import dask_adapter

ADDRESS_VARIABLE = "DASK_SCHEDULER_ADDRESS"
CONNECT_TIMEOUT = 10.0  # s for a scheduler given by address to answer
WORKER_TIMEOUT = 30.0  # s to wait for that scheduler's first worker, or for one to come back
WATCH = 1.0  # s between checks that the cluster still has workers while tasks run
STOP_GRACE = 0.5  # s a stopped local worker has to end its task before it is terminated
SCHEMES = ("tcp", "tls")  # the transports lqrl-study connects by
#: distributed's background work that a cluster of simulations does not use, turned down on the
#: local cluster (its scheduler here, its workers through their nannies): the workers'
#: statistical profiler (a thread that takes the GIL every 10 ms to sample the task's stack,
#: for the dashboard's profile, which lqrl-study never shows), the event loop's health check
#: every 20 ms (its "unresponsive" warning is kept, checked each second) and the memory and
#: system monitors (every 0.1 and 0.5 s). Measured idle (benchmarks/results/suite.md): a
#: scheduler 2.0 → 0.6 % of a core, a worker 3.1 → 0.4 %, its nanny 1.7 → 0.1 %. A cluster
#: started elsewhere may be given the same as environment variables (``quiet_environment``).
QUIET = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
}


def quiet_environment() -> dict[str, str]:
    """``QUIET`` as the environment variables that set it for ``dask scheduler`` / ``dask
    worker`` (Dask's DASK_SECTION__KEY spelling)."""
    return {"DASK_" + key.upper().replace(".", "__").replace("-", "_"): str(value)
            for key, value in QUIET.items()}


def die_with_parent() -> None:
    """Linux: have the kernel SIGKILL this process when the thread that started it ends
    (``prctl(PR_SET_PDEATHSIG, SIGKILL)``); elsewhere nothing. Called from a worker's main
    thread; a parent already gone by then (re-parented to init) ends it at once."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    parent = os.getppid()
    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # 1 = PR_SET_PDEATHSIG
    if os.getppid() != parent:
        os.kill(os.getpid(), signal.SIGKILL)


def silence_distributed(below: int = logging.CRITICAL + 1) -> None:
    """No record under level ``below`` from distributed's loggers in this process (default:
    none at all). The engine says what happened in one line; a local worker's stderr is the
    person's terminal too, and a worker closed mid-task (Ctrl-C) can race distributed's own
    shutdown and log a traceback ("Failed to Serialize ... Event loop is closed") even at
    CRITICAL. What a task raises still reaches the caller, through its future."""
    for name in ["distributed", *logging.root.manager.loggerDict]:
        if name == "distributed" or name.startswith("distributed."):
            logging.getLogger(name).setLevel(below)


def one_blas_thread():
    """Limit this process's BLAS libraries to one thread each (``threadpoolctl``) and return
    the limit (``restore_original_limits()`` undoes it). A local cluster has a worker per core;
    BLAS's own threads, which spin for a while after each call, would only take the workers'
    cores. Dask gives the worker processes it spawns the same (``OPENBLAS_NUM_THREADS=1``,
    ``distributed.nanny.pre-spawn-environ``), but a forked worker's BLAS was loaded before (by
    the fork server) and a cluster of threads has none of its own. Measured: the BLAS threads'
    spinning was 4 % of a simulated study's CPU (perf, benchmarks/results/compiled_tick.md)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def _local_worker_plugin():
    from distributed.diagnostics.plugin import WorkerPlugin

    class LocalWorker(WorkerPlugin):
        """In each local worker process as it joins: ``die_with_parent``,
        ``silence_distributed`` and ``one_blas_thread``."""

        name = "lqrl-study-local-worker"

        def setup(self, worker) -> None:
            die_with_parent()
            silence_distributed()
            one_blas_thread()

    return LocalWorker()


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # no sched_getaffinity (macOS)
        return max(1, os.cpu_count() or 1)


def check_address(address: str, origin: str | None = "--scheduler") -> str:
    """``address`` if it names a Dask scheduler lqrl-study can connect to, else InputError
    naming ``origin`` (the option or variable it came from) and what is expected."""
    origin = f"{origin}: " if origin else ""
    expected = f"{origin}expected tcp://HOST:PORT (a Dask scheduler), got {address!r}"
    if not isinstance(address, str) or "://" not in address or not address.isprintable():
        raise InputError(expected)
    try:
        scheme, host, port = dask_adapter.split_address(address)
    except (TypeError, ValueError):
        raise InputError(expected) from None
    if scheme not in SCHEMES:
        raise InputError(f"{origin}the {scheme}:// transport is not supported; "
                         f"expected tcp://HOST:PORT, got {address!r}")
    if not host or not 0 < port < 65536:
        raise InputError(expected)
    if scheme == "tls" and not dask_adapter.has_tls():
        raise InputError(f"{origin}{address} needs a TLS configuration (Dask's "
                         "distributed.comm.tls settings: ca-file, client cert and key); "
                         "without one use tcp://")
    return address


class EngineStopped(KeyboardInterrupt):
    """A run stopped by Ctrl-C (or SIGTERM): the tasks were cancelled, the cluster closed."""


class Engine:
    """A Dask client on a local cluster (default) or on a scheduler given by address."""

    def __init__(self, workers: int | None = None, scheduler: str | None = None,
                 preload: Iterable[str] = (), threads: bool = False):
        if workers is not None and workers < 1:
            raise InputError(f"workers must be >= 1, got {workers}")
        if workers is not None and scheduler:
            raise InputError("--workers sets the size of a local cluster; a scheduler given "
                             "by address has the workers started for it")
        self.workers = workers
        #: the tasks' modules: imported once by the fork server (processes) or by this
        #: process before its worker threads start (``threads``)
        self.preload = tuple(preload)
        self.threads = threads  # a local cluster's workers are threads of this process
        if scheduler:
            self.scheduler = check_address(scheduler)
        elif workers is None and os.environ.get(ADDRESS_VARIABLE):  # --workers: local
            self.scheduler = check_address(os.environ[ADDRESS_VARIABLE], ADDRESS_VARIABLE)
        else:
            self.scheduler = None
        self.client = None
        self.cluster = None
        self._blas = None  # this process's BLAS limit while its threads are the workers
        self._futures: list = []  # the tasks of the current ``map``

    # --- life -------------------------------------------------------------------------------
    def prefork(self) -> None:
        """Start a local cluster's fork server now (``dask_adapter.start_worker_fork_server``):
        its imports (distributed and ``preload``, ~2 s of CPU) then run beside this process's
        own work, before the cluster starts; nothing for a scheduler given by address or a
        cluster of threads."""
        if self.scheduler is None and not self.threads:
            dask_adapter.start_worker_fork_server(self.preload)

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
        import dask
        from distributed import Client, LocalCluster

        cores = usable_cores()
        n = min(self.workers or cores, cores)
        if self.workers is not None and self.workers > cores:
            print(f"lqrl-study: {self.workers} workers asked for, but this machine runs "
                  f"{cores} at once; starting {cores}", file=sys.stderr, flush=True)
        main = threading.current_thread() is threading.main_thread()
        if main:  # SIGTERM waits too (a recording handler: exec resets it in the workers),
            # since a cluster stopped half-built fails its own close
            terms: list = []
            old_term = signal.signal(signal.SIGTERM, lambda *a: terms.append(a))
        try:  # the workers (and the cluster's own threads) inherit the blocked SIGINT; a
            # Ctrl-C pressed meanwhile is delivered when the block ends, as KeyboardInterrupt
            if self.threads:  # the tasks' modules now, not raced for by the first tasks
                for name in self.preload:
                    importlib.import_module(name)
                self._blas = one_blas_thread()  # until ``close``
                where, forked = {"processes": False}, {}
            else:
                where = {"processes": True, "host": "127.0.0.1"}
                forked = dask_adapter.fork_workers(self.preload)
            with sigint_blocked(), dask.config.set({**QUIET, **forked}):
                self.cluster = LocalCluster(
                    n_workers=n, threads_per_worker=1, **where,
                    dashboard_address=None, silence_logs=logging.CRITICAL,
                    # the scheduler's HTTP server (health, metrics) runs even without a
                    # dashboard, on 8787 by default: keep it on loopback, on a free port
                    scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
                self.client = Client(self.cluster)
                if not self.threads:  # also on workers started later
                    self.client.register_plugin(_local_worker_plugin())
        finally:
            if main:
                signal.signal(signal.SIGTERM, old_term)
                if terms and callable(old_term):
                    old_term(*terms[0])
                elif terms and old_term == signal.SIG_DFL:
                    os.kill(os.getpid(), signal.SIGTERM)

    def _connect(self, address: str) -> None:
        from distributed import Client

        silence_distributed(logging.CRITICAL)  # tracebacks of a lost connection: one line here
        _probe(address)  # distributed's own connect waits forever on a listener that is silent
        try:
            self.client = Client(address, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError) as exc:
            raise Fault(f"cannot reach the Dask scheduler at {address} "
                        f"(is `dask scheduler` running there?): {exc}") from None
        try:
            self.client.wait_for_workers(1, timeout=WORKER_TIMEOUT)
        except TimeoutError:
            raise Fault(f"the Dask scheduler at {address} has no workers after "
                        f"{WORKER_TIMEOUT:.0f} s; start some with "
                        f"`dask worker {address}`") from None

    def close(self) -> None:
        """Close the client and, for a local cluster, the cluster (idempotent)."""
        client, cluster, blas = self.client, self.cluster, self._blas
        self.client = self.cluster = self._blas = None
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
        if blas is not None:
            blas.restore_original_limits()

    def _stop(self) -> None:
        """Cancel this engine's tasks and close at once: a local cluster's nannies end their
        worker processes after ``STOP_GRACE`` s (a plain close waits 4 s for running tasks)."""
        self.client.cancel(self._futures, force=True)
        if self.cluster is not None:
            dask_adapter.close_workers(self.cluster, STOP_GRACE)
        self.close()

    def _workers_now(self) -> int | None:
        """How many workers the scheduler has now (None: it did not answer within ``WATCH``)."""
        try:
            return dask_adapter.worker_count(self.client, WATCH)
        except (OSError, TimeoutError, CancelledError, RuntimeError):
            return None

    # --- use --------------------------------------------------------------------------------
    @property
    def in_process(self) -> bool:
        """Whether the tasks run in this process (a local cluster of threads)."""
        return self.threads and self.scheduler is None

    @property
    def info(self) -> dict:
        """``{"scheduler": address, "workers": N}``: the engine a run used, for its report."""
        workers = self.client.scheduler_info()["workers"]
        return {"scheduler": dask_adapter.scheduler_address(self.client),
                "workers": len(workers)}

    def map(self, fn: Callable[[Any], Any], items: Iterable, keys: Iterable | None = None,
            on_done: Callable[[int, int], None] | None = None) -> Iterator[tuple[Any, Any]]:
        """Run ``fn(item)`` for every item as one task each; yield ``(key, result)`` in the
        order tasks finish. ``keys`` name the items (default: their positions);
        ``on_done(n_done, n_total)`` is called at the start and after each task.
        A task's exception is raised here, and the other tasks are cancelled.
        """
        from distributed import wait

        items = list(items)
        keys = list(range(len(items))) if keys is None else list(keys)
        if len(keys) != len(items):
            raise ValueError(f"{len(keys)} keys for {len(items)} items")
        futures = self._futures = self.client.map(fn, items, pure=False)
        name = {f.key: k for f, k in zip(futures, keys, strict=True)}
        total, done = len(futures), 0
        finished = False
        pending = set(futures)
        alone_since = None  # when the cluster was last seen without a worker
        try:
            if on_done is not None:
                on_done(done, total)
            while pending:
                try:
                    ready = wait(list(pending), timeout=WATCH, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    alone_since = self._check_workers(alone_since)
                    continue
                except CancelledError:  # distributed cancels every future when it is lost
                    raise self._lost() from None
                for future in ready.done:
                    pending.discard(future)
                    if future.cancelled():
                        raise self._lost()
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

    def _where(self) -> str:
        return f"at {self.scheduler}" if self.scheduler else "of the local cluster"

    def _lost(self) -> Fault:
        return Fault(f"lost the connection to the Dask scheduler {self._where()} mid-run; "
                     "nothing was written")

    def _check_workers(self, alone_since: float | None) -> float | None:
        """Between waits: a Fault once the cluster has had no worker (or its scheduler has not
        answered) for ``WORKER_TIMEOUT``; returns when it was first seen so (None: it has)."""
        if self._workers_now():
            return None
        now = time.monotonic()
        if alone_since is None:
            return now
        if now - alone_since >= WORKER_TIMEOUT:
            raise Fault(f"the Dask scheduler {self._where()} has had no "
                        f"worker for {WORKER_TIMEOUT:.0f} s (the last one was lost) while "
                        "tasks waited; nothing was written")
        return alone_since


def _run_apart(make_coroutine: Callable[[], Any]) -> Any:
    """Run a coroutine to its end on an event loop of its own thread and return its result.

    The caller's thread may already have a running loop (a Jupyter kernel's, Playwright's sync
    API, which leaves its loop set as running between calls), where ``asyncio.run`` refuses."""
    outcome: dict[str, Any] = {}

    def run() -> None:
        try:
            outcome["value"] = asyncio.run(make_coroutine())
        except BaseException as exc:  # handed to the caller's thread, raised there
            outcome["error"] = exc

    thread = threading.Thread(target=run, name="lqrl-dask-probe", daemon=True)
    thread.start()
    thread.join()
    if "error" in outcome:
        raise outcome["error"]
    return outcome["value"]


def _probe(address: str) -> None:
    """A Fault unless a Dask scheduler answers at ``address`` within ``CONNECT_TIMEOUT``: one
    connection, one ``identity`` request, its reply, all under one deadline."""
    try:
        reply = _run_apart(lambda: asyncio.wait_for(
            dask_adapter.ask_identity(address, CONNECT_TIMEOUT), CONNECT_TIMEOUT))
    except (OSError, TimeoutError) as exc:
        raise Fault(f"cannot reach the Dask scheduler at {address} within "
                    f"{CONNECT_TIMEOUT:.0f} s (is `dask scheduler` running there?)"
                    + (f": {exc}" if str(exc) else "")) from None
    except Exception as exc:  # whatever else a stranger at that port answers with
        raise Fault(f"no Dask scheduler answers at {address}: {type(exc).__name__}") from None
    if not dask_adapter.is_scheduler(reply):
        raise Fault(f"no Dask scheduler answers at {address} (something else listens there)")
