"""Filter behaviours that the mutation campaign (docs/mutation.md) showed untested.

``PreviewFilter.diagonal`` of an integrating filter (``L = L~ D^-1``) and a plain one that is not
square: the plain block gets a trivial running-sum factor with one channel per *input*, and the
result equals the block-diagonal of the two responses, each written out here by a dense solve
per frequency (``direct_freqresp``) times ``e^{jwp}`` and ``1 / (1 - e^{-jw})`` for the running sum.
"""

import numpy as np
import pytest
from conftest import direct_freqresp, random_stable_model

from mimoilc.core.filters import PreviewFilter
from mimoilc.core.integrators import IntegratorFactor

TS = 1e-3


def test_diagonal_of_integrating_and_plain_nonsquare_filter(rng):
    lt0 = random_stable_model(rng, 3, 1, 1, TS, radius=0.8)  # L~_0: 1 x 1, preview 2
    lb1 = random_stable_model(rng, 4, 1, 2, TS, radius=0.8)  # L_1: 1 x 2 (2 inputs), preview 1
    f0 = PreviewFilter.with_integrators(PreviewFilter(lt0, 2), IntegratorFactor((1,), TS))
    f1 = PreviewFilter(lb1, 1)
    L = PreviewFilter.diagonal([f0, f1])
    assert L.shape == (2, 3)
    assert L.preview == 2
    assert L.integrators is not None
    assert L.integrators.multiplicity == (1, 0, 0)  # one channel per input of each block
    w = np.array([0.01, 0.4, 1.3, np.pi])
    z = np.exp(1j * w)
    ref = np.zeros((w.size, 2, 3), dtype=complex)
    ref[:, :1, :1] = (z ** 2 / (1 - 1 / z))[:, None, None] * direct_freqresp(
        lt0.A, lt0.B, lt0.C, lt0.D, w)
    ref[:, 1:, 1:] = z[:, None, None] * direct_freqresp(lb1.A, lb1.B, lb1.C, lb1.D, w)
    np.testing.assert_allclose(L.freqresp(w), ref, rtol=1e-9, atol=1e-12)
    # L~ = L D: the running sum removed again, plain block untouched
    ref_t = ref.copy()
    ref_t[:, :1, :1] *= (1 - 1 / z)[:, None, None]
    np.testing.assert_allclose(L.tilde.freqresp(w), ref_t, rtol=1e-9, atol=1e-12)


def test_diagonal_applies_each_block_to_its_own_inputs(rng):
    """The time-domain action of the combined filter: block 0 on input 0, block 1 on inputs 1-2."""
    lt0 = random_stable_model(rng, 2, 1, 1, TS, radius=0.7)
    lb1 = random_stable_model(rng, 2, 1, 2, TS, radius=0.7)
    f0 = PreviewFilter.with_integrators(PreviewFilter(lt0, 1), IntegratorFactor((1,), TS))
    f1 = PreviewFilter(lb1, 1)
    L = PreviewFilter.diagonal([f0, f1])
    e = rng.standard_normal((40, 3))
    out = L.apply(e)
    np.testing.assert_allclose(out[:, :1], f0.apply(e[:, :1]), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(out[:, 1:], f1.apply(e[:, 1:]), rtol=1e-10, atol=1e-12)
    # the running sum: f0 on e equals L~_0 on cumsum(e)
    np.testing.assert_allclose(f0.apply(e[:, :1]),
                               PreviewFilter(lt0, 1).apply(np.cumsum(e[:, :1], axis=0)),
                               rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("b", [[0.25], [2.0]])
def test_static_zero_phase_filter_applies_b0_squared(b):
    """``q_c = b0 / a0`` static (after normalisation by ``a0 = 4``): ``Q = (b0 / a0)^2``."""
    from mimoilc.core.filters import ZeroPhaseFilter

    q = ZeroPhaseFilter(b=b, a=[4.0], n_channels=2, Ts=TS)
    x = np.arange(10.0).reshape(5, 2)
    np.testing.assert_allclose(q.apply(x), x * (b[0] / 4.0) ** 2, rtol=1e-15)


def naive_iir(b, a, x):
    """``a[0] y[k] = sum_i b[i] x[k-i] - sum_{i>0} a[i] y[k-i]``, one sample at a time."""
    y = np.zeros_like(x)
    for k in range(x.shape[0]):
        acc = sum(b[i] * x[k - i] for i in range(len(b)) if k - i >= 0)
        acc = acc - sum(a[i] * y[k - i] for i in range(1, len(a)) if k - i >= 0)
        y[k] = acc / a[0]
    return y


def test_constant_numerator_iir_filters_forward_then_backward():
    """``q_c = 0.5 / (1 - 0.5 z^-1)`` (``b`` of length 1, ``a`` of length 2): not a static gain."""
    from mimoilc.core.filters import ZeroPhaseFilter

    b, a = [0.5], [1.0, -0.5]
    q = ZeroPhaseFilter(b=b, a=a, n_channels=2, Ts=TS)
    x = np.random.default_rng(3).standard_normal((30, 2))
    ref = naive_iir(b, a, naive_iir(b, a, x)[::-1])[::-1]
    np.testing.assert_allclose(q.apply(x), ref, rtol=1e-12, atol=1e-14)
