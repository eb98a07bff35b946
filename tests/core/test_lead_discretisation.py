"""The lead filter's Tustin discretisation (closed form, :mod:`mimoilc.core.feedback`) against
python-control's ``sample_system(..., "tustin", prewarp_frequency=wc)``, the route it replaces.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from mimoilc.core.feedback import _lead_discrete, lead_filter
from mimoilc.core.systems import StateSpaceModel, as_model
from mimoilc.studies.printer.feedback import printer_feedback


def _control_route(fc, phase, lowpass, Ts):
    """The previous implementation: analogue lead (and low-pass) in python-control, sampled."""
    wc = 2 * np.pi * fc
    s = np.sin(np.radians(phase))
    beta = (1 + s) / (1 - s)
    wz, wp = wc / np.sqrt(beta), wc * np.sqrt(beta)
    C = control.tf([1 / wz, 1.0], [1 / wp, 1.0])
    if lowpass is not None:
        C = C * control.tf([1.0], [1 / (2 * np.pi * lowpass), 1.0])
    return control.sample_system(C, Ts, "tustin", prewarp_frequency=wc)


CASES = [(6.0, 50.0, None, 1e-3), (5.5, 50.0, None, 1e-3), (10.0, 40.0, 100.0, 1e-3),
         (200.0, 80.0, None, 1e-3), (0.01, 10.0, 3.0, 1e-3), (2e3, 45.0, 1e4, 1e-5),
         (450.0, 60.0, 480.0, 1e-3)]


@pytest.mark.parametrize("fc, phase, lowpass, Ts", CASES)
def test_tustin_coefficients_are_python_controls(fc, phase, lowpass, Ts):
    b, a, wc = _lead_discrete(fc, phase, lowpass, Ts)
    ref = _control_route(fc, phase, lowpass, Ts)
    num, den = ref.num[0][0], ref.den[0][0]
    np.testing.assert_allclose(a, den / den[0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(b, num / den[0], rtol=1e-12, atol=1e-12 * np.abs(b).max())
    assert wc == pytest.approx(2 * np.pi * fc)


@pytest.mark.parametrize("fc, phase, lowpass, Ts", CASES[:3])
def test_lead_filter_response_is_python_controls(fc, phase, lowpass, Ts):
    P = StateSpaceModel.from_zpk([-1.0], [1.0, 0.99], 1e-4, Ts)  # an integrating stage
    Cf = lead_filter(P, fc, phase, lowpass)
    ref = as_model(control.ss(_control_route(fc, phase, lowpass, Ts)))
    wd = 2 * np.pi * fc * Ts
    g = abs(P.freqresp([wd])[0, 0, 0] * ref.freqresp([wd])[0, 0, 0])
    w = np.linspace(1e-4, np.pi, 200)
    H = ref.freqresp(w) / g  # the low-pass has its zero at z = -1: absolute tolerance there
    np.testing.assert_allclose(Cf.freqresp(w), H, rtol=1e-11, atol=1e-13 * np.abs(H).max())
    assert Cf.n_states == (1 if lowpass is None else 2)


def test_the_printer_feedback_is_the_same_as_with_python_control():
    C = printer_feedback()
    from mimoilc.studies.printer.model import printer_plant

    P = printer_plant()
    w = np.linspace(1e-4, np.pi, 300)
    for i, fc in enumerate((6.0, 5.5)):
        ref = as_model(control.ss(_control_route(fc, 50.0, None, P.Ts)))
        wd = 2 * np.pi * fc * P.Ts
        g = abs(P.subsystem(i, i).freqresp([wd])[0, 0, 0] * ref.freqresp([wd])[0, 0, 0])
        np.testing.assert_allclose(C.freqresp(w)[:, i, i], ref.freqresp(w)[:, 0, 0] / g,
                                   rtol=1e-12)
        # the same first-order realisation (controllable canonical form): matrices to rounding
        np.testing.assert_allclose(C.A[i, i], ref.A[0, 0], rtol=1e-14)
