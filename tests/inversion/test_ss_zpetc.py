"""The state-space route of MIMO ZPETC for plants with unstable zeros (E10, common zero phase:
L = phi_r G^-1).

References: the exact Smith-form route of the same function (rational arithmetic, the shift
register realisation so that no balanced truncation enters the reference), ``phi(z) G(z)^-1``
by one direct solve per frequency with ``phi`` from the zeros the plants are built with (known
exactly), and the dispatch rules (fallback to the Smith route, said in ``notes``).
"""

import numpy as np
import pytest
from conftest import direct_freqresp, minphase_model

from mimoilc.core.linalg import sigma_max
from mimoilc.core.systems import StateSpaceModel
from mimoilc.errors import DesignError
from mimoilc.inversion import mimo_zpetc
from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc
from mimoilc.inversion.ss_zpetc import state_space_zpetc, zero_phase_normalisation

W = np.linspace(0.0, np.pi, 801)


def _gain(M):
    return StateSpaceModel.gain(np.asarray(M, dtype=float), 1.0)


def _nmp(zeros, pole=0.3):
    """``prod (z - u) / (z - pole)^m``: the unstable zeros ``u`` (conjugate pairs complete)."""
    return StateSpaceModel.from_zpk(list(zeros), [pole] * len(zeros), 1.0, 1.0)


def _mixed(factors, w_part, rot=0.6):
    """``T1 diag(factors) T2 W``: each factor's zeros become zeros of the coupled plant."""
    k = w_part.n_outputs
    diag = factors[0]
    for f in factors[1:]:
        diag = diag.append(f)
    for _ in range(k - len(factors)):
        diag = diag.append(_gain([[1.0]]))
    rng = np.random.default_rng(k)
    T1 = np.eye(k) + rot * rng.standard_normal((k, k)) / k
    T2 = np.eye(k) + rot * rng.standard_normal((k, k)) / k
    return (_gain(T1) @ diag @ _gain(T2) @ w_part).minimal()


def _coupled_cb_singular(w_part):
    """``M(z) W`` with ``M = z^-1 [[1, 1], [1, 1 + 0.5 z^-1]]``: a non-diagonal interactor."""
    A = np.zeros((3, 3))
    A[2, 1] = 1.0
    B = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    C = np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.5]])
    return StateSpaceModel(A, B, C, np.zeros((2, 2)), 1.0) @ w_part


def _plants():
    w2, w3, w4 = minphase_model(6, 2, 21), minphase_model(6, 3, 22), minphase_model(6, 4, 23)
    cpair = [1.3 * np.exp(2.1j), 1.3 * np.exp(-2.1j)]
    circle = [np.exp(1.2j), np.exp(-1.2j)]
    return {
        "2x2, one real zero": (_mixed([_nmp([1.6])], w2), [1.6]),
        "2x2, two real zeros, two channels": (_mixed([_nmp([-1.4]), _nmp([2.5])], w2), [-1.4, 2.5]),
        "2x2, complex pair": (_mixed([_nmp(cpair)], w2), cpair),
        "2x2, zero at z = -1 (on the circle)": (_mixed([_nmp([-1.0])], w2), [-1.0]),
        "2x2, complex pair on the circle": (_mixed([_nmp(circle)], w2), circle),
        "3x3, two real zeros": (_mixed([_nmp([1.5, -2.0])], w3), [1.5, -2.0]),
        "4x4, one zero": (_mixed([_nmp([-1.8])], w4), [-1.8]),
        "4x4, two zeros, two channels": (_mixed([_nmp([1.4]), _nmp([-3.0])], w4), [1.4, -3.0]),
        "non-diagonal interactor, one zero": (
            _coupled_cb_singular(_mixed([_nmp([1.7])], w2)), [1.7]),
        "output delays 1, 2 and a complex pair": (
            StateSpaceModel.delay(1, 1, 1.0).append(StateSpaceModel.delay(2, 1, 1.0))
            @ _mixed([_nmp(cpair)], w2), cpair),
    }


PLANTS = _plants()


def _direct(g, zeros, preview, w=W):
    """``z^-preview phi(z) G(z)^-1`` by a solve per frequency, ``phi`` from the known zeros."""
    z = np.exp(1j * w)
    u = np.asarray(zeros, dtype=complex)
    f = np.real(np.poly(u))[::-1]
    beta, _ = zero_phase_normalisation(f)
    phi = np.abs(np.prod(z[:, None] - u[None, :], axis=1)) ** 2 / beta
    Ginv = np.linalg.inv(direct_freqresp(g.A, g.B, g.C, g.D, w))
    return (z ** -preview * phi)[:, None, None] * Ginv


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


@pytest.mark.parametrize("name", list(PLANTS))
def test_equals_phi_times_the_inverse(name):
    g, zeros = PLANTS[name]
    d = design_mimo_zpetc(g)
    assert d.route == "state-space", d.notes
    assert d.stable and d.filter.lbar.is_stable()
    np.testing.assert_allclose(np.sort_complex(d.unstable_zeros), np.sort_complex(zeros),
                               rtol=1e-7, atol=1e-7)
    # Lbar = z^-preview phi G^-1 away from the on-circle zeros (G^-1 is infinite there)
    z = np.exp(1j * W)
    far = np.min(np.abs(z[:, None] - np.asarray(zeros)[None, :]), axis=1) > 0.05
    ref = _direct(g, zeros, d.preview)
    assert _rel(d.filter.lbar.freqresp(W)[far], ref[far]) <= 1e-8


@pytest.mark.parametrize("name", list(PLANTS))
def test_equals_the_smith_route(name):
    g, _ = PLANTS[name]
    d = design_mimo_zpetc(g)
    ref = design_mimo_zpetc(g, route="smith", minimal=False)  # no truncation in the reference
    assert d.preview == ref.preview
    assert _rel(d.filter.freqresp(W), ref.filter.freqresp(W)) <= 1e-8
    np.testing.assert_allclose(d.zero_phase_bound(W), ref.zero_phase_bound(W), atol=1e-9)
    # L G = phi_r I: the error is the least the zero-phase factor allows (direct solves: the
    # modal evaluation of a plant with delays loses ~1e-7 on its nilpotent blocks)
    L = d.filter.lbar
    X = (np.exp(1j * W) ** d.preview)[:, None, None] * (
        direct_freqresp(L.A, L.B, L.C, L.D, W) @ direct_freqresp(g.A, g.B, g.C, g.D, W))
    np.testing.assert_allclose(sigma_max(np.eye(g.n_outputs) - X), d.zero_phase_bound(W),
                               atol=1e-8)


def test_preview_is_least_and_counts_the_zeros():
    g, zeros = PLANTS["non-diagonal interactor, one zero"]
    r = state_space_zpetc(g)
    # M has preview 2, the strictly proper W one more: |G^-1(z)| grows like |z|^3
    grow = [np.max(np.abs(np.linalg.inv(g.evaluate(np.array([r0]))[0]))) for r0 in (1e3, 1e4)]
    assert np.log10(grow[1] / grow[0]) == pytest.approx(3.0, abs=0.01)
    assert r.ok and r.inverse_preview == 3 and r.preview == 4
    # least: the feedthrough of Lbar is not zero
    assert np.max(np.abs(r.lbar.D)) > 1e-3 * np.max(np.abs(r.lbar.freqresp(W)))


def test_defining_property_on_a_grid():
    g, zeros = PLANTS["3x3, two real zeros"]
    d = design_mimo_zpetc(g)
    X = d.lg(W)
    z = np.exp(1j * W)
    u = np.asarray(zeros)
    phi = np.abs(np.prod(z[:, None] - u[None, :], axis=1)) ** 2 / np.prod(1.0 - u) ** 2
    E = X - phi[:, None, None] * np.eye(3)
    assert float(np.max(sigma_max(E))) <= 1e-9 * float(np.max(phi))
    # zero phase: L G is real and non-negative on the unit circle
    assert float(np.max(np.abs(X.imag))) <= 1e-9 * float(np.max(phi))


def test_repeated_zero_falls_back_to_smith():
    """``diag(f, f)`` coupled: the zero 1.6 sits in both invariant factors, so phi_r has it once;
    the state-space route cannot tell that from the eigenvalues and defers to the Smith form."""
    g = _mixed([_nmp([1.6]), _nmp([1.6])], minphase_model(4, 2, 24))
    d = design_mimo_zpetc(g)
    assert d.route == "smith" and "state-space zero-phase route failed" in d.notes[0]
    assert "apart" in d.notes[0]
    # phi_r = |z - 1.6|^2 / 0.36 (once): L G = phi_r I
    np.testing.assert_allclose(d.lg_error(W), d.zero_phase_bound(W), atol=1e-7)
    with pytest.raises(DesignError, match="state-space route"):
        design_mimo_zpetc(g, route="state-space")


def test_per_factor_goes_to_smith():
    g, _ = PLANTS["2x2, one real zero"]
    d = design_mimo_zpetc(g, zero_phase="per-factor")
    assert d.route == "smith" and "per-factor" in d.notes[0]


def test_fallback_when_the_check_fails(monkeypatch):
    g, _ = PLANTS["2x2, one real zero"]
    real = mimo_zpetc.state_space_zpetc

    def broken(model, **kw):
        import dataclasses

        return dataclasses.replace(real(model, **kw), ok=False, reason="forced failure")

    monkeypatch.setattr(mimo_zpetc, "state_space_zpetc", broken)
    d = design_mimo_zpetc(g)
    assert d.route == "smith" and "forced failure" in d.notes[0]
    with pytest.raises(DesignError, match="forced failure"):
        design_mimo_zpetc(g, route="state-space")


def test_scale_covariant():
    g, _ = PLANTS["2x2, two real zeros, two channels"]
    d1 = design_mimo_zpetc(g)
    d2 = design_mimo_zpetc(g.scaled(1e3))
    assert _rel(d2.filter.freqresp(W) * 1e3, d1.filter.freqresp(W)) <= 1e-10


def test_zero_report_names_the_compensated_zeros():
    g, zeros = PLANTS["2x2, complex pair"]
    rep = design_mimo_zpetc(g).zero_report()
    got = np.sort_complex(np.array(rep["compensated_zeros"]["zeros"], dtype=complex))
    np.testing.assert_allclose(got, np.sort_complex(zeros), atol=1e-8)
    assert "phi_r" in rep["compensated_zeros"]["how"]


def test_normalisation_rule():
    assert zero_phase_normalisation(np.array([-2.0, 1.0])) == (1.0, 0.0)
    beta, wn = zero_phase_normalisation(np.array([-1.0, 0.0, 1.0]))  # z^2 - 1: f(1) = f(-1) = 0
    assert wn == pytest.approx(np.pi / 2) and beta == pytest.approx(4.0)


def test_memory_estimated_before_allocating(monkeypatch):
    from mimoilc.errors import ResourceError

    monkeypatch.setenv("MIMOILC_MEMORY_LIMIT_GIB", "1e-6")
    g, _ = PLANTS["2x2, one real zero"]
    with pytest.raises(ResourceError, match="state-space MIMO ZPETC"):
        state_space_zpetc(g)


def _integrating(g):
    """``SP = D G`` with a running-sum zero ``1 - z^-1`` in every output channel."""
    k = g.n_outputs
    d = StateSpaceModel([[0.0]], [[1.0]], [[-1.0]], [[1.0]], 1.0)  # (z - 1) / z
    D = d
    for _ in range(k - 1):
        D = D.append(d)
    return D @ g


@pytest.mark.parametrize("name", ["2x2, one real zero", "2x2, complex pair",
                                  "3x3, two real zeros"])
def test_integrating_loops_inverted_by_running_sums(name):
    g, zeros = PLANTS[name]
    sp = _integrating(g)
    d = design_mimo_zpetc(sp)
    ref = design_mimo_zpetc(sp, route="smith", minimal=False)
    assert d.route == "state-space", d.notes
    assert d.filter.integrators.multiplicity == (1,) * g.n_outputs
    assert d.preview == ref.preview
    Lt, Lr = d.filter.tilde.freqresp(W), ref.filter.tilde.freqresp(W)
    assert _rel(Lt, Lr) <= 1e-8
    # L~ = z^preview-scaled phi G^-1 of the plant without the running sums (G~ = z G / z)
    np.testing.assert_allclose(np.sort_complex(d.unstable_zeros), np.sort_complex(zeros),
                               atol=1e-7)
    np.testing.assert_allclose(d.lg_error(W), d.zero_phase_bound(W), atol=1e-8)


def test_pid_stage_same_filter_as_smith(pid_stage):
    """Two integrating loops, a sampling zero at -1 (on the circle, compensated)."""
    d = design_mimo_zpetc(pid_stage.SP)
    ref = design_mimo_zpetc(pid_stage.SP, route="smith", minimal=False)
    assert d.route == "state-space" and ref.route == "smith"
    assert d.filter.integrators.multiplicity == ref.filter.integrators.multiplicity == (1, 1)
    assert d.preview == ref.preview
    assert _rel(d.filter.tilde.freqresp(W), ref.filter.tilde.freqresp(W)) <= 1e-8
