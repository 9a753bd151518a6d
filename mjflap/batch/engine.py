"""Where batch work runs: in this process, or on a Dask cluster.

:class:`Engine` maps a function over items on a ``dask.distributed`` client:
an existing scheduler (``--scheduler ADDRESS``, e.g. one started by
``dask-jobqueue`` on SLURM) or, by default, a :class:`~distributed.LocalCluster`
of one single-threaded worker process per core of this machine. Each task's
result is fetched to this process as soon as it finishes (``as_completed``),
handed to ``on_result`` (which may persist it) and released from the cluster,
so a worker that dies later loses nothing finished; Dask reschedules the tasks
a lost worker was running. Results come back in the items' order, whatever
order the tasks finished in, so a reduction over them is the serial one: with
functions that depend only on their item (seeds inside the item), a
distributed run equals a serial run bit for bit. ``Engine(serial=True)`` runs
the same calls in this process, one after the other.

An engine is a *mapper*: ``engine(function, items)`` is ``engine.map(function,
items)``, a drop-in for the builtin ``map`` where a loop takes one.
"""

from __future__ import annotations

import argparse
import os
import uuid
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from mjflap.errors import InputError

__all__ = ["Engine", "add_engine_arguments", "chunks", "default_workers", "engine_from_arguments",
           "local_worker_environment"]


def default_workers() -> int:
    """Cores this process may run on (the default LocalCluster's worker count).

    Returns
    -------
    int
        ``len(os.sched_getaffinity(0))`` where available, else ``os.cpu_count()``.
    """
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def local_worker_environment():
    """Dask configuration for LocalCluster workers: one BLAS/OpenMP thread each,
    and glibc's malloc left as it is.

    distributed's default also sets ``MALLOC_TRIM_THRESHOLD_`` in every worker;
    setting it switches off glibc's dynamic mmap threshold (mallopt(3)), so every
    array above 128 KiB is mmap'ed and page-faulted afresh: a tethered wingbeat
    at 4000 samples ran ~20-50 % slower in a worker than in this process.

    The workers' statistical profiler (a thread sampling every task's stack
    every 10 ms, for the dashboard) is off too: the tasks here are long
    numerical loops, and the sampling cost CPU time in every worker.

    Returns
    -------
    contextlib.AbstractContextManager
        ``dask.config.set`` of ``distributed.nanny.pre-spawn-environ`` and
        ``distributed.worker.profile.enabled``.
    """
    import dask.config

    one = {"OMP_NUM_THREADS": 1, "MKL_NUM_THREADS": 1, "OPENBLAS_NUM_THREADS": 1}
    return dask.config.set({"distributed.nanny.pre-spawn-environ": one,
                            "distributed.worker.profile.enabled": False})


class Engine:
    """A mapper over a Dask cluster, or over nothing (serial).

    Parameters
    ----------
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``); default a
        new LocalCluster, closed with the engine.
    workers : int, optional
        Worker processes of the LocalCluster (default :func:`default_workers`);
        not with ``scheduler``.
    serial : bool, optional
        Run every call in this process, in order (no Dask at all).
    client : distributed.Client, optional
        Use this client (not closed with the engine); for tests and callers
        that manage their own cluster.
    progress : callable, optional
        ``progress(done, total)`` after each finished task of every
        :meth:`map` that does not give its own.
    """

    def __init__(self, scheduler: str | None = None, workers: int | None = None, *,
                 serial: bool = False, client: Any = None,
                 progress: Callable[[int, int], None] | None = None) -> None:
        if workers is not None and (not isinstance(workers, int) or workers < 1):
            raise InputError(f"--workers must be an integer >= 1, got {workers!r}")
        if serial and (scheduler or workers or client is not None):
            raise InputError("--serial runs in this process; drop --scheduler/--workers")
        if scheduler and workers:
            raise InputError("--workers sizes the local cluster; an existing --scheduler "
                             "brings its own workers: give one of them")
        self.serial = serial
        self.progress = progress
        self._own = client is None and not serial
        self._cluster = None
        self.client = client
        if self._own:
            self.client = self._connect(scheduler, workers)

    def _connect(self, scheduler: str | None, workers: int | None):
        import logging

        from distributed import Client, LocalCluster

        if scheduler:
            return Client(scheduler, timeout="30s")
        with local_worker_environment():
            self._cluster = LocalCluster(n_workers=workers or default_workers(),
                                         threads_per_worker=1, processes=True,
                                         dashboard_address=None, silence_logs=logging.ERROR)
        return Client(self._cluster)

    @property
    def workers(self) -> int:
        """Workers the tasks spread over now (1 when serial)."""
        if self.serial:
            return 1
        return len(self.client.scheduler_info(n_workers=-1)["workers"])

    def describe(self) -> str:
        """Where the tasks run, for a report.

        Returns
        -------
        str
            ``"serial"`` or ``"dask <scheduler address>, N workers"``.
        """
        if self.serial:
            return "serial"
        return f"dask {self.client.scheduler.address}, {self.workers} workers"

    def map(self, function: Callable[[Any], Any], items: Iterable[Any], *,
            on_result: Callable[[int, Any], None] | None = None,
            progress: Callable[[int, int], None] | None = None, name: str = "mjflap"
            ) -> list:
        """``[function(item) for item in items]``, the calls spread over the cluster.

        Parameters
        ----------
        function : callable
            A picklable, module-level function of one item (its result picklable).
        items : iterable
            The tasks' arguments.
        on_result : callable, optional
            ``on_result(index, result)``, called in this process as each task
            finishes (in completion order), e.g. to write the result to disk.
        progress : callable, optional
            ``progress(done, total)`` after each finished task (default the
            engine's).
        name : str, optional
            Prefix of the Dask task keys.

        Returns
        -------
        list
            The results in the items' order.

        Raises
        ------
        Exception
            The first task's exception (the other tasks are cancelled).
        """
        items = list(items)
        total = len(items)
        progress = self.progress if progress is None else progress
        results: list = [None] * total
        if self.serial:
            for i, item in enumerate(items):
                results[i] = function(item)
                self._done(i, results[i], on_result, progress, i + 1, total)
            return results
        from distributed import as_completed

        tag = uuid.uuid4().hex[:12]  # keys unique on a shared scheduler
        keys = [f"{name}-{tag}-{i}" for i in range(total)]
        futures = self.client.map(function, items, key=keys, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        done = 0
        try:
            for future in as_completed(futures):
                i = index[future.key]
                results[i] = future.result()
                future.release()  # fetched: nothing left to lose on a worker
                done += 1
                self._done(i, results[i], on_result, progress, done, total)
        except BaseException:
            self.client.cancel(futures)
            raise
        return results

    @staticmethod
    def _done(i, result, on_result, progress, done, total) -> None:
        if on_result is not None:
            on_result(i, result)
        if progress is not None:
            progress(done, total)

    def __call__(self, function: Callable[[Any], Any], items: Iterable[Any]) -> list:
        """The mapper protocol: :meth:`map` without options.

        Parameters
        ----------
        function : callable
            As for :meth:`map`.
        items : iterable
            As for :meth:`map`.

        Returns
        -------
        list
            The results in the items' order.
        """
        return self.map(function, items)

    def close(self) -> None:
        """Close the client and the LocalCluster this engine started (if any)."""
        if self._own and self.client is not None:
            self.client.close()
            if self._cluster is not None:
                self._cluster.close()
        self.client = self._cluster = None
        self._own = False

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def add_engine_arguments(parser: argparse.ArgumentParser) -> None:
    """``--scheduler``, ``--workers``, ``--serial`` (the options of :class:`Engine`).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        A subcommand's parser.
    """
    g = parser.add_argument_group("where it runs (Dask)")
    g.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler, e.g. "
                   "tcp://host:8786 (dask-jobqueue on SLURM: see the README); default a "
                   "local cluster of one worker process per core")
    g.add_argument("--workers", metavar="N", help="worker processes of the local cluster "
                   f"(default {default_workers()}, the cores here)")
    g.add_argument("--serial", action="store_true", help="no Dask: run every task in this "
                   "process (the same numbers)")


def engine_from_arguments(args: argparse.Namespace,
                          progress: Callable[[int, int], None] | None = None) -> Engine:
    """The :class:`Engine` of ``--scheduler/--workers/--serial``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options of :func:`add_engine_arguments`.
    progress : callable, optional
        The engine's ``progress(done, total)``.

    Returns
    -------
    Engine
        Connected (close it, or use it as a context manager).

    Raises
    ------
    InputError
        For a non-integer or non-positive ``--workers`` or contradicting options.
    """
    workers = None
    if args.workers is not None:
        try:
            workers = int(args.workers)
        except ValueError:
            raise InputError(f"--workers must be an integer >= 1, got {args.workers!r}") from None
    return Engine(args.scheduler, workers, serial=args.serial, progress=progress)


def chunks(items: Sequence[Any], size: int) -> list[list[Any]]:
    """``items`` in consecutive lists of ``size`` (the last shorter): fewer, larger tasks.

    Parameters
    ----------
    items : sequence
        Anything.
    size : int
        Items per chunk, >= 1.

    Returns
    -------
    list of list
        The chunks, in order.
    """
    return [list(items[i:i + size]) for i in range(0, len(items), size)]
