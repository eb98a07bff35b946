"""Shared fixtures and independent reference helpers for the foundation tests.

The helpers here are deliberately naive re-implementations (a sample-by-sample state recursion,
a direct transfer-matrix evaluation with ``numpy.linalg.solve`` per frequency) so that the fast
library routines are checked against something written differently.
"""

from __future__ import annotations

import numpy as np
import pytest

from mimoilc import StateSpaceModel


def random_stable_model(rng, n, p, q, Ts=1e-3, radius=0.95, with_d=True):
    """A random stable ``(A, B, C, D)`` with spectral radius ``radius`` (real A, complex poles)."""
    A = rng.standard_normal((n, n))
    A *= radius / np.max(np.abs(np.linalg.eigvals(A)))
    B = rng.standard_normal((n, q))
    C = rng.standard_normal((p, n))
    D = rng.standard_normal((p, q)) if with_d else np.zeros((p, q))
    return StateSpaceModel(A, B, C, D, Ts)


def naive_simulate(A, B, C, D, u):
    """``x[k+1] = A x[k] + B u[k]``, ``y[k] = C x[k] + D u[k]`` from ``x[0] = 0``, one sample at a time."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (A, B, C, D))
    x = np.zeros(A.shape[0])
    y = np.empty((u.shape[0], C.shape[0]))
    for k in range(u.shape[0]):
        y[k] = C @ x + D @ u[k]
        x = A @ x + B @ u[k]
    return y


def direct_freqresp(A, B, C, D, w):
    """``C (e^{jw} I - A)^-1 B + D`` by one dense solve per frequency (no Hessenberg form)."""
    n = A.shape[0]
    out = np.empty((len(w), C.shape[0], B.shape[1]), dtype=complex)
    for k, wk in enumerate(w):
        out[k] = C @ np.linalg.solve(np.exp(1j * wk) * np.eye(n) - A, B) + D
    return out


@pytest.fixture
def rng():
    return np.random.default_rng(20240917)


@pytest.fixture
def mimo14(rng):
    """A random stable 2x2 model with 14 states (the benchmark size)."""
    return random_stable_model(rng, 14, 2, 2, Ts=1e-3, radius=0.97)


@pytest.fixture
def siso_loop():
    """A stable 1x1 process-sensitivity-like model: 0.2 z / ((z - 0.8)(z - 0.5)), Ts = 1 ms."""
    return StateSpaceModel.from_zpk([0.0], [0.8, 0.5], 0.2, 1e-3)


def sort_roots(z, decimals=6):
    """Roots sorted by rounded real part, then imaginary part (robust to rounding ties)."""
    z = np.asarray(z, dtype=complex)
    return z[np.lexsort((z.imag, np.round(z.real, decimals)))]
