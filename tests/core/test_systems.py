"""StateSpaceModel: responses, simulation, zeros, realisations and boundary conversions.

References: python-control (frequency_response, forced_response), slycot (AB08ND called
directly), scipy (generalized eigenvalues of the Rosenbrock pencil, dlti), mpmath (high-precision
evaluation of a zero-pole-gain product), and closed forms written down here.
"""

from __future__ import annotations

import control
import mpmath
import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from conftest import direct_freqresp, naive_simulate, random_stable_model, sort_roots
from slycot import ab08nd

from mimoilc import (
    ContinuousTimeError,
    ImproperSystemError,
    NonFiniteError,
    SamplingTimeError,
    ShapeError,
    StateSpaceModel,
    as_model,
)

W = np.linspace(0.0, np.pi, 257)


# ----------------------------------------------------------------------------- freqresp
def test_freqresp_matches_python_control_mimo(mimo14):
    Ts = mimo14.Ts
    sys = control.ss(mimo14.A, mimo14.B, mimo14.C, mimo14.D, Ts)
    # python-control's discrete-time omega is in rad/s: omega = w / Ts
    ref = control.frequency_response(sys, W[1:] / Ts).frdata  # (p, q, n_freq)
    got = mimo14.freqresp(W[1:])
    assert got.shape == (W.size - 1, 2, 2)
    np.testing.assert_allclose(got, np.moveaxis(ref, -1, 0), rtol=1e-9, atol=1e-12)


def test_freqresp_matches_direct_solve(mimo14):
    ref = direct_freqresp(mimo14.A, mimo14.B, mimo14.C, mimo14.D, W)
    np.testing.assert_allclose(mimo14.freqresp(W), ref, rtol=1e-9, atol=1e-12)


def test_freqresp_siso_shape_is_3d(siso_loop):
    assert siso_loop.freqresp([0.1, 0.2]).shape == (2, 1, 1)


def test_from_zpk_freqresp_matches_mpmath_product():
    zeros = [0.5, -1.2, 0.3 + 0.4j, 0.3 - 0.4j]
    poles = [0.9, 0.2, 0.7 + 0.6j, 0.7 - 0.6j, -0.5, 0.0]
    k = 2.5
    g = StateSpaceModel.from_zpk(zeros, poles, k, 0.01)
    assert g.n_states == len(poles)
    mpmath.mp.dps = 40
    w = np.linspace(0.01, np.pi - 0.01, 41)
    ref = []
    for wk in w:
        z = mpmath.exp(1j * mpmath.mpf(wk))
        num = mpmath.fprod([z - mpmath.mpc(zz) for zz in zeros])
        den = mpmath.fprod([z - mpmath.mpc(pp) for pp in poles])
        ref.append(complex(k * num / den))
    np.testing.assert_allclose(g.freqresp(w)[:, 0, 0], ref, rtol=1e-11)


def test_from_zpk_gain_and_improper():
    g = StateSpaceModel.from_zpk([], [], 3.0, 1.0)
    assert g.n_states == 0 and g.D[0, 0] == 3.0
    with pytest.raises(ImproperSystemError):
        StateSpaceModel.from_zpk([0.1, 0.2], [0.3], 1.0, 1.0)
    with pytest.raises(ShapeError):  # unpaired complex root
        StateSpaceModel.from_zpk([0.1 + 0.2j], [0.3, 0.4], 1.0, 1.0)


# ----------------------------------------------------------------------------- simulate
def test_simulate_matches_forced_response_and_naive_recursion_mimo(mimo14, rng):
    N = 300
    u = rng.standard_normal((N, 2))
    y = mimo14.simulate(u)
    sys = control.ss(mimo14.A, mimo14.B, mimo14.C, mimo14.D, mimo14.Ts)
    ref = control.forced_response(sys, np.arange(N) * mimo14.Ts, u.T, squeeze=False).outputs
    np.testing.assert_allclose(y, ref.T, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(y, naive_simulate(mimo14.A, mimo14.B, mimo14.C, mimo14.D, u),
                               rtol=1e-9, atol=1e-9)


def test_simulate_delay_chain_is_an_exact_shift(rng):
    # z^-5 I_2: a nilpotent A (one Jordan block per channel) -- the hard case for eigen-methods
    d = StateSpaceModel.delay(5, 2, 1.0)
    u = rng.standard_normal((50, 2))
    y = d.simulate(u)
    np.testing.assert_array_equal(y[:5], 0.0)
    np.testing.assert_allclose(y[5:], u[:-5], atol=1e-14)


def test_simulate_jordan_block_matches_closed_form():
    # A = [[a, 1], [0, a]]: A^k = [[a^k, k a^(k-1)], [0, a^k]]; impulse response of
    # C = [1, 0], B = [0, 1] is h[k] = (k-1) a^(k-2) for k >= 2 (h[0] = 0, h[1] = 0... )
    a = 0.9
    g = StateSpaceModel([[a, 1.0], [0.0, a]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]], 1.0)
    N = 200
    h = g.markov(N)[:, 0, 0]
    k = np.arange(N)
    ref = np.where(k >= 2, (k - 1) * a ** np.clip(k - 2, 0, None), 0.0)
    np.testing.assert_allclose(h, ref, rtol=1e-10, atol=1e-13)
    u = np.sin(0.1 * k)[:, None]
    np.testing.assert_allclose(g.simulate(u), naive_simulate(g.A, g.B, g.C, g.D, u),
                               rtol=1e-10, atol=1e-12)


def test_simulate_static_gain_and_signal_validation():
    g = StateSpaceModel.gain([[2.0, -1.0]], 1.0)
    u = np.array([[1.0, 1.0], [3.0, 2.0]])
    np.testing.assert_allclose(g.simulate(u), [[1.0], [4.0]])
    with pytest.raises(ShapeError):
        g.simulate(np.ones((4, 3)))
    with pytest.raises(NonFiniteError):
        g.simulate(np.array([[1.0, np.nan]]))


def test_markov_matches_powers_of_a(mimo14):
    A, B, C, D = mimo14.A, mimo14.B, mimo14.C, mimo14.D
    h = mimo14.markov(12)
    np.testing.assert_allclose(h[0], D)
    for k in range(1, 12):
        np.testing.assert_allclose(h[k], C @ np.linalg.matrix_power(A, k - 1) @ B,
                                   rtol=1e-9, atol=1e-12)


# ----------------------------------------------------------------------------- zeros
def _square_minimal(rng, n=6, m=2):
    while True:
        g = random_stable_model(rng, n, m, m, Ts=1.0, radius=0.9)
        if g.minimal().n_states == n:
            return g


def test_zeros_match_slycot_and_rosenbrock_pencil(rng):
    g = _square_minimal(rng)
    n, m = g.n_states, g.n_inputs
    got = g.zeros()
    # slycot AB08ND called directly on the (already minimal) realisation
    out = ab08nd(n, m, m, g.A.copy(), g.B.copy(), g.C.copy(), g.D.copy())
    nu = out[0]
    ref1 = scipy.linalg.eigvals(out[8][:nu, :nu], out[9][:nu, :nu])
    # generalized eigenvalues of the Rosenbrock pencil [[A, B], [C, D]] - z [[I, 0], [0, 0]]
    M = np.block([[g.A, g.B], [g.C, g.D]])
    E = scipy.linalg.block_diag(np.eye(n), np.zeros((m, m)))
    ref2 = scipy.linalg.eigvals(M, E)
    ref2 = ref2[np.isfinite(ref2) & (np.abs(ref2) < 1e8)]
    assert got.size == n  # D invertible: n finite zeros
    for ref in (ref1, ref2):
        assert ref.size == got.size
        np.testing.assert_allclose(sort_roots(got), sort_roots(ref), rtol=1e-7, atol=1e-9)


def test_zeros_of_known_siso_and_unstable_zeros():
    g = StateSpaceModel.from_zpk([1.5, -0.3], [0.5, 0.2, 0.1], 1.0, 1.0)
    np.testing.assert_allclose(np.sort(g.zeros().real), [-0.3, 1.5], atol=1e-10)
    np.testing.assert_allclose(g.unstable_zeros().real, [1.5], atol=1e-10)


def test_zeros_ignore_cancelled_modes():
    # (z - 0.5)/((z - 0.5)(z - 0.2)) realised non-minimally: the cancelled zero must not appear
    g = StateSpaceModel.from_zpk([0.5], [0.5, 0.2], 1.0, 1.0)
    assert g.minimal().n_states == 1
    assert g.zeros().size == 0


# ----------------------------------------------------------------------------- minimal
def test_minimal_removes_uncontrollable_and_unobservable_states(rng):
    g = random_stable_model(rng, 4, 2, 2, Ts=0.1)
    # append an uncontrollable state (B row 0) and an unobservable one (C column 0)
    A = scipy.linalg.block_diag(g.A, [[0.3]], [[-0.4]])
    A[0, 4] = 0.7  # couples, but the extra states get no input
    B = np.vstack([g.B, np.zeros((1, 2)), [[1.0, -1.0]]])
    C = np.hstack([g.C, [[1.0], [2.0]], np.zeros((2, 1))])
    big = StateSpaceModel(A, B, C, g.D, 0.1)
    red = big.minimal()
    assert red.n_states == 4
    np.testing.assert_allclose(red.freqresp(W), big.freqresp(W), rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(red.freqresp(W), g.freqresp(W), rtol=1e-9, atol=1e-10)


# ----------------------------------------------------------------------------- algebra
def test_series_parallel_append_from_blocks_frequency_domain(rng):
    a = random_stable_model(rng, 3, 2, 2, Ts=0.5)
    b = random_stable_model(rng, 2, 2, 2, Ts=0.5)
    Ga, Gb = a.freqresp(W), b.freqresp(W)
    np.testing.assert_allclose((a @ b).freqresp(W), Ga @ Gb, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(a.parallel(b, -1.0).freqresp(W), Ga - Gb, rtol=1e-9, atol=1e-10)
    app = a.append(b).freqresp(W)
    np.testing.assert_allclose(app[:, :2, :2], Ga, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(app[:, 2:, :2], 0.0, atol=1e-12)
    s = [[StateSpaceModel.from_zpk([0.1], [0.5, 0.2], 1.0, 0.5),
          StateSpaceModel.from_zpk([], [0.3], 2.0, 0.5)],
         [StateSpaceModel.gain(0.7, 0.5), StateSpaceModel.from_zpk([-0.2], [0.6], -1.0, 0.5)]]
    blk = StateSpaceModel.from_blocks(s)
    assert blk.shape == (2, 2) and blk.n_states == 4
    Gs = blk.freqresp(W)
    for i in range(2):
        for j in range(2):
            np.testing.assert_allclose(Gs[:, i, j], s[i][j].freqresp(W)[:, 0, 0],
                                       rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(blk.subsystem(1, 1).freqresp(W), s[1][1].freqresp(W),
                               rtol=1e-9, atol=1e-10)


def test_algebra_refuses_ts_and_shape_mismatch():
    a = StateSpaceModel.gain(np.eye(2), 0.1)
    b = StateSpaceModel.gain(np.eye(2), 0.2)
    with pytest.raises(SamplingTimeError, match="mismatch"):
        a @ b
    with pytest.raises(SamplingTimeError):
        a.parallel(b)
    with pytest.raises(ShapeError):
        a @ StateSpaceModel.gain(np.ones((3, 3)), 0.1)
    with pytest.raises(ShapeError):
        a.parallel(StateSpaceModel.gain(np.ones((2, 3)), 0.1))
    with pytest.raises(SamplingTimeError):
        StateSpaceModel.from_blocks([[a, b]])


# ----------------------------------------------------------------------------- as_model
def test_as_model_from_control_ss_tf_and_scipy_dlti():
    Ts = 0.02
    num, den = [1.0, -0.1], [1.0, -1.2, 0.35]
    ref = np.polyval(num, np.exp(1j * W)) / np.polyval(den, np.exp(1j * W))
    tf = control.tf(num, den, Ts)
    for sys in (tf, control.ss(tf), scipy.signal.dlti(num, den, dt=Ts)):
        m = as_model(sys)
        assert isinstance(m, StateSpaceModel) and m.Ts == Ts
        np.testing.assert_allclose(m.freqresp(W)[:, 0, 0], ref, rtol=1e-9)
    m = as_model(tf, Ts=Ts)
    assert m.n_states == 2
    # round trip through python-control
    back = m.to_control()
    assert back.dt == Ts
    z = np.exp(0.3j)
    np.testing.assert_allclose(complex(back(z)), np.polyval(num, z) / np.polyval(den, z),
                               rtol=1e-10)


def test_as_model_tuple_needs_ts():
    with pytest.raises(ContinuousTimeError):
        as_model((np.eye(1), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1))))
    m = as_model((0.5 * np.eye(1), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1))), Ts=0.1)
    assert m.Ts == 0.1


@pytest.mark.parametrize("sys", [
    control.tf([1.0], [1.0, 1.0]),                    # dt = 0: continuous
    control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]]),  # dt = 0
    control.tf([1.0], [1.0, 0.5], True),              # dt = True: unspecified sampling time
    scipy.signal.lti([1.0], [1.0, 1.0]),              # continuous scipy
])
def test_as_model_refuses_continuous_or_unspecified_time(sys):
    with pytest.raises(ContinuousTimeError):
        as_model(sys)


def test_as_model_refuses_ts_mismatch_and_unknown_types():
    with pytest.raises(SamplingTimeError, match="mismatch"):
        as_model(control.tf([1.0], [1.0, -0.5], 0.1), Ts=0.2)
    with pytest.raises(SamplingTimeError):
        as_model(scipy.signal.dlti([1.0], [1.0, -0.5], dt=0.1), Ts=0.01)
    with pytest.raises(ShapeError):
        as_model("not a model")


def test_constructor_validation():
    A, B, C, D = 0.5 * np.eye(2), np.ones((2, 1)), np.ones((1, 2)), np.zeros((1, 1))
    with pytest.raises(ContinuousTimeError):
        StateSpaceModel(A, B, C, D, 0.0)
    with pytest.raises(ContinuousTimeError):
        StateSpaceModel(A, B, C, D, None)
    with pytest.raises(SamplingTimeError):
        StateSpaceModel(A, B, C, D, -1e-3)
    with pytest.raises(NonFiniteError):
        StateSpaceModel(A, B, C, D, np.inf)
    with pytest.raises(NonFiniteError):
        StateSpaceModel(np.array([[np.nan, 0], [0, 0.1]]), B, C, D, 1.0)
    with pytest.raises(NonFiniteError):
        StateSpaceModel(A, B, C, [[np.inf]], 1.0)
    with pytest.raises(ShapeError):
        StateSpaceModel(A, np.ones((3, 1)), C, D, 1.0)
    with pytest.raises(ShapeError):
        StateSpaceModel(A, B, np.ones((1, 3)), D, 1.0)
    with pytest.raises(ShapeError):
        StateSpaceModel(np.ones((2, 3)), B, C, D, 1.0)
    with pytest.raises(ShapeError):
        StateSpaceModel.delay(-1, 1, 1.0)
    g = StateSpaceModel(A, B, C, D, 1.0)
    with pytest.raises(ShapeError):
        g.freqresp(np.ones((2, 2)))
    with pytest.raises(NonFiniteError):
        g.freqresp([0.1, np.nan])


def test_model_is_immutable():
    g = StateSpaceModel(0.5 * np.eye(1), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1)), 1.0)
    with pytest.raises(ValueError):
        g.A[0, 0] = 2.0
    with pytest.raises(AttributeError):
        g.Ts = 2.0
    assert g.is_stable() and not StateSpaceModel([[1.0]], [[1.0]], [[1.0]], [[0.0]],
                                                 1.0).is_stable()


def test_checks_moved_to_the_validation_layer_are_still_in_systems():
    from mimoilc import _validate
    from mimoilc.core import systems

    assert systems.check_same_ts is _validate.check_same_ts
    assert systems.check_signal is _validate.check_signal
    assert systems.check_same_ts(1e-3, None, 1e-3 * (1 + 1e-12)) == 1e-3
    with pytest.raises(SamplingTimeError):
        systems.check_same_ts(1e-3, 2e-3)
    assert systems.check_signal(np.arange(3.0), 1).shape == (3, 1)
