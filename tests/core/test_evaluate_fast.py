"""The modal and block-modal evaluation routes against one dense solve per frequency.

``core.evaluate`` turns ``C (zI - A)^-1 B`` into a sum of scalar functions of ``z`` times
constant coefficients (first-order terms, 2x2 blocks, finite power sums for Jordan clusters).
Each route is checked against ``conftest.direct_freqresp`` (``numpy.linalg.solve`` of
``(e^{jw} I - A) X = B`` per frequency, on ``A`` itself): norm-wise relative error at most
``1e-11`` for well-conditioned models; ill-conditioned ones must either be refused (Schur
route) or pass the a posteriori check (``CHECK_RTOL`` against the Schur route).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import direct_freqresp, random_stable_model
from conftest import jordan_model as _jordan

from mimoilc import StateSpaceModel
from mimoilc.core import evaluate as ev

W = np.r_[0.0, np.geomspace(1e-4, np.pi, 401)]


def _rel_err(m, w=W):
    ref = direct_freqresp(m.A, m.B, m.C, m.D, w)
    return np.abs(m.freqresp(w) - ref).max() / np.abs(ref).max()


@pytest.mark.parametrize("n, p, q", [(1, 1, 1), (14, 2, 2), (40, 3, 2), (60, 2, 3)])
def test_modal_route_matches_direct_solves(rng, n, p, q):
    m = random_stable_model(rng, n, p, q, radius=0.97)
    form = m._modal
    assert form is not None and form.pairs.size == 0 and not form.powers
    assert form.cond <= ev.MAX_BASIS_COND
    assert _rel_err(m) <= 1e-11


def test_delay_chain_is_an_exact_power_sum(rng):
    """A delay chain in series with a model: an exact zero cluster, summed in ``1/z``."""
    g = random_stable_model(rng, 8, 2, 2, radius=0.9)
    m = StateSpaceModel.delay(5, 2, 1e-3) @ g
    form = m._modal
    assert form is not None
    assert any(mu == 0 for mu, _ in form.powers)
    assert _rel_err(m) <= 1e-11
    # the pure delay: z^-5 exactly, on and off the unit circle
    d = StateSpaceModel.delay(5, 1, 1e-3)
    z = np.r_[np.exp(1j * W), 2.0 + 1j, -3.0]
    np.testing.assert_allclose(d.evaluate(z)[:, 0, 0], z ** -5.0, rtol=1e-13)


@pytest.mark.parametrize("rotate", [False, True])
def test_jordan_blocks_at_nonzero_eigenvalues(rng, rotate):
    """Defective eigenvalues (Jordan blocks of size 2 and 3) and a semisimple double one."""
    m = _jordan(rng, [(0.8, 3), (0.5, 2), (-0.4, 1), (-0.4, 1), (0.3, 1)], 2, 2,
                rotate=rotate, coupling=0.5)
    assert m._modal is not None
    assert _rel_err(m) <= 1e-10


def test_close_unequal_eigenvalues_form_a_solved_cluster(rng):
    """Three eigenvalues 1e-7 apart with strong coupling: one cluster, solved per point."""
    A = np.diag([0.6, 0.6 + 1e-7, 0.6 + 2e-7]) + np.diag([0.3, 0.3], 1)
    A = np.block([[A, np.zeros((3, 2))], [np.zeros((2, 3)), np.diag([-0.2, 0.1])]])
    m = StateSpaceModel(A, rng.standard_normal((5, 2)), rng.standard_normal((2, 5)),
                        np.zeros((2, 2)), 1e-3)
    form = m._modal
    assert form is not None and [t.shape[0] for t, _, _ in form.solves] == [3]
    assert _rel_err(m) <= 1e-10


def test_hopeless_basis_falls_back_to_schur(rng):
    """A strongly non-normal chain of distinct eigenvalues: refused, Schur route exact."""
    n = 12
    A = np.diag(np.linspace(0.1, 0.9, n)) + 50.0 * np.eye(n, k=1)
    m = StateSpaceModel(A, rng.standard_normal((n, 1)), rng.standard_normal((1, n)),
                        np.zeros((1, 1)), 1e-3)
    assert m._modal is None
    assert _rel_err(m) <= 1e-9


def test_agreement_check_refuses_a_corrupted_form(rng):
    m = StateSpaceModel.delay(3, 1, 1e-3) @ random_stable_model(rng, 4, 1, 1, radius=0.8)
    form = ev.modal_form(m.A, m.B, m.C)
    assert ev._agrees_with_schur(form, m.A, m.B, m.C)
    bad = ev.ModalForm(form.lam, form.pairs, form.powers, form.W * (1 + 1e-4), form.solves)
    assert not ev._agrees_with_schur(bad, m.A, m.B, m.C)


def test_power_series_tail_bound_for_a_non_nilpotent_cluster():
    """``N`` with small eigenvalues (not nilpotent): the truncated series meets its bound."""
    rng = np.random.default_rng(3)
    N = np.triu(rng.standard_normal((6, 6)), 1) + np.diag(rng.uniform(-0.01, 0.01, 6))
    B, C = rng.standard_normal((6, 2)), rng.standard_normal((2, 6))
    Ms = ev._power_series(N.astype(complex), B.astype(complex), C.astype(complex))
    assert Ms is not None and len(Ms) > 6
    z = np.exp(1j * np.linspace(0, np.pi, 50))
    approx = sum(M.reshape(2, 2)[None] * z[:, None, None] ** -(k + 1) for k, M in enumerate(Ms))
    exact = np.array([C @ np.linalg.solve(zk * np.eye(6) - N, B) for zk in z])
    assert np.abs(approx - exact).max() <= 1e-13 * np.abs(exact).max()


def test_double_pole_off_the_circle():
    m = StateSpaceModel.from_zpk([], [0.5, 0.5], 1.0, 1e-3)  # double pole
    z = np.array([0.5 + 1e-3, 2.0, -1.0j])
    np.testing.assert_allclose(m.evaluate(z)[:, 0, 0], 1 / (z - 0.5) ** 2, rtol=1e-9)


def test_chunks_do_not_change_the_result(rng):
    g = StateSpaceModel.delay(4, 2, 1e-3) @ random_stable_model(rng, 10, 2, 2, radius=0.9)
    w = np.linspace(0, np.pi, 30_001)  # several chunks
    full = g.freqresp(w)
    # the same scalar functions and coefficients; only the BLAS summation order of a narrow
    # chunk may differ: a few ulps of the largest term (this form's coefficients are 1e4
    # times its response: basis condition ~4e10)
    part = g.freqresp(w[::1000])
    assert np.abs(full[::1000] - part).max() <= 64 * np.finfo(float).eps * np.abs(
        g._modal.W).max()
    ref = direct_freqresp(g.A, g.B, g.C, g.D, w[::1000])
    assert np.abs(full[::1000] - ref).max() <= 1e-11 * np.abs(ref).max()


@pytest.mark.slow
def test_printer_learning_filter_block_modal_against_direct_solves():
    """The 58-state MIMO ZPETC ``Lbar`` of the printer (34 exact zero poles, |C| up to 1e7):
    block-modal after the a posteriori check; norm-wise within ``CHECK_RTOL`` of dense solves
    per frequency, and E3 on those responses within 1e-3 of E3 from dense solves."""
    from mimoilc.analysis.criteria import e3
    from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc
    from mimoilc.studies.printer.study import printer_setup

    sp = printer_setup().sp_model
    L = design_mimo_zpetc(sp).filter
    lb = L.lbar
    form = lb._modal
    assert form is not None and form.powers
    w = np.r_[0.0, np.geomspace(1e-4, np.pi, 300)]
    ref = direct_freqresp(lb.A, lb.B, lb.C, lb.D, w)
    assert np.abs(lb.freqresp(w) - ref).max() <= ev.CHECK_RTOL * np.abs(ref).max()
    Lref = np.exp(1j * w * L.preview)[:, None, None] * ref
    G = direct_freqresp(sp.A, sp.B, sp.C, sp.D, w)
    e3_ref = np.linalg.svd(np.eye(2) - Lref @ G, compute_uv=False)[:, 0]
    assert abs(e3(sp, L, None, w).max - e3_ref.max()) <= 1e-3 * e3_ref.max()
