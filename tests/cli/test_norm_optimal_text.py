"""``mimoilc design --method norm-optimal``: the text line of the lifted contraction says what was
computed (the largest eigenvalue below 1 of a symmetric matrix), and its number is that
eigenvalue, computed here from a lifted model built sample by sample (conftest's naive
recursion) and an independent solve."""

from __future__ import annotations

import re

import numpy as np
import pytest
from conftest import mass_chain_sp, naive_lifted

import mimoilc as mi
from mimoilc.cli import main
from mimoilc.learning.norm_optimal_design import design_norm_optimal


def test_text_names_the_eigenvalue_problem_and_claims_no_exactness(tmp_path, capsys):
    m = mi.StateSpaceModel.from_zpk([0.5], [0.8, 0.3], 0.4, 1e-3).append(
        mi.StateSpaceModel.from_zpk([], [0.6], 0.7, 1e-3))
    plant = tmp_path / "p.npz"
    np.savez(plant, A=m.A, B=m.B, C=m.C, D=m.D, Ts=m.Ts)
    N, wd = 30, np.array([0.2, 0.5])
    assert main(["design", str(plant), "--method", "norm-optimal", "--trial-length", str(N),
                 "--weight-change", "0.2", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "exact" not in out
    line = next(s for s in out.splitlines() if "Wd^1/2 M^-1 Wd^1/2" in s)
    assert f"for N = {N}" in line and "symmetric 60 x 60 matrix" in line
    value = float(re.search(r"design model: ([0-9.e+-]+) ", line).group(1))
    # independent: M = G^T G + Wd (We = 1, Wf = 0); Wd^1/2 M^-1 Wd^1/2 by a solve, its spectrum
    G = naive_lifted(m, N)
    d = np.tile(wd, N)
    M = G.T @ G + np.diag(d)
    X = np.sqrt(d)[:, None] * np.linalg.solve(M, np.diag(np.sqrt(d)))
    ev = np.linalg.eigvalsh(0.5 * (X + X.T))
    ref = ev[ev < 1 - 1e-9].max()
    assert value == pytest.approx(ref, rel=1e-3)  # printed with 4 digits, or more near 1


def test_contractions_near_one_keep_the_digits_that_matter(tmp_path, capsys):
    """A 3 x 3 chain of masses closed by lead loops (tiny default change weights): the slowest
    contractions are below 1 by less than 1e-4; they must not print as "1". The frequency-domain
    one sits at Nyquist, where |SP| is 2e-10: 1 - 1.8e-35, which no double holds, so it is
    printed as "1 - gap" with the gap computed without cancellation (checked here against
    python-control's response at Nyquist: gap = s^2 / (1 + s^2), s the smallest singular value
    of We^1/2 SP Wd^-1/2)."""

    sp = mass_chain_sp()
    plant = tmp_path / "chain.npz"
    np.savez(plant, A=sp.A, B=sp.B, C=sp.C, D=sp.D, Ts=sp.Ts)
    N = 100
    d = design_norm_optimal(sp, N)
    assert 1 - 1e-4 < d.contraction_lifted < 1
    assert 0 < d.contraction_slowest_gap < 1e-4 and d.contraction_slowest <= 1
    assert d.contraction_slowest_hz == pytest.approx(0.5 / sp.Ts)
    G = np.asarray(sp.to_control().frequency_response(np.pi / sp.Ts).complex).reshape(3, 3)
    H = np.sqrt(d.weight_error)[:, None] * G / np.sqrt(d.weight_change)[None, :]
    s = np.linalg.svd(H, compute_uv=False)[-1]
    assert d.contraction_slowest_gap == pytest.approx(s * s / (1 + s * s), rel=1e-3)
    assert main(["design", str(plant), "--method", "norm-optimal", "--trial-length",
                 str(N)]) == 0
    out = capsys.readouterr().out
    for line in out.splitlines():
        assert not re.search(r"(?<![0-9.])1 (at|\()", line), line
    lifted = float(re.search(r"design model: ([0-9.e+-]+) ", out).group(1))
    assert lifted < 1 and lifted == pytest.approx(d.contraction_lifted, abs=1e-12)
    gap = float(re.search(r"to 1 - ([0-9.e+-]+) at", out).group(1))
    assert gap == pytest.approx(d.contraction_slowest_gap, rel=0.05)  # printed with 2 digits
