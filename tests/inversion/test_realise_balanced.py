"""The balanced realisation of the Smith-form learning filters (inversion.balanced, inversion.realise).

References are independent of the realisation: the exact rational ``P / (z^n0 s)`` (flint
polynomial arithmetic, evaluated in ball arithmetic, and with numpy polynomials), a
direct per-frequency solve of the realisations, scipy's Gramians (Hankel singular values) and the
exact inverse ``phi_r D_R N_R^-1`` of the Smith form.
"""

import numpy as np
import pytest
from conftest import direct_freqresp
from flint import fmpq, fmpq_poly
from scipy.linalg import solve_discrete_lyapunov

from mimoilc.core.systems import StateSpaceModel
from mimoilc.inversion import realise as rl
from mimoilc.inversion.balanced import (
    check_grid,
    exact_response,
    exact_split,
    realise_balanced,
)
from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc
from mimoilc.inversion.polymatrix import ExactPolyMatrix, poly_from_float
from mimoilc.inversion.zmetc import design_mimo_zmetc

W = np.linspace(0.0, np.pi, 513)


def _resp(m, w=W):
    return direct_freqresp(m.A, m.B, m.C, m.D, w)


def _gramians(m):
    """Controllability and observability Gramians by scipy's discrete Lyapunov solver."""
    return (solve_discrete_lyapunov(m.A, m.B @ m.B.T),
            solve_discrete_lyapunov(m.A.T, m.C.T @ m.C))


def _poly_from_roots(roots):
    return poly_from_float(np.real(np.poly(roots))[::-1])


def _rational_resp(P, s, n0, w):
    """``P / (z^n0 s)`` with numpy polynomials (a third, independent evaluation)."""
    z = np.exp(1j * np.asarray(w))
    q, p = P.shape
    out = np.empty((z.size, q, p), complex)
    sv = np.polyval([float(c) for c in reversed(s.coeffs())], z)
    for i in range(q):
        for j in range(p):
            cs = [float(c) for c in reversed(P[i, j].coeffs())] or [0.0]
            out[:, i, j] = np.polyval(cs, z) / (z ** n0 * sv)
    return out


def _random_P(rng, q, p, deg, scale=10):
    return ExactPolyMatrix.from_rows(
        [[fmpq_poly([fmpq(int(v), 7) for v in rng.integers(-scale, scale, deg + 1)])
          for _ in range(p)] for _ in range(q)])


# ------------------------------------------------------------------------------ exact split
@pytest.mark.parametrize("seed", range(5))
def test_exact_split_reassembles_P_exactly(seed):
    rng = np.random.default_rng(seed)
    s = _poly_from_roots([0.5, -0.3 + 0.4j, -0.3 - 0.4j]) * fmpq(3, 2)
    n0 = int(rng.integers(0, 4))
    P = _random_P(rng, 2, 3, n0 + s.degree())
    F, R = exact_split(P, s, n0)
    z = fmpq_poly([0, 1])
    for i in range(2):
        for j in range(3):
            # P = sum_k F_k z^(n0 - k) s + z^n0 R
            fir = sum((fmpq_poly([F[k][i][j]]) * z ** (n0 - k) for k in range(n0 + 1)),
                      fmpq_poly([]))
            assert fir * s + z ** n0 * R[i][j] == P[i, j]
            assert R[i][j].degree() < s.degree()


def test_exact_split_refuses_improper():
    P = ExactPolyMatrix.from_rows([[fmpq_poly([0, 0, 0, 1])]])
    with pytest.raises(ValueError):
        exact_split(P, fmpq_poly([-1, 2]), 1)


def test_exact_response_matches_numpy_polynomials():
    rng = np.random.default_rng(3)
    s = _poly_from_roots([0.6, 0.2 + 0.5j, 0.2 - 0.5j])
    P = _random_P(rng, 2, 2, 5)
    w = np.linspace(0, np.pi, 31)
    np.testing.assert_allclose(exact_response(P, s, 2, w), _rational_resp(P, s, 2, w),
                               rtol=1e-11, atol=0)


# ------------------------------------------------------------------------ balanced realisation
@pytest.mark.parametrize("seed", range(4))
def test_balanced_matches_exact_and_control_hsv(seed):
    """A random proper P / (z^n0 s): the balanced model reproduces the exact response, is
    balanced (equal, diagonal Gramians) and its Hankel singular values are those of scipy's
    Gramians of the well-conditioned shift-register realisation of the same filter)."""
    rng = np.random.default_rng(10 + seed)
    roots = [0.7, -0.4, 0.5 + 0.3j, 0.5 - 0.3j]
    s = _poly_from_roots(roots)
    n0 = 2
    P = _random_P(rng, 2, 2, n0 + s.degree())
    (bal,), hsv, route = realise_balanced(P, s, n0, 1.0, hsv_tols=(1e-12,))
    assert route == "modal"
    ex = exact_response(P, s, n0, W)
    assert np.max(np.abs(_resp(bal) - ex)) <= 1e-12 * np.max(np.abs(ex))
    full, preview = rl.realise(P, s, 0, 1.0, 30)  # K = 0: preview = n0 here
    assert preview == n0
    Wc0, Wo0 = _gramians(full)
    ref = np.sort(np.sqrt(np.abs(np.linalg.eigvals(Wc0 @ Wo0))))[::-1]
    # double-precision Gramians resolve HSV_i to about eps HSV_1^2 / HSV_i
    np.testing.assert_allclose(hsv[:bal.n_states], ref[:bal.n_states], rtol=1e-10,
                               atol=1e-8 * hsv[0])
    Wc, Wo = _gramians(bal)
    np.testing.assert_allclose(Wc, np.diag(hsv[:bal.n_states]), atol=1e-9 * hsv[0])
    np.testing.assert_allclose(Wo, np.diag(hsv[:bal.n_states]), atol=1e-9 * hsv[0])


def test_rank_one_residue_gives_one_state():
    """``L = v w^T / (z - a) + D``: McMillan degree 1; the shift-register route needs two."""
    a, v, w = fmpq(1, 2), [fmpq(3), fmpq(-1)], [fmpq(2), fmpq(5)]
    D = [[fmpq(1), fmpq(2)], [fmpq(-3), fmpq(4)]]
    s = fmpq_poly([-a, 1])
    P = ExactPolyMatrix.from_rows([[fmpq_poly([v[i] * w[j]]) + fmpq_poly([D[i][j]]) * s
                                    for j in range(2)] for i in range(2)])
    (bal,), hsv, _ = realise_balanced(P, s, 0, 1.0)
    full, _ = rl.realise(P, s, 0, 1.0, 30)
    assert full.n_states == 4 and bal.n_states == 1  # shift register 2 + sections 2
    z = np.exp(1j * W)
    ref = np.outer([3, -1], [2, 5])[None] / (z - 0.5)[:, None, None] + np.array([[1, 2], [-3, 4]])
    np.testing.assert_allclose(_resp(bal), ref, rtol=1e-13, atol=1e-13)
    assert hsv[1] <= 1e-14 * hsv[0]


def test_close_roots_with_cancelling_residues():
    """Two roots 1e-9 apart (residues ~1e9 that cancel): the balanced model, built at 192 bits,
    matches the exact response to 1e-12; rounding the modal form to double would not."""
    r1, r2 = 0.3, 0.3 + 1e-9
    s = poly_from_float([r1 * r2, -(r1 + r2), 1.0])
    P = ExactPolyMatrix.from_rows([[fmpq_poly([fmpq(1), fmpq(2)]), fmpq_poly([fmpq(1)])],
                                   [fmpq_poly([fmpq(0), fmpq(1)]), fmpq_poly([fmpq(-1), fmpq(1)])]])
    (bal,), hsv, route = realise_balanced(P, s, 1, 1.0, hsv_tols=(1e-12,))
    ex = exact_response(P, s, 1, W)
    assert route == "modal"
    assert np.max(np.abs(_resp(bal) - ex)) <= 1e-12 * np.max(np.abs(ex))
    assert np.max(np.abs(bal.A)) <= 1.0 and np.max(np.abs(bal.B)) < 1e2


def test_repeated_root_uses_companion_route():
    s = fmpq_poly([fmpq(-1, 2), 1]) ** 2 * fmpq_poly([fmpq(1, 5), 1])  # exact double root
    rng = np.random.default_rng(7)
    P = _random_P(rng, 2, 2, 4)
    (bal,), hsv, route = realise_balanced(P, s, 1, 1.0, hsv_tols=(1e-12,))
    assert route == "companion"
    ex = exact_response(P, s, 1, W)
    assert np.max(np.abs(_resp(bal) - ex)) <= 1e-11 * np.max(np.abs(ex))


def test_check_grid_contains_root_angles():
    s = _poly_from_roots([0.9 * np.exp(0.7j), 0.9 * np.exp(-0.7j)])
    w = check_grid(s, 17)
    assert np.min(np.abs(w - 0.7)) < 1e-12 and w.size == 18 and np.all(np.diff(w) > 0)


# ------------------------------------------------------------------------ route and fallback
def _two_by_two(zero=2.0):
    def tf(zeros, poles, k):
        return StateSpaceModel.from_zpk(zeros, poles, k, 1e-3)

    return StateSpaceModel.from_blocks([[tf([zero], [0.5, 0.3], 1.0), tf([], [0.6], 0.3)],
                                        [tf([], [0.4], 0.2), tf([], [0.7], 1.0)]])


def test_design_reports_route_and_matches_old_route():
    G = _two_by_two()
    d = design_mimo_zpetc(G, route="smith")
    old = design_mimo_zpetc(G, route="smith", minimal=False)
    assert d.realisation.startswith("balanced")
    assert old.realisation.startswith("shift register")
    assert d.filter.lbar.n_states < old.filter.lbar.n_states
    assert d.preview == old.preview
    np.testing.assert_allclose(d.filter.freqresp(W), old.filter.freqresp(W), rtol=0,
                               atol=1e-9 * np.max(np.abs(old.filter.freqresp(W))))
    np.testing.assert_allclose(d.lg_error(W), d.zero_phase_bound(W), atol=1e-9)
    assert d.as_dict()["realisation"] == d.realisation


def test_fallback_when_balanced_route_fails(monkeypatch):
    monkeypatch.setattr(rl, "realise_balanced", lambda *a, **k: ([], np.zeros(0), "modal"))
    d = design_mimo_zpetc(_two_by_two(), route="smith")
    assert d.realisation.startswith("shift register, TB01PD")
    assert "unavailable" in d.realisation
    np.testing.assert_allclose(d.lg_error(W), d.zero_phase_bound(W), atol=1e-9)


def test_fallback_when_balanced_route_misses_the_check(monkeypatch):
    real = rl.realise_balanced

    def spoilt(*a, **k):
        models, hsv, route = real(*a, **k)
        return [StateSpaceModel(m.A, m.B, 1.001 * m.C, m.D, m.Ts) for m in models], hsv, route

    monkeypatch.setattr(rl, "realise_balanced", spoilt)
    d = design_mimo_zpetc(_two_by_two(), route="smith")
    assert d.realisation.startswith("shift register") and "missed the check" in d.realisation


def test_zmetc_uses_balanced_route():
    G = _two_by_two()
    d = design_mimo_zmetc(G)
    old = design_mimo_zmetc(G, minimal=False)
    assert d.realisation.startswith("balanced")
    ref = old.filter.freqresp(W)
    assert np.max(np.abs(d.filter.freqresp(W) - ref)) <= 1e-9 * np.max(np.abs(ref))


# ------------------------------------------------------------------------------- the printer
@pytest.fixture(scope="module")
def printer_parts():
    """The printer's assembled ``P, s, K`` and factorisation, captured from the design."""
    import mimoilc.inversion.mimo_zpetc as mz
    from mimoilc.studies.printer.study import printer_setup

    cap = {}
    real_rf, real_fx = mz.realise_filter, mz.factorise

    def rf(P, s, K, Ts, dps, minimal):
        cap.update(P=P, s=s, K=K, Ts=Ts, dps=dps)
        return real_rf(P, s, K, Ts, dps, minimal)

    def fx(*a, **k):
        cap["fx"] = real_fx(*a, **k)
        return cap["fx"]

    mp = pytest.MonkeyPatch()
    mp.setattr(mz, "realise_filter", rf)
    mp.setattr(mz, "factorise", fx)
    try:
        sp = printer_setup().sp_model
        cap["design"] = design_mimo_zpetc(sp, route="smith")
        cap["sp"] = sp
    finally:
        mp.undo()
    return cap


@pytest.mark.slow
def test_printer_lbar_minimal_well_conditioned_and_closer_to_exact(printer_parts):
    c = printer_parts
    P, s, K, Ts, fx, d = c["P"], c["s"], c["K"], c["Ts"], c["fx"], c["design"]
    full, preview = rl.realise(P, s, K, Ts, c["dps"])
    n0 = K + preview
    assert d.realisation.startswith("balanced") and preview == d.preview == 3
    assert full.n_states == 58 and d.filter.lbar.n_states <= 22
    # the unscaled balanced Lbar (the design's is rescaled by the normalisation's 2^e m)
    (bal,), hsv, _ = realise_balanced(P, s, n0, Ts)
    assert bal.n_states == d.filter.lbar.n_states
    assert np.max(np.abs(bal.A)) <= 1.0 and np.max(np.abs(np.r_[bal.B.ravel(), bal.C.ravel()])) < 1e2
    assert max(np.max(np.abs(m)) for m in (full.A, full.B, full.C)) > 1e4  # the old route's
    w = check_grid(s, 2049)
    ex = exact_response(P, s, n0, w)
    e_new, e_old = rl.response_errors(_resp(bal, w), ex), rl.response_errors(_resp(full, w), ex)
    assert e_new[0] <= e_old[0] and e_new[1] <= e_old[1]
    # against the exact Smith-form inverse phi_r D_R N_R^-1 = P u / (z^(preview+m) eps_r)
    u = fx.eps_u[-1]
    Pu = ExactPolyMatrix.from_rows([[P[i, j] * u for j in range(2)] for i in range(2)])
    ex_true = exact_response(Pu, fx.eps[-1], preview + u.degree(), w)
    t_new = rl.response_errors(_resp(bal, w), ex_true)
    t_old = rl.response_errors(_resp(full, w), ex_true)
    # both sit at the same floor here (about 1.6e-7 of the peak: the inverse is formed from
    # P's double-precision coefficients), where which one is a little closer depends on the
    # BLAS kernel's rounding (balanced closer on the earlier machines, 1.2x farther with
    # OpenBLAS's Haswell kernel on an AMD EPYC)
    assert t_new[0] <= 1e-6 and t_new[1] <= 1e-5
    assert t_new[0] <= 1.5 * t_old[0] and t_new[1] <= 1.5 * t_old[1]


@pytest.mark.slow
def test_printer_lg_is_the_smith_form_target(printer_parts):
    d = printer_parts["design"]
    w = np.linspace(0.0, np.pi, 4001)
    # L G = phi_r I (common zero-phase factor): sigma_max(I - L G) = |1 - phi_r|
    np.testing.assert_allclose(d.lg_error(w), d.zero_phase_bound(w), atol=2e-6)


@pytest.mark.slow
def test_printer_state_space_route_against_the_exact_smith_target(printer_parts):
    """The state-space route's ``Lbar`` against ``phi_r D_R N_R^-1`` evaluated exactly from the
    Smith form (ball arithmetic): closer than the Smith route's own balanced ``Lbar``."""
    c = printer_parts
    P, fx, d = c["P"], c["fx"], c["design"]
    ss = design_mimo_zpetc(c["sp"])
    assert ss.route == "state-space" and ss.preview == d.preview
    u = fx.eps_u[-1]
    Pu = ExactPolyMatrix.from_rows([[P[i, j] * u for j in range(2)] for i in range(2)])
    w = check_grid(c["s"], 2049)
    ex_true = exact_response(Pu, fx.eps[-1], d.preview + u.degree(), w)
    scale = 2.0 ** fx.exponent * fx.mantissa  # the designs' Lbar are rescaled by 1 / scale
    e_ss = rl.response_errors(_resp(ss.filter.lbar, w) * scale, ex_true)
    e_sm = rl.response_errors(_resp(d.filter.lbar, w) * scale, ex_true)
    assert e_ss[0] <= max(e_sm[0], 1e-9) and e_ss[1] <= max(e_sm[1], 1e-9)
