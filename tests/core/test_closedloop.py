"""ClosedLoop: S and SP against the frequency-domain formulas and python-control's feedback."""

from __future__ import annotations

import control
import numpy as np
import pytest

from mimoilc import (
    SamplingTimeError,
    ShapeError,
    StateSpaceModel,
    UnstableSystemError,
    closed_loop,
)

W = np.linspace(0, np.pi, 201)


@pytest.fixture
def loop2x2():
    Ts = 1e-3
    # two lightly coupled "motor-like" loops: P = plant with integrator-ish modes, C = lead
    P = StateSpaceModel.from_blocks([
        [StateSpaceModel.from_zpk([-0.9], [0.99, 0.95], 0.02, Ts),
         StateSpaceModel.from_zpk([], [0.9], 0.005, Ts)],
        [StateSpaceModel.from_zpk([], [0.8], -0.004, Ts),
         StateSpaceModel.from_zpk([-0.5], [0.98, 0.9], 0.03, Ts)]])
    C = StateSpaceModel.from_zpk([0.9], [0.3], 2.0, Ts).append(
        StateSpaceModel.from_zpk([0.85], [0.2], 1.5, Ts))
    return P, C


def test_s_and_sp_match_frequency_domain_formulas(loop2x2):
    P, C = loop2x2
    cl = closed_loop(P, C)
    Pw, Cw = P.freqresp(W), C.freqresp(W)
    S_ref = np.linalg.inv(np.eye(2) + Pw @ Cw)
    np.testing.assert_allclose(cl.S.freqresp(W), S_ref, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(cl.SP.freqresp(W), S_ref @ Pw, rtol=1e-8, atol=1e-10)
    assert cl.S.is_stable() and cl.SP.is_stable()
    assert np.max(np.abs(cl.closed_loop_poles)) < 1
    assert cl.Ts == P.Ts


def test_sp_matches_python_control_feedback(loop2x2):
    P, C = loop2x2
    cl = closed_loop(P, C)
    ref = control.feedback(P.to_control(), C.to_control(), sign=-1)  # P (I + C P)^-1 = SP
    got = cl.SP.freqresp(W[1:])
    np.testing.assert_allclose(got, np.moveaxis(ref(np.exp(1j * W[1:])), -1, 0),
                               rtol=1e-8, atol=1e-10)
    # closed-loop poles: same as python-control's
    np.testing.assert_allclose(np.sort_complex(cl.closed_loop_poles),
                               np.sort_complex(ref.poles()), rtol=1e-7, atol=1e-9)


def test_feedthrough_controller_and_plant():
    Ts = 0.1
    P = StateSpaceModel([[0.5]], [[1.0]], [[1.0]], [[0.5]], Ts)  # biproper
    C = StateSpaceModel.gain(0.8, Ts)
    cl = closed_loop(P, C)
    Pw, Cw = P.freqresp(W), C.freqresp(W)
    np.testing.assert_allclose(cl.SP.freqresp(W), Pw / (1 + Pw * Cw), rtol=1e-10)


def test_unstable_loop_is_refused():
    Ts = 1.0
    P = StateSpaceModel.from_zpk([], [0.5], 1.0, Ts)
    # closed-loop pole 0.5 - k: k = 3 puts it at -2.5
    with pytest.raises(UnstableSystemError, match="2.5"):
        closed_loop(P, StateSpaceModel.gain(3.0, Ts))
    # positive feedback that moves the pole to 1 (marginal) is refused too
    with pytest.raises(UnstableSystemError):
        closed_loop(P, StateSpaceModel.gain(-0.5, Ts))
    assert closed_loop(P, StateSpaceModel.gain(0.5, Ts)).SP.is_stable()


def test_closed_loop_bad_input():
    Ts = 1.0
    P = StateSpaceModel.from_zpk([], [0.5], 1.0, Ts).append(
        StateSpaceModel.from_zpk([], [0.5], 1.0, Ts))
    with pytest.raises(ShapeError):
        closed_loop(P, StateSpaceModel.gain(np.ones((3, 2)), Ts))
    with pytest.raises(SamplingTimeError):
        closed_loop(P, StateSpaceModel.gain(np.eye(2), 2.0))
    # algebraic loop: I + D_P D_C singular
    Pd = StateSpaceModel.gain(1.0, Ts)
    with pytest.raises(ShapeError, match="algebraic"):
        closed_loop(Pd, StateSpaceModel.gain(-1.0, Ts))
