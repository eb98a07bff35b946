"""MIMO ZPETC on a SISO loop with an integrating PID: the Smith route cannot start (its MFD misses
1e-6 on a gain spanning 10^11 over frequency), the state-space check misses the exact inverse's
1e-7, and the auto route keeps the state-space ``L`` because ``L G`` matches ``phi_r`` to the
looser ``LOOSE_LG_TOL``, saying so. The references are python-control's frequency responses of
the loop and of the returned filter, and the SISO ZPETC of the same loop (E9)."""

import json

import control
import numpy as np
import pytest

from mimoilc import StateSpaceModel
from mimoilc.cli import main
from mimoilc.errors import DesignError
from mimoilc.inversion.mimo_zpetc import LOOSE_LG_TOL, design_mimo_zpetc
from mimoilc.inversion.zpetc import design_multiloop_zpetc


def _belt_drive_loop():
    """SP of a two-mass belt drive (load position in um, 2 kHz) under a PID with integrator."""
    m1, m2, k, c = 0.5, 1.2, 4e4, 8.0
    A = np.array([[0, 1, 0, 0], [-k / m1, -c / m1, k / m1, c / m1], [0, 0, 0, 1],
                  [k / m2, c / m2, -k / m2, -c / m2]])
    B = np.array([[0], [1 / m1], [0], [0]])
    C = np.array([[0, 0, 1e6, 0]])
    Ts = 5e-4
    Pd = control.c2d(control.ss(A, B, C, 0), Ts, "zoh")
    s = control.tf("s")
    Kc = 2e-4 * (1 + 1 / (0.5 * s)) * (1 + 0.05 * s) / (1 + 0.002 * s)
    Kd = control.c2d(control.ss(Kc), Ts, "tustin")
    S = control.feedback(control.ss(1, 0, 0, 1, Ts), Pd * Kd)
    SP = control.ss(control.minreal(S * Pd, verbose=False))
    sp = StateSpaceModel(SP.A, SP.B, SP.C, SP.D, Ts)
    if not sp.is_stable():  # minreal left the integrator's pole-zero pair (BLAS rounding)
        sp = sp.minimal()
        SP = control.ss(sp.A, sp.B, sp.C, sp.D, Ts)
    return sp, SP


@pytest.fixture(scope="module")
def loop():
    return _belt_drive_loop()


def test_the_case_is_the_one_described(loop):
    sp, _ = loop
    with pytest.raises(DesignError, match="right MFD does not reproduce G"):
        design_mimo_zpetc(sp, route="smith")
    with pytest.raises(DesignError, match="failed its check"):
        design_mimo_zpetc(sp, route="state-space")


def test_auto_keeps_the_looser_state_space_filter_and_says_so(loop):
    sp, sp_c = loop
    d = design_mimo_zpetc(sp)
    assert d.route == "state-space"
    assert d.notes[-1].endswith("the state-space L was kept")
    assert "accepted <= 0.0001" in d.notes[0]
    # independent: L SP - phi on the unit circle from python-control's responses
    w = np.linspace(1e-3, np.pi, 2001)
    g = sp_c.frequency_response(w / sp.Ts).complex.ravel()
    L = d.filter  # L = z^p Lbar, Lbar holding the running sum D^-1 of the integrating loop
    lbar = control.ss(L.lbar.A, L.lbar.B, L.lbar.C, L.lbar.D, sp.Ts)
    z = np.exp(1j * w)
    lz = lbar.frequency_response(w / sp.Ts).complex.ravel() * z ** L.preview
    lg = lz * g
    # L G = phi_r is real and in [0, 1] (zero phase); the imaginary part is the error
    assert np.max(np.abs(lg.imag)) <= LOOSE_LG_TOL
    assert np.max(np.abs(lg.imag)) > 1e-9  # the looser path: not an exact inverse
    # the same loop by the SISO ZPETC (E9): the same phi_r, so L G agree to the loose tolerance
    ml = design_multiloop_zpetc(sp).filter
    lg_ml = ml.freqresp(w)[:, 0, 0] * sp.freqresp(w)[:, 0, 0]
    assert np.max(np.abs(lg - lg_ml)) <= 2 * LOOSE_LG_TOL


def test_cli_prints_the_notes_and_exits_0(loop, tmp_path, capsys):
    sp, _ = loop
    f = tmp_path / "sp.npz"
    np.savez(f, A=sp.A, B=sp.B, C=sp.C, D=sp.D, Ts=sp.Ts)
    code = main(["design", str(f), "--method", "mimo-zpetc", "--q-order", "2", "--q-cutoff",
                 "0.5", "--json"])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    out = json.loads(cap.out)
    assert out["route"] == "state-space"
    assert any(n.endswith("the state-space L was kept") for n in out["notes"])
    assert "the state-space L was kept" in cap.err
