"""ZPETC behaviours that the mutation campaign (docs/mutation.md) showed untested.

* the normalisation when ``B_u(1) = 0`` to rounding (an unstable zero at ``z = 1 + delta``, too far
  from 1 for the integrator split and close enough for ``|B_u(1)|`` to vanish against
  ``1e-8 prod(1 + |z_u|)``): ``beta`` is ``max_w |B_u(e^{jw})|^2`` on ``[0, pi]`` and ``L G = 1``
  at that frequency. References: the closed form of ``|B_u|^2`` maximised by scipy, and ``L G``
  from the filter's and the plant's own frequency responses;
* the per-loop running sums of a multi-loop design (``MultiloopZpetcDesign.integrators``) against
  the plant we built (loop 0 has a zero at ``z = 1``, loop 1 none).
"""

import numpy as np
import pytest
import scipy.optimize

from mimoilc import StateSpaceModel, design_multiloop_zpetc, design_zpetc

TS = 1e-3


def bu_mag2(zu, w):
    """``|prod_i (e^{jw} - z_i)|^2`` written out (closed form of ``|B_u|^2``)."""
    z = np.exp(1j * np.atleast_1d(w))
    out = np.ones(z.shape)
    for zi in zu:
        out = out * np.abs(z - zi) ** 2
    return out


def test_bu1_vanishing_single_zero_normalised_at_nyquist():
    """``B_u = z - (1 + delta)``: ``|B_u|^2 = 1 + (1 + delta)^2 - 2 (1 + delta) cos w`` is largest at
    ``w = pi`` with ``(2 + delta)^2``. ``delta = 1.5e-8`` gives ``|B_u(1)| = 1.5e-8``, between
    ``1e-8`` and ``1e-8 prod(1 + |z_u|) = 2e-8``: only the second threshold takes this branch."""
    delta = 1.5e-8
    g = StateSpaceModel.from_zpk([1 + delta], [0.5, 0.3], 1.0, TS)
    d = design_zpetc(g)
    assert d.integrators == 0  # not split off as a running sum
    assert d.unstable_zeros.size == 1
    assert d.normalised_at_w == pytest.approx(np.pi, abs=1e-12)
    assert d.beta == pytest.approx((2 + delta) ** 2, rel=1e-12)
    w = np.array([np.pi, 1.0, 0.2])
    lg = d.filter.freqresp(w)[:, 0, 0] * g.freqresp(w)[:, 0, 0]
    assert lg[0] == pytest.approx(1.0, rel=1e-9)
    np.testing.assert_allclose(lg.real, bu_mag2(d.unstable_zeros, w) / (2 + delta) ** 2,
                               rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(lg.imag, 0.0, atol=1e-9)


def test_bu1_vanishing_normalised_where_bu_peaks_below_one_rad():
    """Zeros at ``1 + delta`` and ``-1.1, -1.3, -1.5, -1.7``: ``|B_u|^2`` peaks at ``w ~ 0.94`` (inside
    ``[0, 1]``, where a grid that does not start at ``w = 0`` misses or mirrors it)."""
    delta = 1.5e-8
    zu = [1 + delta, -1.1, -1.3, -1.5, -1.7]
    g = StateSpaceModel.from_zpk(zu, [0.5, 0.4, 0.3, 0.2, 0.1, 0.0], 1.0, TS)
    d = design_zpetc(g)
    assert d.integrators == 0 and d.unstable_zeros.size == 5
    ref = scipy.optimize.minimize_scalar(lambda w: -bu_mag2(zu, w)[0], bounds=(0.0, np.pi),
                                         method="bounded", options={"xatol": 1e-10})
    assert 0.5 < ref.x < 1.0
    assert d.normalised_at_w == pytest.approx(ref.x, abs=np.pi / 2048)  # the design's grid step
    assert d.beta == pytest.approx(-ref.fun, rel=1e-5)
    w = np.array([d.normalised_at_w])
    lg = d.filter.freqresp(w)[0, 0, 0] * g.freqresp(w)[0, 0, 0]
    assert lg == pytest.approx(1.0, rel=1e-8)


def test_multiloop_integrators_per_loop():
    """Loop 0: ``(z - 1) / ((z - 0.5)(z - 0.2))`` integrates; loop 1: ``0.5 / (z - 0.5)`` does not."""
    g0 = StateSpaceModel.from_zpk([1.0], [0.5, 0.2], 1.0, TS)
    g1 = StateSpaceModel.from_zpk([], [0.5], 0.5, TS)
    d = design_multiloop_zpetc(g0.append(g1))
    f = d.integrators
    assert f.multiplicity == (1, 0)
    assert f.channels == (0,)
    assert f.Ts == TS
    rep = d.zero_report()
    assert rep["integrating_loops"] == [0]
    assert [lp["inverted_zeros"]["at_z_1"] for lp in rep["loops"]] == [1, 0]
    # L G = 1 in both loops away from w = 0 (no unstable zeros): the running sum inverts z = 1
    w = np.array([0.05, 0.7])
    lg = np.einsum("kij,kjl->kil", d.filter.freqresp(w), g0.append(g1).freqresp(w))
    np.testing.assert_allclose(lg, np.broadcast_to(np.eye(2), lg.shape), atol=1e-9)


def test_bu1_small_but_above_tolerance_normalised_at_dc():
    """``delta = 2.5e-8``: ``|B_u(1)| = 2.5e-8`` is above the tolerance
    ``1e-8 prod(1 + |z_u|) = 2e-8``, so E9's own normalisation holds: ``beta = B_u(1)^2`` and
    ``L G = 1`` at ``w = 0``."""
    delta = 2.5e-8
    g = StateSpaceModel.from_zpk([1 + delta], [0.5, 0.3], 1.0, TS)
    d = design_zpetc(g)
    assert d.integrators == 0 and d.unstable_zeros.size == 1
    assert d.normalised_at_w == 0.0
    assert d.beta == pytest.approx(delta ** 2, rel=1e-6)
    w = np.array([0.0, 1.0])
    lg = d.filter.freqresp(w)[:, 0, 0] * g.freqresp(w)[:, 0, 0]
    assert lg[0] == pytest.approx(1.0, rel=1e-5)
    assert lg[1].real == pytest.approx(bu_mag2(d.unstable_zeros, 1.0)[0] / delta ** 2, rel=1e-5)


@pytest.mark.parametrize("k", [3e-7, 1.0, 4e5])
def test_gain_is_the_first_nonzero_markov_parameter(k):
    """``K`` of E9 (``ZpetcDesign.gain``): the first nonzero ``C A^(i-1) B`` of the plant, from
    powers of ``A``, in the plant's own units (the design runs on a normalised copy)."""
    g = StateSpaceModel.from_zpk([0.3, -2.0], [0.5, 0.2, -0.4, 0.1], k, TS)
    d = design_zpetc(g)
    h = [float(g.D[0, 0])] + [float((g.C @ np.linalg.matrix_power(g.A, i - 1) @ g.B)[0, 0])
                              for i in range(1, 6)]
    first = next(x for x in h if abs(x) > 1e-12 * k)
    assert h.index(first) == 2 and first == pytest.approx(k, rel=1e-9)  # relative degree 2
    assert d.gain == pytest.approx(first, rel=1e-9)
    # d = deg A - deg B_s - deg B_u = 4 - 1 - 1, preview d + m = 3
    assert d.delay == 2 and d.preview == 3


@pytest.mark.parametrize("k", [3e-7, 4e5])
def test_multiloop_loop_gains_in_plant_units(k):
    """Each loop's ``K`` is the first nonzero Markov parameter of ``SP_ii`` (powers of ``A``),
    although the loops are designed on a commonly normalised copy."""
    g0 = StateSpaceModel.from_zpk([0.3], [0.5, 0.2], k, TS)
    g1 = StateSpaceModel.from_zpk([], [0.6], 3 * k, TS)
    d = design_multiloop_zpetc(g0.append(g1))
    for g, lp, ref in ((g0, d.loops[0], k), (g1, d.loops[1], 3 * k)):
        assert float((g.C @ g.B)[0, 0]) == pytest.approx(ref, rel=1e-12)  # relative degree 1
        assert lp.gain == pytest.approx(ref, rel=1e-9)


def test_multiloop_noise_gain_is_the_largest_loop_running_sum():
    """One running sum in loop 0: unit white noise summed over ``N`` samples has standard
    deviation ``sqrt(N)`` at the end (closed form); loop 1 has none (gain 1)."""
    g0 = StateSpaceModel.from_zpk([1.0], [0.5, 0.2], 1.0, TS)
    g1 = StateSpaceModel.from_zpk([], [0.5], 0.5, TS)
    d = design_multiloop_zpetc(g0.append(g1))
    assert d.noise_gain(100) == pytest.approx(10.0, rel=1e-12)
    assert [lp.noise_gain(100) for lp in d.loops] == pytest.approx([10.0, 1.0], rel=1e-12)


def test_identically_zero_plant_is_refused():
    from mimoilc.errors import MimoIlcError

    g = StateSpaceModel(np.array([[0.5]]), np.array([[1.0]]), np.array([[0.0]]),
                        np.array([[0.0]]), TS)
    with pytest.raises(MimoIlcError, match="zero"):
        design_zpetc(g)
