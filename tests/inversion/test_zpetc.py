"""SISO ZPETC (E9) and multi-loop ZPETC: zero phase, L G = |B_u|^2 / B_u(1)^2, preview, stability.

The reference for L G is the closed form written from the known zeros; the reference for L itself
is E9 evaluated directly on the unit circle from the known poles, zeros and gain.
"""

from __future__ import annotations

import numpy as np
import pytest

from mimoilc import (
    NotSquareError,
    ShapeError,
    StateSpaceModel,
    UnstableSystemError,
    design_multiloop_zpetc,
    design_zpetc,
)
from mimoilc.studies.example7.model import example7_plant

W = np.linspace(0, np.pi, 1001)
Z = np.exp(1j * W)

# (zeros, poles, gain, expected unstable zeros, expected delay d)
CASES = {
    "stable zeros only": ([0.5, -0.3], [0.9, 0.6, 0.2 + 0.3j, 0.2 - 0.3j], 1.3, [], 2),
    "NMP zero": ([1.8, 0.4], [0.95, 0.5, 0.1], 0.5, [1.8], 1),
    "two NMP zeros, complex": ([0.9 + 1.2j, 0.9 - 1.2j], [0.8, 0.7, 0.3], 2.0,
                               [0.9 + 1.2j, 0.9 - 1.2j], 1),
    "NMP at -1.44 (sampling zero)": ([-1.44, -0.1], [0.99, 0.97, 0.4], 1e-3, [-1.44], 1),
    "on-circle zero at -1": ([-1.0], [0.7, 0.2], 0.4, [-1.0], 1),
    "pure delay 3": ([], [0.5, 0.0, 0.0], 0.25, [], 3),
    "delay and NMP": ([2.5], [0.6, 0.0, 0.0, 0.0], -1.0, [2.5], 3),
}


def _sorted(z):
    z = np.asarray(z, dtype=complex)
    return z[np.lexsort((z.imag, np.round(z.real, 6)))]


def _model(zeros, poles, k):
    return StateSpaceModel.from_zpk(zeros, poles, k, 1e-3)


@pytest.mark.parametrize("name", list(CASES))
def test_lg_is_zero_phase_bu_squared_over_bu1_squared(name):
    zeros, poles, k, zu, d = CASES[name]
    g = _model(zeros, poles, k)
    des = design_zpetc(g)
    LG = des.filter.freqresp(W)[:, 0, 0] * g.freqresp(W)[:, 0, 0]
    zu = np.asarray(zu, dtype=complex)
    bu = np.prod(Z[:, None] - zu[None, :], axis=1) if zu.size else np.ones_like(Z)
    bu1 = np.prod(1 - zu) if zu.size else 1.0
    ref = np.abs(bu) ** 2 / abs(bu1) ** 2
    np.testing.assert_allclose(LG.real, ref, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(LG.imag, 0.0, atol=1e-7 * max(1.0, ref.max()))  # zero phase
    assert np.all(LG.real >= -1e-9)
    assert LG.real[0] == pytest.approx(1.0, rel=1e-8)  # beta = B_u(1)^2: L G = 1 at w = 0
    np.testing.assert_allclose(des.lg(W), ref, rtol=1e-9, atol=1e-12)
    # structure
    assert des.preview == d + zu.size and des.filter.preview == des.preview
    assert des.delay == d
    np.testing.assert_allclose(_sorted(des.unstable_zeros), _sorted(zu), atol=1e-7)
    assert des.beta == pytest.approx(abs(bu1) ** 2, rel=1e-9)
    assert des.normalised_at_w == 0.0
    assert des.filter.is_stable()  # Lbar stable
    if not zu.size:
        np.testing.assert_allclose(LG, 1.0, rtol=1e-8, atol=1e-9)


@pytest.mark.parametrize("name", list(CASES))
def test_l_equals_e9_evaluated_directly(name):
    zeros, poles, k, zu, d = CASES[name]
    g = _model(zeros, poles, k)
    L = design_zpetc(g).filter.freqresp(W)[:, 0, 0]
    zeros = np.asarray(zeros, dtype=complex)
    unstable = np.abs(zeros) >= 1 - 1e-9
    zs, zu = zeros[~unstable], zeros[unstable]
    A = np.prod(Z[:, None] - np.asarray(poles)[None, :], axis=1)
    Bs = np.prod(Z[:, None] - zs[None, :], axis=1) if zs.size else np.ones_like(Z)
    Bu_mirror = np.prod(1 / Z[:, None] - zu[None, :], axis=1) if zu.size else np.ones_like(Z)
    beta = abs(np.prod(1 - zu)) ** 2 if zu.size else 1.0
    ref = A * Bu_mirror / (beta * k * Bs)  # E9: L = A B_u(1/z) / (beta K B_s)
    np.testing.assert_allclose(L, ref, rtol=1e-7, atol=1e-9 * np.abs(ref).max())


def test_zero_at_plus_one_is_inverted_exactly():
    # a zero at z = 1 (integral action) is inverted, not compensated: L = L~ / (1 - z^-1) and
    # L G = 1 at every frequency (the product taken away from w = 0, where it is a limit)
    g = _model([1.0], [0.5, 0.3], 1.0)
    des = design_zpetc(g)
    assert des.integrators == 1 and des.unstable_zeros.size == 0
    assert des.normalised_at_w == 0.0
    w = W[1:]
    LG = des.filter.freqresp(w)[:, 0, 0] * g.freqresp(w)[:, 0, 0]
    np.testing.assert_allclose(LG, 1.0, rtol=1e-9)
    # L~ = L (1 - z^-1) is the ZPETC of G~ = G / (1 - z^-1) = z / ((z - .5)(z - .3))
    Lt = des.filter.tilde.freqresp(W)[:, 0, 0]
    np.testing.assert_allclose(Lt, (Z - 0.5) * (Z - 0.3) / Z, rtol=1e-9)
    assert des.noise_gain(400) == pytest.approx(20.0)


def test_zpetc_refusals():
    with pytest.raises(ShapeError, match="SISO"):
        design_zpetc(StateSpaceModel.gain(np.eye(2), 1.0))
    with pytest.raises(UnstableSystemError):
        design_zpetc(_model([0.2], [1.2, 0.5], 1.0))
    with pytest.raises(UnstableSystemError):
        design_zpetc(_model([], [1.0], 1.0))  # integrator: marginally stable is unstable here
    with pytest.raises(ShapeError, match="zero"):
        design_zpetc(StateSpaceModel([[0.5]], [[1.0]], [[0.0]], [[0.0]], 1.0))


def test_zpetc_static_gain():
    des = design_zpetc(StateSpaceModel.gain(4.0, 1.0))
    assert des.preview == 0
    np.testing.assert_allclose(des.filter.freqresp(W)[:, 0, 0], 0.25)


def test_multiloop_is_diagonal_with_loop_designs():
    g = example7_plant()
    ml = design_multiloop_zpetc(g)
    F = ml.filter.freqresp(W)
    np.testing.assert_allclose(F[:, 0, 1], 0.0, atol=1e-14)
    np.testing.assert_allclose(F[:, 1, 0], 0.0, atol=1e-14)
    G = g.freqresp(W)
    for i in range(2):
        LG = F[:, i, i] * G[:, i, i]
        np.testing.assert_allclose(LG, 1.0, rtol=1e-8, atol=1e-8)  # each G_ii minimum phase
        Li = design_zpetc(g.subsystem(i, i)).filter.freqresp(W)[:, 0, 0]
        np.testing.assert_allclose(F[:, i, i], Li, rtol=1e-9)
    # G_ii = k1 (z - 0.73)/(z (z - 0.97)): relative degree 1, no NMP zero
    assert ml.loop_previews == (1, 1) and ml.preview == 1
    assert ml.filter.is_stable()


def test_multiloop_common_preview_is_max():
    g11 = _model([1.5], [0.5, 0.2, 0.0], 1.0)   # d = 2, m = 1: preview 3
    g22 = _model([], [0.6], 2.0)                 # preview 1
    g = StateSpaceModel.from_blocks([[g11, StateSpaceModel.gain(0.0, 1e-3)],
                                     [_model([], [0.3], 0.1), g22]])
    ml = design_multiloop_zpetc(g)
    assert ml.loop_previews == (3, 1) and ml.preview == 3
    F = ml.filter.freqresp(W)
    for i, gi in enumerate((g11, g22)):
        np.testing.assert_allclose(F[:, i, i], design_zpetc(gi).filter.freqresp(W)[:, 0, 0],
                                   rtol=1e-8, atol=1e-10)


def test_multiloop_refusals():
    with pytest.raises(NotSquareError):
        design_multiloop_zpetc(StateSpaceModel.gain(np.ones((2, 3)), 1.0))
    unstable = StateSpaceModel([[1.1, 0], [0, 0.5]], np.eye(2), np.eye(2), np.zeros((2, 2)), 1.0)
    with pytest.raises(UnstableSystemError):
        design_multiloop_zpetc(unstable)
