"""The compiled modal sums (``core.modal_sum``), the shared unit-circle points and Q's gain,
each against a computation written differently: one dense solve of ``(zI - A) x = B`` per
point (``conftest.direct_freqresp`` or ``numpy.linalg.solve``), ``numpy.exp``,
``scipy.signal.sosfreqz``. Tolerances: norm-wise relative ``1e-11`` for well-conditioned
forms (the same as ``test_evaluate_fast.py``)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from conftest import direct_freqresp, flint_response, random_stable_model

from mimoilc import StateSpaceModel, ZeroPhaseFilter
from mimoilc.core import evaluate as ev
from mimoilc.core import modal_sum as ms

W = np.r_[0.0, np.geomspace(1e-4, np.pi, 301)]


def _solve(m, z):
    n = m.n_states
    return np.array([m.C @ np.linalg.solve(zk * np.eye(n) - m.A, m.B) + m.D for zk in z])


def _near_zero_cluster_model(rng, n_fast=6, n_slow=4, p=2, q=2):
    """Eigenvalues within 0.012 of zero, strongly coupled (a truncated FIR part, as in the
    balanced printer filter): the eigenvector basis is refused, the block-modal form sums the
    cluster as a series in 1/z."""
    S = np.diag(rng.uniform(-0.01, 0.01, n_fast)) + 0.5 * np.triu(
        rng.standard_normal((n_fast, n_fast)), 1)
    slow = random_stable_model(rng, n_slow, n_slow, n_slow, radius=0.95).A
    A = np.block([[S, 0.1 * rng.standard_normal((n_fast, n_slow))],
                  [np.zeros((n_slow, n_fast)), slow]])
    Qr = np.linalg.qr(rng.standard_normal((A.shape[0],) * 2))[0]
    A = Qr @ A @ Qr.T
    n = A.shape[0]
    return StateSpaceModel(A, rng.standard_normal((n, q)), rng.standard_normal((p, n)),
                           rng.standard_normal((p, q)), 1e-3)


def test_unit_points_are_exp_jw():
    w = np.linspace(0.0, np.pi, 1001)
    assert np.abs(ev.unit_points(w) - np.exp(1j * w)).max() <= 4e-16


@pytest.mark.parametrize("n, p, q", [(1, 1, 1), (16, 2, 2), (30, 3, 2), (12, 3, 3)])
def test_entries_match_direct_solves(rng, n, p, q):
    m = random_stable_model(rng, n, p, q, radius=0.98)
    ref = direct_freqresp(m.A, m.B, m.C, m.D, W)
    z = ev.unit_points(W)
    got = ev.response_entries(m, z, unit=True)
    assert got.shape == (p * q, W.size)
    assert np.abs(got.T.reshape(-1, p, q) - ref).max() <= 1e-11 * np.abs(ref).max()
    # unit=False (general points): the same numbers on the circle
    np.testing.assert_allclose(ev.response_entries(m, z), got, rtol=1e-12, atol=1e-13 * np.abs(
        ref).max())


def test_delay_chain_powers_and_real_block(rng):
    """A delay chain (exact zero cluster: powers of conj(z)) after a model with a real pole:
    the real-coefficient product and the complex one together."""
    g = StateSpaceModel.from_zpk([0.3], [0.8, 0.5 + 0.4j, 0.5 - 0.4j], 0.7, 1e-3)
    m = StateSpaceModel.delay(6, 1, 1e-3) @ g
    plan = ev._plan(m._modal)
    assert plan.powers_c or plan.powers_r
    ref = direct_freqresp(m.A, m.B, m.C, m.D, W)
    assert np.abs(m.freqresp(W) - ref).max() <= 1e-11 * np.abs(ref).max()
    z = np.r_[2.0 + 1j, -3.0, 0.5j]  # off the circle: reciprocals, not conjugates
    np.testing.assert_allclose(m.evaluate(z), _solve(m, z), rtol=1e-10)


def test_exactly_zero_terms_are_dropped_without_changing_the_sum():
    form = ev.ModalForm(np.array([0.5, -0.2 + 0.3j, -0.2 - 0.3j]), np.zeros((0, 2), int), [],
                        np.array([[1.0 + 0j], [0.0], [2.0 - 1j]]))
    plan = ms.sum_plan(form)
    assert plan.n_functions == 2 and plan.lam_r.tolist() == [0.5]
    z = np.exp(1j * np.linspace(0, np.pi, 7))
    ref = 1.0 / (z - 0.5) + (2.0 - 1j) / (z - (-0.2 - 0.3j))
    np.testing.assert_allclose(ms.evaluate_sum(plan, np.zeros(1), z, unit=True)[0], ref,
                               rtol=1e-14)


@pytest.mark.parametrize("seed", [1, 4, 5])
def test_near_zero_cluster_is_a_series_and_exact_inside_the_circle(seed):
    m = _near_zero_cluster_model(np.random.default_rng(20240917 + seed))
    lam, V = np.linalg.eig(m.A)
    assert np.linalg.cond(V) > ev.MAX_BASIS_COND  # the plain modal route is refused
    form = m._modal
    assert form is not None and form.series and form.cond <= 1e3
    ref = direct_freqresp(m.A, m.B, m.C, m.D, W)
    assert np.abs(m.freqresp(W) - ref).max() <= 1e-11 * np.abs(ref).max()
    # coefficients from the extended-precision split: per frequency within 1e-13 of the
    # exact response (ball arithmetic)
    w = W[::10]
    exact = flint_response(m, w)
    err = np.abs(m.freqresp(w) - exact).max(axis=(1, 2)) / np.abs(exact).max(axis=(1, 2))
    assert err.max() <= 1e-13
    # inside the unit circle the truncated series does not hold: the cluster's solve instead
    z = np.r_[0.5, 0.3j, -0.2 + 0.1j, 1.5, np.exp(0.4j)]
    exact = _solve(m, z)
    np.testing.assert_allclose(m.evaluate(z), exact, rtol=1e-9)


@pytest.mark.parametrize("order, cutoff, squared", [(1, 0.3, False), (3, 0.11, False),
                                                    (4, 1.5, True), (2, 0.02, False)])
def test_q_gain_on_circle_is_sosfreqz_squared(order, cutoff, squared):
    Q = ZeroPhaseFilter.butterworth(order, cutoff, 2, 1e-3, squared=squared)
    w = np.linspace(0.0, np.pi, 2001)
    ref = np.abs(scipy.signal.sosfreqz(Q.sos, w)[1]) ** 2
    got = Q.gain_on_circle(np.exp(1j * w))
    assert np.all(got >= 0)
    big = ref > 1e-12
    np.testing.assert_allclose(got[big], ref[big], rtol=1e-10)
    assert np.abs(got - ref).max() <= 1e-13
    np.testing.assert_allclose(Q.scalar_response(w), got, rtol=1e-12, atol=1e-300)


def test_q_gain_of_plain_coefficients():
    Q = ZeroPhaseFilter([0.2, 0.3, -0.1, 0.05], [1.0, -0.5, 0.06, 0.01], 1, 1e-3)
    w = np.linspace(0.0, np.pi, 501)
    ref = np.abs(scipy.signal.freqz(Q.b, Q.a, worN=w)[1]) ** 2
    np.testing.assert_allclose(Q.gain_on_circle(np.exp(1j * w)), ref, rtol=1e-11)
    assert np.allclose(ZeroPhaseFilter.identity(2, 1e-3).gain_on_circle(np.exp(1j * w)), 1.0)


@pytest.mark.parametrize("refine_cond", [10.0, None])
def test_moderately_conditioned_basis_gets_extended_precision_residues(rng, monkeypatch,
                                                                        refine_cond):
    """Close, coupled pole pairs (basis condition ~700). With the refinement threshold lowered
    below that condition, the residues come from the extended-precision decomposition and per
    frequency the response is within 2e-13 of the exact one; at the default threshold (above
    700: the refinement costs about 0.1 s per model, paid by every design that builds small
    models) the double-precision decomposition errs by about 6.5e-13 (residues lose the digits
    the condition costs), within 1e-12. Conjugate poles and residues stay exact pairs (the
    simulation pairs them)."""
    if refine_cond is not None:
        monkeypatch.setattr(ev, "REFINE_COND", refine_cond)
    blocks = []
    for r, t in ((0.99, 0.05), (0.95, 0.4), (0.9, 1.2)):
        lam = r * np.exp(1j * t)
        R = np.array([[lam.real, lam.imag], [-lam.imag, lam.real]])
        blocks.append(np.block([[R, 0.3 * np.eye(2)], [np.zeros((2, 2)), R * (1 + 1e-3)]]))
    A = scipy.linalg.block_diag(*blocks)
    S = np.linalg.qr(rng.standard_normal((12, 12)))[0]
    m = StateSpaceModel(S @ A @ S.T, rng.standard_normal((12, 2)), rng.standard_normal((2, 12)),
                        rng.standard_normal((2, 2)), 1e-3)
    form = m._modal
    assert (ev.REFINE_COND < form.cond) == (refine_cond is not None)
    assert form.cond <= ev.MAX_BASIS_COND and not form.powers
    w = np.r_[0.0, np.geomspace(1e-3, np.pi, 60), 0.05, 0.4, 1.2]
    exact = flint_response(m, w)
    err = np.abs(m.freqresp(w) - exact).max(axis=(1, 2)) / np.abs(exact).max(axis=(1, 2))
    assert err.max() <= (2e-13 if refine_cond is not None else 1e-12)
    upper = np.sort_complex(form.lam[form.lam.imag > 0])
    lower = np.sort_complex(np.conj(form.lam[form.lam.imag < 0]))
    np.testing.assert_array_equal(upper, lower)


def test_only_near_zero_eigenvalues_keep_a_valid_form(rng):
    """Every eigenvalue in the near-zero cluster (no slow modes): the extended split has no
    residues to compute; the form still evaluates exactly."""
    n = 5
    A = np.diag(rng.uniform(-0.01, 0.01, n)) + 0.5 * np.triu(rng.standard_normal((n, n)), 1)
    m = StateSpaceModel(A, rng.standard_normal((n, 2)), rng.standard_normal((1, n)),
                        np.zeros((1, 2)), 1e-3)
    ref = direct_freqresp(m.A, m.B, m.C, m.D, W)
    assert np.abs(m.freqresp(W) - ref).max() <= 1e-11 * np.abs(ref).max()
