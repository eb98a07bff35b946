"""``sigma_max`` of blocks that are a view with non-contiguous rows (e.g. a transposed stack).

The 3x3 closed form read the entries through a float view, which numpy refuses for a
non-contiguous array: ``mimoilc design --method hinf`` on a 3x3 loop stopped with an internal
``ValueError``. Checked against numpy's SVD for 2x2 to 4x4 blocks.
"""

from __future__ import annotations

import numpy as np
import pytest

from mimoilc.core.linalg import sigma_max


@pytest.mark.parametrize("n", [2, 3, 4])  # a 1x1 stack transposed is still contiguous
def test_transposed_stack(n):
    rng = np.random.default_rng(n)
    X = (rng.standard_normal((n, n, 40)) + 1j * rng.standard_normal((n, n, 40))).transpose(2, 0, 1)
    assert not X.flags["C_CONTIGUOUS"]
    ref = np.linalg.svd(X, compute_uv=False)[:, 0]
    np.testing.assert_allclose(sigma_max(X), ref, rtol=1e-12)


def test_strided_slice():
    rng = np.random.default_rng(7)
    X = rng.standard_normal((80, 3, 3)) + 1j * rng.standard_normal((80, 3, 3))
    np.testing.assert_allclose(sigma_max(X[::2]), np.linalg.svd(X[::2], compute_uv=False)[:, 0],
                               rtol=1e-12)
