"""The dense finite-trial facts (a real Schur form and an SVD of maps of ~1000 rows) run on one
BLAS thread: under load two threads took 6x the CPU (measured: dgees 10.0 s against 1.8 s, the
SVD 9.9 s against 1.7 s at n = 1000). Checked by threadpoolctl's report inside the calls, with
every BLAS at 3 threads around them, and the counts back afterwards."""

from __future__ import annotations

import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from mimoilc.analysis import finite_trial, radius
from mimoilc.core import threads


def _counts():
    return {i["filepath"]: i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}


@pytest.fixture
def three_threads(monkeypatch):
    monkeypatch.setattr(threads, "_S", threads._State())
    with threadpool_limits(limits=3, user_api="blas"):
        assert _counts() and all(n == 3 for n in _counts().values())
        yield


def test_dense_radius_facts_on_one_thread(three_threads, monkeypatch):
    seen = []
    real = radius._real_schur

    def spy(M):
        seen.append(set(_counts().values()))
        return real(M)

    monkeypatch.setattr(radius, "_real_schur", spy)
    M = np.random.default_rng(0).standard_normal((40, 40)) / 10
    f = radius.dense_radius_facts(M)
    assert seen == [{1}]
    assert f["spectral_radius"] == pytest.approx(np.max(np.abs(np.linalg.eigvals(M))), rel=1e-12)
    assert set(_counts().values()) == {3}


def test_dense_lifted_norm_on_one_thread(three_threads, monkeypatch):
    from mimoilc import PreviewFilter, StateSpaceModel

    seen = []
    real = np.linalg.norm

    def spy(x, ord=None, *a, **k):
        if ord == 2:
            seen.append(set(_counts().values()))
        return real(x, ord, *a, **k)

    monkeypatch.setattr(finite_trial.np.linalg, "norm", spy)
    sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0)
    L = PreviewFilter(StateSpaceModel([[0.0]], [[1.0]], [[-1.0]], [[2.0]], 1.0), 1)
    lc = finite_trial.lifted_convergence(sp, L, None, 30, method="dense")
    assert seen and all(s == {1} for s in seen)
    assert set(_counts().values()) == {3}
    assert lc.norm >= 0
