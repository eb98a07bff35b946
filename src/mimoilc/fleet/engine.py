"""Run independent tasks serially, on Dask's local cluster, or on an existing Dask cluster.

The work is a function ``fn(item) -> result`` over a list of items. Items are grouped into
chunks (a Dask task is one chunk) so that scheduling overhead stays small against the work:
about four chunks per worker, which keeps the workers busy to the end while each task still
carries many items in a large sweep. Inside every task the BLAS thread pools are limited to
one thread (:func:`mimoilc.core.threads.one_blas_thread`, the library's one limiter: every
BLAS loaded when the task starts, and one loaded later, such as slycot's, at the library's next
use of the limiter, e.g. in the H-infinity synthesis; OpenMP pools are left alone),
under every scheduler, so that

- no result depends on how many threads BLAS happened to use (results are identical row for
  row whichever scheduler ran them), and
- ``N`` single-threaded workers never oversubscribe ``N`` cores.

Schedulers:

``"synchronous"``
    In this process, one item after the other (no Dask needed).
``"threads"``
    A ``dask.distributed.LocalCluster`` with one worker process and ``workers`` threads (useful
    when the work releases the GIL; mimoilc's designs mostly do not, so prefer processes).
``"processes"``
    A ``LocalCluster`` of ``workers`` single-threaded worker processes (default: the number of
    cores).
``"tcp://HOST:PORT"``
    An existing cluster (``dask scheduler`` and ``dask worker`` started elsewhere): the same
    tasks are sent there unchanged.

A task whose worker dies is re-run by Dask on another worker (Dask's ``allowed-failures``);
a task that still fails is not dropped: each of its items comes back as a :class:`TaskFailure`
naming the cause, so the caller can report exactly which rows are missing.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from mimoilc import _validate
from mimoilc.core.threads import one_blas_thread

# chunk_indices, dask_available and overhead_fraction are helpers of run_tasks and of the
# benchmarks (importable, not part of the API)
__all__ = ["SCHEDULERS", "TaskFailure", "run_tasks"]

#: The named schedulers (an address ``tcp://HOST:PORT`` is accepted too).
SCHEDULERS = ("synchronous", "threads", "processes")


@dataclass(frozen=True)
class TaskFailure:
    """An item whose task could not be completed (the worker died, the scheduler was lost).

    Parameters
    ----------
    index : int
        Position of the item in the input list.
    reason : str
        What went wrong, as Dask reported it.

    Examples
    --------
    :func:`run_tasks` returns one in place of a result that was lost; check for it:

    >>> results = [1.0, TaskFailure(1, "worker died"), 3.0]
    >>> [r.index for r in results if isinstance(r, TaskFailure)]
    [1]
    """

    index: int
    reason: str


def dask_available() -> bool:
    """Whether ``dask.distributed`` can be imported (the ``mimoilc[dask]`` extra)."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def chunk_indices(n_items: int, n_workers: int, per_worker: int = 4) -> list[list[int]]:
    """Split ``range(n_items)`` into about ``per_worker * n_workers`` contiguous chunks.

    Examples
    --------
    >>> chunk_indices(10, 2, per_worker=2)
    [[0, 1, 2], [3, 4, 5], [6, 7], [8, 9]]
    """
    if n_items == 0:
        return []
    n_chunks = max(1, min(n_items, per_worker * max(1, n_workers)))
    size, extra = divmod(n_items, n_chunks)
    out, start = [], 0
    for k in range(n_chunks):
        stop = start + size + (1 if k < extra else 0)
        out.append(list(range(start, stop)))
        start = stop
    return out


def _run_chunk(fn: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
    """One Dask task: ``fn`` over ``items`` with BLAS limited to one thread."""
    with one_blas_thread():
        return [fn(x) for x in items]


def _check_scheduler(scheduler: str) -> str:
    if isinstance(scheduler, str) and scheduler.startswith("tcp://"):
        return scheduler
    return _validate.choice(scheduler, SCHEDULERS + ("tcp://HOST:PORT",), "scheduler")


def run_tasks(fn: Callable[[Any], Any], items: Sequence[Any], *,
              scheduler: str = "synchronous", workers: int | None = None,
              progress: Callable[[int], None] | None = None,
              notice: Callable[[str], None] | None = None) -> list[Any]:
    """``[fn(x) for x in items]``, in order, on the chosen scheduler.

    Parameters
    ----------
    fn : callable
        A module-level function (it is pickled to the workers) of one item.
    items : sequence
        The inputs; small and picklable (file names, specs).
    scheduler : str
        ``"synchronous"``, ``"threads"``, ``"processes"`` or ``"tcp://HOST:PORT"``.
    workers : int, optional
        Workers of a local cluster (default: ``os.cpu_count()``); ignored for an address.
    progress : callable, optional
        Called with the number of items finished each time a task completes.
    notice : callable, optional
        Called with one line when the sweep cannot run as asked (no Dask: serially).

    Returns
    -------
    list
        One entry per item, in input order: ``fn``'s result, or a :class:`TaskFailure`.

    Raises
    ------
    OptionError
        An unknown scheduler or a worker count below 1.

    Examples
    --------
    >>> run_tasks(abs, [-1, 2, -3])
    [1, 2, 3]
    """
    scheduler = _check_scheduler(scheduler)
    items = list(items)
    n_workers = _validate.integer(workers if workers is not None else (os.cpu_count() or 1),
                                  "workers", minimum=1)
    if scheduler != "synchronous" and not dask_available():
        if notice is not None:
            notice("dask.distributed is not installed (pip install 'mimoilc[dask]'): "
                   "running the sweep serially in this process")
        scheduler = "synchronous"
    if scheduler == "synchronous":
        out = []
        with one_blas_thread():
            for x in items:
                out.append(fn(x))
                if progress is not None:
                    progress(1)
        return out
    return _run_distributed(fn, items, scheduler, n_workers, progress)


def _run_distributed(fn, items, scheduler, n_workers, progress):
    import logging

    from distributed import Client, LocalCluster, as_completed

    cluster = None
    quiet = logging.ERROR  # Dask's worker start/stop notices are not the user's business
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Dask's dashboard/port notices
        if scheduler.startswith("tcp://"):
            client = Client(scheduler, timeout="10s")
            n_workers = max(1, len(client.scheduler_info().get("workers", {})))
        elif scheduler == "threads":
            cluster = LocalCluster(n_workers=1, threads_per_worker=n_workers, processes=False,
                                   dashboard_address=None, silence_logs=quiet)
            client = Client(cluster)
        else:
            cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=quiet)
            client = Client(cluster)
    try:
        chunks = chunk_indices(len(items), n_workers)
        futures = [client.submit(_run_chunk, fn, [items[i] for i in idx], pure=False)
                   for idx in chunks]
        index_of = {f.key: idx for f, idx in zip(futures, chunks)}
        out: list[Any] = [None] * len(items)
        for fut in as_completed(futures):
            idx = index_of[fut.key]
            try:
                res = fut.result()
            except Exception as exc:  # a lost worker or scheduler: report, never drop
                reason = f"{type(exc).__name__}: {exc}"
                res = [TaskFailure(i, reason) for i in idx]
            for i, r in zip(idx, res):
                out[i] = r
            if progress is not None:
                progress(len(idx))
        return out
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def overhead_fraction(busy_seconds: float, wall_seconds: float, n_workers: int) -> float:
    """``1 - busy / (wall * workers)``: the share of worker time not spent on items.

    Examples
    --------
    >>> round(overhead_fraction(9.0, 5.0, 2), 6)
    0.1
    """
    cap = wall_seconds * max(1, n_workers)
    return float(max(0.0, 1.0 - busy_seconds / cap)) if cap > 0 else math.nan
