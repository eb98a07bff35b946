"""The fleet's tasks run on one BLAS thread through the library's one limiter.

``run_tasks`` (synchronous) and ``_run_chunk`` (what every Dask task runs) call each item under
:func:`mimoilc.core.threads.one_blas_thread`: inside, threadpoolctl's own report shows every
BLAS library at one thread; afterwards the counts are back; OpenMP pools (if any are loaded)
are not touched (``threadpool_limits(limits=1)``, used before, limited those too).
"""

from __future__ import annotations

import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from mimoilc.core import threads
from mimoilc.fleet import engine
from mimoilc.fleet.engine import run_tasks


def _counts(api):
    return {i["filepath"]: i["num_threads"] for i in threadpool_info() if i["user_api"] == api}


def _seen(_item):
    """Module-level (picklable) task: the thread counts it runs with."""
    return _counts("blas"), _counts("openmp")


@pytest.fixture
def three_blas_threads(monkeypatch):
    monkeypatch.setattr(threads, "_S", threads._State())  # no state left by earlier tests
    with threadpool_limits(limits=3, user_api="blas"):
        counts = _counts("blas")
        assert counts and all(n == 3 for n in counts.values())
        yield counts


def test_synchronous_items_run_on_one_blas_thread(three_blas_threads):
    openmp_before = _counts("openmp")
    out = run_tasks(_seen, [0, 1, 2])
    assert len(out) == 3
    for blas, openmp in out:
        assert set(blas) == set(three_blas_threads)
        assert all(n == 1 for n in blas.values())
        assert openmp == openmp_before  # OpenMP is not the limiter's business
    assert _counts("blas") == three_blas_threads  # restored after the sweep


def test_a_dask_task_runs_on_one_blas_thread(three_blas_threads):
    out = engine._run_chunk(_seen, [0, 1])
    assert all(all(n == 1 for n in blas.values()) for blas, _ in out)
    assert _counts("blas") == three_blas_threads


def test_a_failing_item_still_restores(three_blas_threads):
    def boom(_):
        raise ZeroDivisionError("inside a task")

    with pytest.raises(ZeroDivisionError):
        run_tasks(boom, [0])
    assert _counts("blas") == three_blas_threads


def test_engine_uses_no_threadpool_limits_of_its_own():
    assert not hasattr(engine, "threadpool_limits")
