"""Exact simulation of a discrete-time state-space model by its complex Schur form.

:meth:`mimoilc.core.systems.StateSpaceModel.simulate` delegates here. With ``A = Z T Z^H``
(``T`` upper triangular), the states ``x~ = Z^H x`` obey a triangular recursion solved state by
state from the last, each as a first-order recursion (:func:`mimoilc.core.recursions.first_order`,
a banded triangular solve in LAPACK): ``n`` calls
plus ``O(n^2 N)`` vector operations, no Python loop over samples; Jordan blocks (repeated poles,
e.g. delay chains) are handled exactly.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from mimoilc.core.evaluate import _one_blas_thread
from mimoilc.core.fftlen import next_fast_len
from mimoilc.core.recursions import first_order as _recursion

__all__ = ["SIM_BLOCK", "schur_form", "simulate_schur", "simulate_modal", "first_order",
           "impulse_response", "FFT_MIN_SAMPLES"]

#: States per block in :func:`simulate_schur` (coupling between blocks: one product).
SIM_BLOCK = 16


def schur_form(A: np.ndarray, B: np.ndarray, C: np.ndarray):
    """Complex Schur form ``A = Z T Z^H``; returns ``(T, Z^H B, C Z)``.

    Parameters
    ----------
    A, B, C : ndarray, shapes (n, n), (n, q), (p, n)
        Real state-space matrices, ``n >= 1``.

    Returns
    -------
    T : ndarray of complex, shape (n, n)
        Upper triangular, the eigenvalues of ``A`` on its diagonal.
    Zb : ndarray of complex, shape (n, q)
        ``Z^H B``.
    CZ : ndarray of complex, shape (p, n)
        ``C Z``.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[0.5, 0.1], [0.0, 0.2]])
    >>> B, C, D = np.array([[1.0], [0.5]]), np.array([[1.0, 0.0]]), np.zeros((1, 1))
    >>> T, Zb, CZ = schur_form(A, B, C)
    >>> sorted(np.diag(T).real.round(6).tolist()), bool(np.allclose(np.triu(T), T))
    ([0.2, 0.5], True)
    """
    T, Z = scipy.linalg.schur(A.astype(complex), output="complex")
    return T, Z.conj().T @ B, C @ Z


def simulate_schur(T: np.ndarray, Zb: np.ndarray, CZ: np.ndarray, D: np.ndarray,
                   u: np.ndarray) -> np.ndarray:
    """Response ``y`` (shape ``(N, p)``) to ``u`` (shape ``(N, q)``) from zero initial state.

    ``(T, Zb, CZ)`` is the output of :func:`schur_form`; ``n = T.shape[0] >= 1``.

    Parameters
    ----------
    T, Zb, CZ : ndarray of complex, shapes (n, n), (n, q), (p, n)
        From :func:`schur_form`.
    D : ndarray, shape (p, q)
        Feedthrough.
    u : ndarray, shape (N, q)
        Input samples.

    Returns
    -------
    ndarray, shape (N, p)
        The real output ``y``.

    Examples
    --------
    The impulse response ``D, C B, C A B, ...``:

    >>> import numpy as np
    >>> A = np.array([[0.5, 0.1], [0.0, 0.2]])
    >>> B, C, D = np.array([[1.0], [0.5]]), np.array([[1.0, 0.0]]), np.zeros((1, 1))
    >>> u = np.zeros((4, 1))
    >>> u[0] = 1.0
    >>> simulate_schur(*schur_form(A, B, C), D, u).ravel().round(6).tolist()
    [0.0, 1.0, 0.55, 0.285]
    """
    y = u @ D.T
    n = T.shape[0]
    V = np.einsum("nq,kq->nk", Zb, u)  # (n, N): input to each Schur state, rows contiguous
    X = np.empty_like(V)
    # states in blocks of SIM_BLOCK from the last: the coupling to all later blocks is one
    # matrix product per block; inside a block, state by state (einsum, not BLAS: a threaded
    # gemv of this size is dominated by thread wake-up)
    for hi in range(n, 0, -SIM_BLOCK):
        lo = max(0, hi - SIM_BLOCK)
        if hi < n:
            V[lo:hi] += T[lo:hi, hi:] @ X[hi:]
        for i in range(hi - 1, lo - 1, -1):
            v = V[i]
            if i < hi - 1:
                v = v + np.einsum("k,kn->n", T[i, i + 1:hi], X[i + 1:hi])
            X[i, 0] = 0.0  # x[k] = t x[k-1] + v[k-1]: the recursion, one sample late
            X[i, 1:] = _recursion(T[i, i], v)[:-1]
    y += np.einsum("pn,nk->kp", CZ, X).real
    return y


def first_order(lam: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``1 / (z - lam_i)`` applied to each row block of ``X`` from zero state.

    ``x[k] = lam x[k - 1] + u[k - 1]`` (strictly proper: one sample of delay); at ``lam = 0``
    a pure shift. One banded triangular solve per pole (:func:`mimoilc.core.recursions.first_order`),
    all its rows at once.

    Parameters
    ----------
    lam : ndarray of complex, shape (m,)
        Poles; row block ``i`` of ``X`` is filtered with ``lam[i]``.
    X : ndarray of complex, shape (m, r, N)

    Returns
    -------
    ndarray of complex, shape (m, r, N)

    Examples
    --------
    >>> import numpy as np
    >>> X = np.zeros((1, 1, 4)); X[0, 0, 0] = 1.0   # a unit impulse
    >>> first_order(np.array([0.5]), X)[0, 0].real   # one sample late, then 0.5^k
    array([0.  , 1.  , 0.5 , 0.25])
    """
    out = np.empty(X.shape, dtype=complex)
    for i, a in enumerate(lam):
        if a == 0:
            out[i, :, 0] = 0.0
            out[i, :, 1:] = X[i, :, :-1]
        else:
            out[i, :, 0] = 0.0
            out[i, :, 1:] = _recursion(a, X[i])[:, :-1]
    return out


def _conjugate_weights(form) -> np.ndarray:
    """Per column of the form: ``2`` for one of a conjugate pair of first-order terms (poles
    exactly conjugate, coefficients to ``1e-12``: ``W phi u + conj(W) conj(phi u) =
    2 Re(W phi u)`` for real ``u``), ``0`` for its partner, ``1`` otherwise."""
    weight = np.ones(form.n_columns)
    lam, W = form.lam, form.W
    referenced = set(form.pairs.ravel().tolist())
    free = [i for i in range(lam.size) if lam[i].imag > 0 and i not in referenced]
    partners = {}
    for j in range(lam.size):
        if lam[j].imag < 0 and j not in referenced:
            partners.setdefault(complex(lam[j].conjugate()), []).append(j)
    for i in free:
        for j in partners.get(complex(lam[i]), []):
            if weight[j] == 1 and (np.abs(W[j] - W[i].conj()).max()
                                   <= 1e-12 * np.abs(W[i]).max()):
                weight[i], weight[j] = 2.0, 0.0
                break
    return weight


def _term_responses(form, uc: np.ndarray, N: int) -> tuple[np.ndarray, np.ndarray]:
    """``(weight, cols)``: every scalar function of the form applied to the rows of ``uc``
    (shape ``(r, N)``), ``cols`` shaped ``(n_columns, r, N)`` (unused columns left empty)."""
    r = uc.shape[0]
    n1, n2 = form.lam.size, form.pairs.shape[0]
    cols = np.empty((form.n_columns, r, N), dtype=complex)
    weight = _conjugate_weights(form)
    keep = np.flatnonzero(weight[:n1] > 0)
    if keep.size:
        cols[keep] = first_order(form.lam[keep], np.broadcast_to(uc, (keep.size, r, N)))
    if n2:
        cols[n1:n1 + n2] = first_order(form.lam[form.pairs[:, 0]], cols[form.pairs[:, 1]])
    k = n1 + n2
    for mu, K in form.powers:
        x = uc[None]
        for j in range(K):
            x = first_order(np.array([mu]), x)
            cols[k + j] = x[0]
        k += K
    return weight, cols


#: Trials at least this long are simulated by FFT convolution with the cached impulse response
#: (stable models, cache below 64 MB); shorter ones by the recursions.
FFT_MIN_SAMPLES = 256


def _is_stable(form) -> bool:
    poles = [np.abs(form.lam)] + [np.abs([mu]) for mu, _ in form.powers] + \
        [np.abs(np.diag(Tb)) for Tb, _, _ in form.solves]
    return bool(np.concatenate(poles + [np.zeros(1)]).max() < 1.0)


def impulse_response(form, D: np.ndarray, N: int) -> np.ndarray:
    """Markov parameters ``h[0] = D``, ``h[k] = C A^(k-1) B`` from the form, shape ``(N, p, q)``.

    Parameters
    ----------
    form : mimoilc.core.evaluate.ModalForm
    D : ndarray, shape (p, q)
    N : int
        Number of samples, ``>= 1``.

    Returns
    -------
    ndarray, shape (N, p, q)

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.core.evaluate import modal_form
    >>> A, B = np.array([[0.5, 0.1], [0.0, 0.2]]), np.array([[1.0], [0.5]])
    >>> C, D = np.array([[1.0, 0.0]]), np.zeros((1, 1))
    >>> h = impulse_response(modal_form(A, B, C), D, 4)
    >>> ref = [D] + [C @ np.linalg.matrix_power(A, k - 1) @ B for k in range(1, 4)]
    >>> h.shape, bool(np.allclose(h, ref))
    ((4, 1, 1), True)
    """
    p, q = D.shape
    delta = np.zeros((1, N), dtype=complex)
    delta[0, 0] = 1.0
    weight, cols = _term_responses(form, delta, N)
    used = np.flatnonzero(weight > 0)
    W = weight[used, None] * form.W[used]  # (columns, p q)
    with _one_blas_thread():
        h = (cols[used, 0].T @ W).real.reshape(N, p, q)
    h[0] += D
    for Tb, Bb, Cb in form.solves:
        for j in range(q):
            e = np.zeros((N, q))
            e[0, j] = 1.0
            h[:, :, j] += simulate_schur(Tb, Bb, Cb, np.zeros((p, q)), e)
    return h


def _fft_simulate(form, D: np.ndarray, u: np.ndarray) -> np.ndarray:
    N = u.shape[0]
    nfft = next_fast_len(2 * N - 1)
    cache = form.__dict__.setdefault("_impulse_cache", {})
    if cache.get("key") != (N, nfft):  # one entry: the trial length of the campaign
        h = impulse_response(form, D, N)
        cache.clear()
        cache.update(key=(N, nfft), H=np.fft.rfft(h, n=nfft, axis=0))
    U = np.fft.rfft(u, n=nfft, axis=0)  # (f, q)
    Y = np.einsum("fpq,fq->fp", cache["H"], U)
    return np.fft.irfft(Y, n=nfft, axis=0)[:N]


def simulate_modal(form, D: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Response ``y`` (``(N, p)``) to ``u`` (``(N, q)``) from zero state, by the modal form.

    The form is the sum-of-terms form of :func:`mimoilc.core.evaluate.modal_form`.

    Every scalar function of the form is a cascade of first-order filters ``1 / (z - lam)``
    (``1 / (z - a)(z - b)`` = two, ``(z - mu)^-k`` = ``k``; at ``mu = 0`` each is a one-sample
    delay), applied to every input channel at once by :func:`first_order`; blocks the form
    solves per point are simulated by :func:`simulate_schur`. ``y = D u + sum_j W_j (phi_j u)``.

    For a stable model and ``N >= FFT_MIN_SAMPLES`` the same terms give the impulse response
    (:func:`impulse_response`, cached on the form for the last trial length) and ``y`` is its
    convolution with ``u`` by FFT (``O(N log N)``, rounding relative to ``|h| |u|``): repeated
    trials of one length (an ILC campaign) then cost a few FFTs each.

    Parameters
    ----------
    form : mimoilc.core.evaluate.ModalForm
    D : ndarray, shape (p, q)
    u : ndarray, shape (N, q)

    Returns
    -------
    ndarray, shape (N, p)

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.core.evaluate import modal_form
    >>> A, B = np.array([[0.5, 0.1], [0.0, 0.2]]), np.array([[1.0], [0.5]])
    >>> C, D = np.array([[1.0, 0.0]]), np.zeros((1, 1))
    >>> u = np.zeros((4, 1)); u[0] = 1.0   # impulse: y is the impulse response
    >>> y = simulate_modal(modal_form(A, B, C), D, u)
    >>> y.shape, bool(np.allclose(y[:, 0], impulse_response(modal_form(A, B, C), D, 4)[:, 0, 0]))
    ((4, 1), True)
    """
    p, q = D.shape
    N = u.shape[0]
    if N == 0:
        return u @ D.T
    nfft = 2 * N
    if (N >= FFT_MIN_SAMPLES and nfft * p * q <= 2**22 and form.n_columns * N <= 2**24
            and _is_stable(form)):
        return _fft_simulate(form, D, u)
    y = u @ D.T
    uc = np.ascontiguousarray(u.T, dtype=complex)  # (q, N)
    weight, cols = _term_responses(form, uc, N)
    used = np.flatnonzero(weight > 0)
    W = (weight[used, None] * form.W[used]).reshape(-1, p, q).transpose(1, 0, 2).reshape(p, -1)
    with _one_blas_thread():
        y += (W @ cols[used].reshape(-1, N)).real.T
    for Tb, Bb, Cb in form.solves:
        y += simulate_schur(Tb, Bb, Cb, np.zeros((p, q)), u)
    return y
