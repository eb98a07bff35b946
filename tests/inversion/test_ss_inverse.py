"""The state-space route of MIMO ZPETC (E10 for minimum-phase plants: L = G^-1 = z^p Lbar).

References: the Smith-form route of the same function (exact rational arithmetic), the growth
of ``G(z)^-1`` at large ``|z|`` (the preview), dense lifted (Toeplitz) matrices of ``Lbar`` and
``G`` (``T_L T_G`` is the shift by ``p``), and the dispatch rules.
"""

import numpy as np
import pytest
from conftest import minphase_model

from mimoilc.core.systems import StateSpaceModel
from mimoilc.errors import DesignError, OptionError
from mimoilc.inversion import mimo_zpetc
from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc
from mimoilc.inversion.ss_inverse import inverse_preview, state_space_inverse

W = np.linspace(0.0, np.pi, 1001)


def _gain(M):
    return StateSpaceModel.gain(np.asarray(M, dtype=float), 1.0)


def _delays(*d):
    out = StateSpaceModel.delay(d[0], 1, 1.0) if d[0] else _gain([[1.0]])
    for k in d[1:]:
        out = out.append(StateSpaceModel.delay(k, 1, 1.0) if k else _gain([[1.0]]))
    return out


def _coupled_cb_singular():
    """``G = M(z) W`` with ``M = z^-1 [[1, 1], [1, 1 + 0.5 z^-1]]`` (``CB`` of rank one, det
    ``0.5 z^-3``, so ``G^-1`` grows like ``z^2``: preview 2 although every entry has relative
    degree 1 — a non-diagonal interactor) and ``W`` a stable minimum-phase 2 x 2 part."""
    A = np.zeros((3, 3))
    A[2, 1] = 1.0  # x = (z^-1 u1, z^-1 u2, z^-2 u2)
    B = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    C = np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.5]])
    M = StateSpaceModel(A, B, C, np.zeros((2, 2)), 1.0)
    return M @ minphase_model(6, 2, 11)


def _plants():
    g0 = minphase_model(10, 2, 3)
    g3 = minphase_model(9, 3, 4)
    T = np.array([[1.0, 0.7], [0.4, 1.0]])
    D = minphase_model(6, 2, 8)
    return {
        "drss 2x2, 12 states": minphase_model(12, 2, 0),
        "drss 3x3, 12 states": minphase_model(12, 3, 2),
        "drss 4x4, 16 states": minphase_model(16, 4, 9),
        "output delays 1, 2": _delays(1, 2) @ g0,
        "input delays 1, 3, 0": g3 @ _delays(1, 3, 0),
        "non-diagonal interactor (mixed delays)": _gain(T) @ _delays(1, 2) @ g0 @ _gain(T.T),
        "non-diagonal interactor (CB singular)": _coupled_cb_singular(),
        "biproper (D invertible)": StateSpaceModel(D.A, 0.3 * D.B, 0.3 * D.C, np.eye(2), 1.0),
        "D of rank one": StateSpaceModel(D.A, D.B, D.C, np.array([[1.0, 0.5], [2.0, 1.0]]), 1.0),
    }


PLANTS = _plants()


def _lg_error(L, G, w=W):
    X = L.freqresp(w) @ G.freqresp(w)
    return np.max(np.linalg.norm(np.eye(X.shape[1]) - X, ord=2, axis=(1, 2)))


def _growth_preview(g):
    """The preview from the growth of ``|G(z)^-1|`` between ``|z| = 1e2`` and ``1e4``."""
    z = np.array([1e2, 1e4]) * np.exp(0.3j)
    f = [np.linalg.norm(np.linalg.inv(g.evaluate(zz)[0]), 2) for zz in z]
    return max(0, int(round(np.log10(f[1] / f[0]) / 2)))


# ------------------------------------------------------------- the same filter as the Smith route
@pytest.mark.parametrize("name", list(PLANTS))
def test_state_space_route_equals_smith_route(name):
    g = PLANTS[name]
    ss = design_mimo_zpetc(g, route="state-space")
    sm = design_mimo_zpetc(g, route="smith")
    assert ss.route == "state-space" and sm.route == "smith"
    assert ss.preview == _growth_preview(g)
    # the Smith route may land one sample higher, with a rounding-level leading coefficient of
    # L (noise of the float MFD: the same response, one more sample of preview)
    assert sm.preview == ss.preview or (
        sm.preview == ss.preview + 1
        and np.max(np.abs(sm.filter.lbar.D)) <= 1e-12 * np.max(np.abs(sm.filter.freqresp(W))))
    Ls, Lm = ss.filter.freqresp(W), sm.filter.freqresp(W)
    assert np.max(np.abs(Ls - Lm)) <= 1e-8 * np.max(np.abs(Lm))
    assert _lg_error(ss.filter, g) <= 1e-8
    assert ss.stable and ss.filter.lbar.is_stable()
    # against the design's own (normalised, TB01PD-minimal) model, whose structural zeros carry
    # rounding noise: within the route's accepted tolerance
    assert ss.lg_error_max <= 1e-7 and np.all(ss.designed_lg_error(W) == 0.0)


@pytest.mark.parametrize("name", list(PLANTS))
def test_auto_picks_state_space_for_minimum_phase(name):
    d = design_mimo_zpetc(PLANTS[name])
    assert d.route == "state-space"
    assert d.notes and d.notes[0].startswith("state-space route")
    assert d.mfd is None and d.smith is None and np.isnan(d.smith_residual)


def test_preview_from_the_zeros_at_infinity():
    g = PLANTS["input delays 1, 3, 0"]  # G0 has CB invertible: column relative degrees 2, 4, 1
    p, orders = inverse_preview(g)
    assert (p, orders) == (4, (1, 2, 4))
    assert inverse_preview(PLANTS["non-diagonal interactor (CB singular)"])[0] == 3  # 2 + W's 1
    assert inverse_preview(PLANTS["biproper (D invertible)"]) == (0, ())


def test_cb_invertible_gives_n_states():
    g = minphase_model(20, 4, 19)
    assert np.linalg.matrix_rank(g.C @ g.B) == 4 and np.all(g.D == 0)
    inv = state_space_inverse(g)
    assert inv.ok and inv.preview == 1 and inv.lbar.n_states == g.n_states
    # the classical inverse: poles of Lbar = eig(A - B (CB)^-1 C A) = zeros of G and m zeros
    Ai = g.A - g.B @ np.linalg.solve(g.C @ g.B, g.C @ g.A)
    a = np.sort_complex(np.linalg.eigvals(inv.lbar.A))
    b = np.sort_complex(np.linalg.eigvals(Ai))
    assert np.max(np.abs(np.sort(np.abs(a)) - np.sort(np.abs(b)))) < 1e-8


def test_lifted_product_is_the_shift():
    """Dense lifted check: T(Lbar) T(G) is the lower shift by p on a 30-sample trial."""
    g = PLANTS["non-diagonal interactor (CB singular)"]
    d = design_mimo_zpetc(g)
    N, m, p = 30, 2, d.preview

    def toeplitz(sys):
        h = sys.markov(N)  # h[0] = D, h[k] = C A^(k-1) B
        T = np.zeros((N * m, N * m))
        for i in range(N):
            for j in range(i + 1):
                T[i * m:(i + 1) * m, j * m:(j + 1) * m] = h[i - j]
        return T

    prod = toeplitz(d.filter.lbar) @ toeplitz(g)
    shift = np.kron(np.eye(N, k=-p), np.eye(m))
    assert np.max(np.abs(prod - shift)) <= 1e-8


def test_scale_covariant():
    g = PLANTS["drss 3x3, 12 states"]
    k = 1234.5
    a = design_mimo_zpetc(g)
    b = design_mimo_zpetc(StateSpaceModel(g.A, g.B, k * g.C, k * g.D, 1.0))
    np.testing.assert_allclose(b.filter.freqresp(W) * k, a.filter.freqresp(W), rtol=1e-9,
                               atol=1e-12 * np.max(np.abs(a.filter.freqresp(W))))


# ------------------------------------------------------------- dispatch
def _with_zero(z0):
    """A triangular 2 x 2 plant with the transmission zeros ``z0`` and ``0.2``."""
    g1 = StateSpaceModel.from_zpk([z0], [0.5, 0.3], 1.0, 1.0)
    g2 = StateSpaceModel.from_zpk([0.2], [0.6, -0.4], 1.0, 1.0)
    c = StateSpaceModel.from_zpk([], [0.7], 0.2, 1.0)
    return StateSpaceModel.from_blocks([[g1, c], [c.scaled(0.0), g2]]).minimal()


@pytest.mark.parametrize("z0", [1.0 - 1e-8, 1.0 - 1e-7])
def test_near_circle_zero_goes_to_smith(z0):
    """A zero in ``[1 - ss_margin, 1 - unstable_tol)``: inverted (not compensated), with a pole
    of ``L`` that close to the unit circle: the Smith route's exact assembly does it."""
    g = _with_zero(z0)
    d = design_mimo_zpetc(g)
    assert d.route == "smith" and "Smith route" in d.notes[0]
    assert d.smith is not None
    with pytest.raises(DesignError, match="state-space route"):
        design_mimo_zpetc(g, route="state-space")


@pytest.mark.parametrize("z0", [1.5, -1.2])
def test_unstable_zero_goes_to_the_zero_phase_state_space_route(z0):
    g = _with_zero(z0)
    d = design_mimo_zpetc(g)
    ref = design_mimo_zpetc(g, route="smith", minimal=False)
    assert d.route == "state-space" and "phi_r G^-1" in d.notes[0]
    assert d.preview == ref.preview
    La, Lb = d.filter.freqresp(W), ref.filter.freqresp(W)
    assert np.max(np.abs(La - Lb)) <= 1e-8 * np.max(np.abs(Lb))


def test_stable_zero_goes_to_state_space():
    d = design_mimo_zpetc(_with_zero(0.9))
    assert d.route == "state-space"


def test_fallback_when_the_check_fails(monkeypatch):
    g = PLANTS["drss 2x2, 12 states"]
    real = mimo_zpetc.state_space_inverse

    def broken(model):
        import dataclasses

        return dataclasses.replace(real(model), ok=False, reason="forced failure")

    monkeypatch.setattr(mimo_zpetc, "state_space_inverse", broken)
    d = design_mimo_zpetc(g)
    assert d.route == "smith" and "forced failure" in d.notes[0]
    assert _lg_error(d.filter, g) <= 1e-8
    with pytest.raises(DesignError, match="forced failure"):
        design_mimo_zpetc(g, route="state-space")


def test_bad_route_refused():
    with pytest.raises(OptionError, match="route"):
        design_mimo_zpetc(PLANTS["drss 2x2, 12 states"], route="fast")


def test_printer_takes_the_state_space_route():
    """The printer's SP^ (two zeros near -1.44, 8e-5 apart): ``L = phi_r G^-1`` by the
    state-space route, the Smith route's filter to within that route's realisation error."""
    from mimoilc.studies.printer.study import printer_setup

    sp = printer_setup().sp_model
    d = design_mimo_zpetc(sp)
    ref = design_mimo_zpetc(sp, route="smith", minimal=False)
    assert d.route == "state-space" and d.unstable_zeros.size == 2
    assert d.preview == ref.preview == 3
    La, Lb = d.filter.freqresp(W), ref.filter.freqresp(W)
    assert np.max(np.abs(La - Lb)) <= 1e-6 * np.max(np.abs(Lb))
    np.testing.assert_allclose(np.sort_complex(d.unstable_zeros),
                               np.sort_complex(ref.unstable_zeros), rtol=1e-9)
