"""``StateSpaceModel.simulate`` against a naive sample-by-sample recursion at 30-60 states.

``simulate`` works in the complex Schur form in blocks of ``_SIM_BLOCK`` (16) states, with one
matrix product coupling each block to all later ones. With more than 16 states that coupling
runs; with a defective ``A`` (Jordan blocks, delay chains) the Schur form has large
off-diagonal entries and repeated diagonal ones. The reference is ``conftest.naive_simulate``,
which uses ``A`` itself (no Schur form, no filters).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import jordan_model, naive_simulate, random_stable_model

from mimoilc import StateSpaceModel
from mimoilc.core import simulate as simulate_module


def _check(m, u):
    y = m.simulate(u)
    ref = naive_simulate(m.A, m.B, m.C, m.D, u)
    scale = np.max(np.abs(ref))
    np.testing.assert_allclose(y, ref, rtol=0, atol=1e-9 * scale)


def test_block_size_is_below_the_tested_state_counts():
    # the tests below only exercise the inter-block coupling if there are several blocks
    assert simulate_module.SIM_BLOCK < 30


@pytest.mark.parametrize("n", [30, 33, 48, 60])
def test_random_mimo_matches_naive_recursion(rng, n):
    m = random_stable_model(rng, n, 2, 3, radius=0.98)
    _check(m, rng.standard_normal((400, 3)))


def test_jordan_blocks_across_block_boundaries(rng):
    # A = J itself (exactly defective, already triangular): a 20-state Jordan block straddles
    # the 16-state block boundary, then a 12-state one and two equal 6-state ones: 44 states
    m = jordan_model(rng, [(0.8, 20), (0.7, 12), (-0.5, 6), (-0.5, 6)], 2, 2,
                      rotate=False, coupling=0.3)
    assert m.n_states == 44
    _check(m, rng.standard_normal((300, 2)))


def test_rotated_jordan_blocks(rng):
    # orthogonal similarity of Jordan blocks of size 6 (eigenvalue sensitivity eps^(1/6) stays
    # small): 36 states in three Schur blocks, full coupling between them
    m = jordan_model(rng, [(0.9, 6), (0.6, 6), (0.6, 6), (-0.7, 6), (0.2, 6), (0.0, 6)], 3, 2)
    assert m.n_states == 36
    _check(m, rng.standard_normal((300, 2)))


def test_delay_chain_of_40_samples_is_an_exact_shift(rng):
    # nilpotent A (one Jordan block at 0): y[k] = u[k - 40] exactly
    d = StateSpaceModel.delay(40, 1, 1e-3)
    assert d.n_states >= 40
    u = rng.standard_normal((200, 1))
    y = d.simulate(u)
    np.testing.assert_allclose(y[40:], u[:-40], atol=1e-12)
    np.testing.assert_allclose(y[:40], 0.0, atol=1e-12)
    _check(d, u)

