"""E11 on a SISO belt drive with an integrating PID (tests/hinf/belt_plant.py): a plant whose
``G~ = SP / (1 - z^-1)`` spans 10^11 in gain and whose first Markov parameter is ~1e-10 of its
peak.

References, independent of mimoilc's evaluation: python-control's frequency responses of ``SP``
and of the causal part ``L~`` of the returned filter, ``E3(w) = |q(w)| |1 - e^{jwp} L~ SP /
(1 - e^-jw)|`` with ``|q|`` from ``scipy.signal.freqz`` of the Butterworth prototype; the
closed-form bound of E11 with ``Q = I`` at the unstable zero ``a``: every stable ``Lbar`` has
``||z^-p - Lbar SP~|| >= |a|^-(p - 1)`` (one delay of ``SP~`` absorbed; maximum modulus).
"""

import warnings

import control
import numpy as np
import pytest
import scipy.signal
from belt_plant import NMP_ZERO, belt_sp

from mimoilc import design_hinf
from mimoilc.core.filters import ZeroPhaseFilter
from mimoilc.hinf.result import HinfAccuracyWarning
from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc

W = np.r_[np.logspace(-6, -2, 400), np.linspace(1e-2, np.pi, 4000)]


def e3_reference(sp, L, order, wc, w=W):
    """E3 of ``L`` (with its running sum) on ``sp`` by python-control and scipy (docstring)."""
    z = np.exp(1j * w)
    g = control.ss(sp.A, sp.B, sp.C, sp.D, sp.Ts)(z)
    part = L.lbar_tilde if L.integrators is not None else L.lbar
    lt = control.ss(part.A, part.B, part.C, part.D, sp.Ts)(z)
    g, lt = np.ravel(g), np.ravel(lt)
    ls = z ** L.preview * lt * g / (1.0 - 1.0 / z) if L.integrators is not None \
        else z ** L.preview * lt * g
    if order is None:
        q = np.ones_like(w)
    else:
        b, a = scipy.signal.butter(order, wc / np.pi)
        q = np.abs(scipy.signal.freqz(b, a, worN=w)[1]) ** 2
    return q * np.abs(1.0 - ls)


@pytest.fixture(scope="module")
def sp():
    return belt_sp()


def test_butterworth_design_learns_where_it_ended_at_L_zero(sp):
    """Butterworth 3 / 0.3 rad/sample, preview 3: E3 was 1.0003 (rho = 1e-4 replaced a first
    Markov parameter of 9e-11 and forced L ~ 0 wherever |SP| < rho); now the problem is solved
    unregularised and E3 (recomputed) is below 0.01, below MIMO ZPETC's with the same Q
    (0.0013 against 0.0061: E11 is optimal over stable filters, ZPETC delayed one sample is
    one of them)."""
    Q = ZeroPhaseFilter.butterworth(3, 0.3, 1, sp.Ts)
    d = design_hinf(sp, 3, Q)
    assert d.regularisation.rho == 0.0
    assert d.stable and d.info["route"] == "two-block" and d.info["certified"]
    ref = e3_reference(sp, d.filter, 3, 0.3)
    assert np.max(ref) < 0.01
    assert d.achieved_norm == pytest.approx(np.max(ref), rel=1e-4)  # the same curve's peak
    assert d.achieved_norm <= d.gamma * (1 + 1e-6)
    zp = design_mimo_zpetc(sp)
    assert np.max(e3_reference(sp, zp.filter, 3, 0.3)) > 2 * np.max(ref)


@pytest.mark.parametrize("preview", [2, 3])
def test_q_identity_reaches_the_closed_form_optimum(sp, preview):
    """Q = I (single-block route). SB10DD on G~ directly 'certified' 9.4e-6 at preview 3, below
    the bound |a|^-(p - 1) = 0.0316 that no stable filter beats, with the filter at 0.46; with
    the level screen it stops at 0.37 (filter 0.19), so the SISO retry solves E11 for M G~,
    M the inverse of G~'s minimum-phase factor (exact): gamma and E3 (recomputed) sit at the
    bound, E3 within 1 %, and the design says it was preconditioned."""
    bound = abs(NMP_ZERO) ** -(preview - 1)
    d = design_hinf(sp, preview)
    ref = np.max(e3_reference(sp, d.filter, None, None))
    assert d.gamma >= bound * (1 - 1e-3)  # a level accepted on the 1e-3 screen
    assert ref >= bound * (1 - 1e-3)  # python-control near w = 0: ~1e-4
    assert ref <= bound * 1.01 and d.achieved_norm <= bound * 1.01
    # python-control's responses near w = 0 are off by up to ~1 % on this plant (40-digit
    # solves of the Butterworth design's law: 0.001507 where they give 0.00154)
    assert d.achieved_norm == pytest.approx(ref, rel=1e-2)
    assert d.info["preconditioned"] == "min-phase inverse"
    assert "minimum-phase factor" in d.regularisation.note


def test_direct_single_block_level_is_screened(sp):
    """Without the retry (the direct problem only): every level counted is met by its
    controller, so gamma respects the bound and the achieved norm is not below E3 recomputed
    (above it: mimoilc's evaluation of this filter near w = 0 reads 0.19-0.25 where 40-digit
    solves give 0.034); the solver-limited flag is set."""
    from mimoilc.core.integrators import split_integrators
    from mimoilc.core.scaling import normalise
    from mimoilc.hinf.single_block import design_single_block as _substitution

    gt, _ = split_integrators(normalise(sp).normalised)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", HinfAccuracyWarning)
        d = _substitution(gt, 3, ZeroPhaseFilter.identity(1, sp.Ts), 1e-2, 1e-6, None, 200,
                          True)
    assert d.gamma >= abs(NMP_ZERO) ** -2 * (1 - 1e-3)
    assert d.info["solver_limited"]
