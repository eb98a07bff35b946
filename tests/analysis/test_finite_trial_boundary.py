"""``limit_for_finite_trials`` returns a boundary: its cut-off converges on finite trials and
one 0.1 % higher does not; on Example 7's multi-loop design it is the README's 0.0464 pi.

The verdicts are recomputed with a lifted trial map built here from powers of ``A`` (Markov
parameters ``C A^(k-1) B``) and the Butterworth impulse response from scipy, not with
:mod:`mimoilc.analysis.lifted`. Finite-trial convergence is not monotone in the cut-off in
general, so only the boundary property is asserted, not that every lower cut-off converges.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import scipy.signal

from mimoilc import default_grid, design_multiloop_zpetc, limit_for_finite_trials, tune_q
from mimoilc.studies.example7.model import example7_plant

README = Path(__file__).resolve().parents[2] / "README.md"
MARGIN = 0.05  # the study's FINITE_MARGIN


def _toeplitz(h):
    N, p, q = h.shape
    M = np.zeros((N * p, N * q))
    for k in range(N):
        for l in range(k + 1):
            M[k * p:(k + 1) * p, l * q:(l + 1) * q] = h[k - l]
    return M


def _markov(A, B, C, D, N):
    h = np.empty((N,) + np.shape(D))
    h[0] = D
    AkB = np.asarray(B, float)
    for k in range(1, N):
        h[k] = C @ AkB
        AkB = A @ AkB
    return h


@pytest.fixture(scope="module")
def example7():
    g = example7_plant()
    L = design_multiloop_zpetc(g).filter
    t = tune_q(g, L, 2, criterion="E8", w=default_grid(6000))
    return g, L, t


def _reference_rho(g, L, N):
    """``wc, passes -> spectral radius of Q_N (I - L_N G_N)``, Q = q I, 2nd-order Butterworth."""
    G = _toeplitz(_markov(g.A, g.B, g.C, g.D, N))
    lb = L.lbar
    Lm = _toeplitz(_markov(lb.A, lb.B, lb.C, lb.D, N))
    p = L.preview
    Ln = np.zeros_like(Lm)
    Ln[:(N - p) * 2] = Lm[p * 2:]
    A = np.eye(2 * N) - Ln @ G
    imp = np.zeros(N)
    imp[0] = 1.0

    def rho(wc, passes):
        t = scipy.signal.sosfilt(scipy.signal.butter(2, wc / np.pi, output="sos"), imp)
        T = _toeplitz(t[:, None, None])[:, :]
        QN = T.T @ T if passes == "forward-backward" else T @ T.T
        return float(np.max(np.abs(np.linalg.eigvals(np.kron(QN, np.eye(2)) @ A))))

    return rho


def _check_boundary(g, L, t, N, n_bisect, margin=MARGIN):
    res = limit_for_finite_trials(g, L, t, N, margin=margin, n_bisect=n_bisect)
    rho = _reference_rho(g, L, N)
    bound = 1 - margin
    assert res.cutoff < t.cutoff  # the E8 cut-off itself diverges on these trials
    assert rho(t.cutoff, "forward-backward") >= bound
    assert rho(t.cutoff, "backward-forward") >= bound
    # the returned cut-off converges with the returned pass order ...
    r = rho(res.cutoff, res.filter.passes)
    assert r < bound
    assert res.finite_spectral_radius == pytest.approx(r, rel=1e-6)
    return res, rho, bound


def test_boundary_on_short_trials(example7):
    g, L, t = example7
    # on 60 samples the E8 cut-off gives spectral radius 0.79: a bound of 0.75 makes the
    # search run (the study's 0.95 needs N = 200, in the slow test below)
    res, rho, bound = _check_boundary(g, L, t, 60, n_bisect=10, margin=0.25)
    # ... and 0.1 % higher does not, with either pass order
    hi = 1.001 * res.cutoff
    assert min(rho(hi, "forward-backward"), rho(hi, "backward-forward")) >= bound


@pytest.mark.slow
def test_example7_multiloop_boundary_is_the_readme_value(example7):
    g, L, t = example7
    N = 200  # the study's FINITE_N
    fine, rho, bound = _check_boundary(g, L, t, N, n_bisect=10)
    hi = 1.001 * fine.cutoff
    assert min(rho(hi, "forward-backward"), rho(hi, "backward-forward")) >= bound
    # the study's call (default n_bisect = 8): within its documented bracket of the boundary
    study = limit_for_finite_trials(g, L, t, N, margin=MARGIN)
    assert rho(study.cutoff, study.filter.passes) < bound
    assert study.cutoff <= fine.cutoff * (1 + 1e-12)
    assert fine.cutoff <= study.cutoff * 2 ** (2.0 ** -8) * (1 + 1e-12)
    # and that is the number the README's Example 7 table reports
    row = next(line for line in README.read_text().splitlines()
               if line.startswith("| multi-loop ZPETC, `Q = q I`, E8"))
    readme = float(re.findall(r"([0-9.]+) pi", row)[1])
    assert f"{study.cutoff / np.pi:.4f}" == f"{readme:.4f}"
