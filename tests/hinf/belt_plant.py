"""The SISO two-mass belt drive of tests/hinf/test_hinf_belt.py and tests/cli/test_hinf_belt_cli.py:
load position [um] over force, sampled at 2 kHz, in a loop with a PID with integrator.

SP (6 states) has its zeros at -5.62, -0.509, 0.080, 0.778 and 1 (the integrator); its gain
spans about 10^11 between low frequency and Nyquist once the zero at 1 is divided out.
"""

import numpy as np

from mimoilc.core.systems import StateSpaceModel

A = np.array([[ 9.9513311149729755e-01,  3.2307435422868347e-02,  7.1947867761970325e-04,
     -3.8549989772981477e-05,  3.6077571659217209e-06, -9.3439602220833900e-04],
    [ 3.2756398912213852e-02,  7.8233475189139767e-01, -1.7284841004212724e-03,
     -2.6679818386347669e-03, -1.7489667963611606e-04,  6.1367129902434436e-03],
    [ 0.0000000000000000e+00,  1.1533397825287846e-02,  7.6926132291102811e-01,
         1.9067574896185013e-01,  9.8889677705934192e-03,  2.1510201005867178e-03],
    [ 0.0000000000000000e+00,  0.0000000000000000e+00, -3.4221714005665810e-01,
         1.1862010098146789e+00,  9.9871847955704893e-03, -4.1841432197533019e-03],
    [ 0.0000000000000000e+00,  0.0000000000000000e+00,  0.0000000000000000e+00,
         1.9859460761024389e-01,  1.0096124897411085e+00,  1.6263114482723873e-02],
    [ 0.0000000000000000e+00,  0.0000000000000000e+00,  0.0000000000000000e+00,
         0.0000000000000000e+00, -5.0042829465347827e-01,  9.9585680435826851e-01]])
B = np.array([[ 7.1377721996360123e-05],
    [-1.5968423044250481e-03],
    [ 4.7232647089488614e-02],
    [-5.4547634492108518e-02],
    [-5.7291633037961313e-03],
    [ 3.1795461669900405e-04]])
C = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 1.4142135623730954]])
D = np.array([[0.0]])
TS = 0.0005

#: The unstable zero of SP (E11's bound with Q = I is |a|^-(p - 1) for preview p).
NMP_ZERO = -5.62379413


def belt_sp() -> StateSpaceModel:
    """SP of the belt drive (1 x 1, Ts = 0.5 ms)."""
    return StateSpaceModel(A, B, C, D, TS)
