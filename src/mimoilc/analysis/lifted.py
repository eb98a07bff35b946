"""Lifted (block Toeplitz) operators of finite trials: the exact finite-N counterparts of E1-E3.

A trial of ``N`` samples of a ``c``-channel signal is stacked time-major, ``vec(u)[k*c + i] =
u[k, i]`` (the row-major flattening of an ``(N, c)`` array), so a causal system becomes the block
lower-triangular Toeplitz matrix of its Markov parameters. These matrices are the reference that
the fast trial simulation (:mod:`mimoilc.trials`) is tested against, and they answer whether a
design converges monotonically for a given ``N`` (theory pages: Finite trials): ``||Q_N (I - L_N SP_N)||_2 < 1``.
Memory grows as ``N^2``: intended for ``N`` up to a few thousand.
"""

from __future__ import annotations

import numpy as np

from mimoilc._validate import integer, require_memory
from mimoilc.core.filters import PreviewFilter, ZeroPhaseFilter
from mimoilc.core.systems import as_model

__all__ = ["toeplitz_from_markov", "lifted_model", "lifted_preview", "lifted_zero_phase",
           "lifted_operator"]


def toeplitz_from_markov(h: np.ndarray) -> np.ndarray:
    """Block lower-triangular Toeplitz matrix from Markov parameters.

    Parameters
    ----------
    h : ndarray, shape (N, p, q)
        ``h[k]`` is the response at sample ``k`` to a unit impulse at sample 0.

    Returns
    -------
    ndarray, shape (N p, N q)
        ``M[k p + i, l q + j] = h[k - l, i, j]`` for ``k >= l``, zero above the diagonal.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.analysis.lifted import toeplitz_from_markov
    >>> toeplitz_from_markov(np.array([1.0, 2.0, 3.0])[:, None, None])
    array([[1., 0., 0.],
           [2., 1., 0.],
           [3., 2., 1.]])
    """
    N, p, q = h.shape
    # the index arrays, the gathered blocks and the reshaped copy: about 3 matrices of N p x N q
    require_memory(3.0 * 8 * N * N * p * q,
                   f"the lifted (block Toeplitz) matrix of a {N}-sample trial ({N * p} x {N * q})")
    k = np.arange(N)
    diff = k[:, None] - k[None, :]  # (N, N)
    blocks = np.where((diff >= 0)[:, :, None, None], h[np.clip(diff, 0, None)], 0.0)
    return blocks.transpose(0, 2, 1, 3).reshape(N * p, N * q)


def _require_lifted(n_samples, rows: int, cols: int, what: str, copies: float = 3.0) -> int:
    """``n_samples`` as an int >= 1, refusing (before any work) a dense ``N rows x N cols``
    lifted matrix that would not fit in memory (``copies`` matrices of it at once)."""
    N = integer(n_samples, "n_samples", minimum=1)
    require_memory(copies * 8.0 * N * N * rows * cols,
                   f"{what}: the dense lifted matrix of a {N}-sample trial ({N * rows} x "
                   f"{N * cols}; use the O(N) trial map for long trials)")
    return N


def lifted_model(model, n_samples: int) -> np.ndarray:
    """Lifted matrix ``(N p, N q)`` of a causal model over ``N`` samples from zero state.

    Parameters
    ----------
    model : StateSpaceModel (or anything :func:`~mimoilc.core.systems.as_model` accepts), p x q
    n_samples : int
        Trial length ``N`` [samples].

    Returns
    -------
    ndarray, shape (N p, N q)

    Examples
    --------
    The first column is the impulse response of ``0.5 / (z - 0.5)``: ``0, 0.5, 0.25``:

    >>> from mimoilc import StateSpaceModel
    >>> from mimoilc.analysis.lifted import lifted_model
    >>> lifted_model(StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3), 3)
    array([[0.  , 0.  , 0.  ],
           [0.5 , 0.  , 0.  ],
           [0.25, 0.5 , 0.  ]])
    """
    m = as_model(model)
    n_samples = _require_lifted(n_samples, m.shape[0], m.shape[1], "lifted_model")
    return toeplitz_from_markov(m.markov(n_samples))


def lifted_preview(L: PreviewFilter, n_samples: int) -> np.ndarray:
    """Lifted matrix of ``L = z^p Lbar`` with zero padding of the last ``p`` output samples.

    Parameters
    ----------
    L : PreviewFilter, q x p
    n_samples : int
        Trial length ``N`` [samples].

    Returns
    -------
    ndarray, shape (N q, N p)

    Examples
    --------
    One sample of preview shifts the gain above the diagonal; the last output sample is zero:

    >>> from mimoilc import PreviewFilter, StateSpaceModel
    >>> from mimoilc.analysis.lifted import lifted_preview
    >>> lifted_preview(PreviewFilter(StateSpaceModel.gain(2.0, 1e-3), 1), 3)
    array([[0., 2., 0.],
           [0., 0., 2.],
           [0., 0., 0.]])
    """
    M = lifted_model(L.lbar, n_samples)
    nq = L.lbar.n_outputs
    p = L.preview
    out = np.zeros_like(M)
    if p < n_samples:
        out[: (n_samples - p) * nq] = M[p * nq:]
    return out


def lifted_zero_phase(Q: ZeroPhaseFilter, n_samples: int) -> np.ndarray:
    """Lifted ``kron(T^T T, I)`` (forward-backward) or ``kron(T T^T, I)`` (backward-forward).

    ``T`` is the lower-triangular Toeplitz matrix of the causal ``q_c``. A diagonal ``Q``
    (:class:`~mimoilc.core.filters.DiagonalZeroPhaseFilter`) gives ``sum_i kron(Q_i, E_ii)``.

    Parameters
    ----------
    Q : ZeroPhaseFilter or DiagonalZeroPhaseFilter, n x n
    n_samples : int
        Trial length ``N`` [samples].

    Returns
    -------
    ndarray, shape (N n, N n)

    Examples
    --------
    A zero-phase filter is symmetric in the lifted domain:

    >>> import numpy as np
    >>> from mimoilc import ZeroPhaseFilter
    >>> from mimoilc.analysis.lifted import lifted_zero_phase
    >>> Qn = lifted_zero_phase(ZeroPhaseFilter.butterworth(2, 0.5, 1, 1e-3), 4)
    >>> Qn.shape, bool(np.allclose(Qn, Qn.T))
    ((4, 4), True)
    """
    _require_lifted(n_samples, Q.n_channels, Q.n_channels, "lifted_zero_phase")
    if hasattr(Q, "channels"):  # diagonal Q: one SISO filter per channel
        n = Q.n_channels
        out = np.zeros((n_samples * n, n_samples * n))
        for i, qi in enumerate(Q.channels):
            E = np.zeros((n, n))
            E[i, i] = 1.0
            out += np.kron(_lifted_scalar(qi, n_samples), E)
        return out
    return np.kron(_lifted_scalar(Q, n_samples), np.eye(Q.n_channels))


def _lifted_scalar(Q: ZeroPhaseFilter, n_samples: int) -> np.ndarray:
    """``T^T T`` or ``T T^T`` (N x N) of one SISO zero-phase filter."""
    imp = np.zeros(n_samples)
    imp[0] = 1.0
    h = Q.causal_filter(imp)
    T = toeplitz_from_markov(h[:, None, None])
    return T @ T.T if Q.passes == "backward-forward" else T.T @ T


def lifted_operator(sp, L: PreviewFilter, Q: ZeroPhaseFilter | None, n_samples: int) -> np.ndarray:
    """Lifted trial-to-trial map ``Q_N (I - L_N SP_N)`` of E2, shape ``(N q, N q)``.

    Parameters
    ----------
    sp : StateSpaceModel, p x q
        Process sensitivity.
    L : PreviewFilter, q x p
    Q : ZeroPhaseFilter, q x q, or None
        ``None`` means ``Q = I``.
    n_samples : int
        Trial length ``N`` [samples].

    Returns
    -------
    ndarray, shape (N q, N q)

    Examples
    --------
    With ``Q = I`` and one sample of preview the last sample never learns (its row is
    ``e_N``):

    >>> from mimoilc import PreviewFilter, StateSpaceModel
    >>> from mimoilc.analysis.lifted import lifted_operator
    >>> sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3)
    >>> L = PreviewFilter(StateSpaceModel.gain(2.0, 1e-3), 1)
    >>> lifted_operator(sp, L, None, 3)
    array([[ 0. ,  0. ,  0. ],
           [-0.5,  0. ,  0. ],
           [ 0. ,  0. ,  1. ]])
    """
    sp = as_model(sp)
    # SP_N, L_N, the product, Q_N and the result: about 5 matrices of N q x N q
    _require_lifted(n_samples, sp.shape[1], sp.shape[1], "lifted_operator", copies=5.0)
    SPn = lifted_model(sp, n_samples)
    Ln = lifted_preview(L, n_samples)
    M = np.eye(SPn.shape[1]) - Ln @ SPn
    if Q is not None:
        M = lifted_zero_phase(Q, n_samples) @ M
    return M


