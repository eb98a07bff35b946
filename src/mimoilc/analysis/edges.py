"""The exact finite-rank edge correction of the finite-trial map, for both pass orders of ``Q``.

The trial map ``M = Q_N (I - L_N SP_N)`` (E2) of :class:`~mimoilc.analysis.trialmap.TrialMap`
differs from ``T0 = P X P``, the compression to ``[0, N)`` of the Laurent operator with symbol
``X = Q (I - L SP)``, by a correction of exact finite rank, ``M - T0 = -R F``. Both orders of
the zero-phase passes have the same ``T0``: ``Q = q_c~ q_c`` is diagonal, so the Laurent
operators of ``q_c`` and of its adjoint commute. What differs is where the edges enter.

Notation: ``T`` is the lower-triangular Toeplitz matrix of ``q_c`` (``q_c`` from zero state,
Markov parameters ``h``; diagonal, so ``T^T`` is ``T`` on the time-reversed signal), ``v`` the
signal ``(I - L SP) x`` on the whole time axis, which is the zero-padded ``(I - L_N SP_N) x``
inside the trial plus

* a prefix ``v[-p + k] = -g[k]`` (``k < p``, ``g = G_N x``, ``G = Lbar SP``): the preview reads
  samples before the trial;
* a suffix correction ``v[N - p + j] -= C_G A_G^j s_G`` (``j < p``) and a tail
  ``v[k] = -C_G A_G^(k - N + p) s_G`` (``k >= N``): the preview reads ``G``'s free response
  from its state ``s_G`` at the end of the trial.

**Forward-backward** (``Q_N = T^T T``): the causal pass starts before the trial (the prefix) and
runs past its end, then the anti-causal pass comes back from infinity. Edge quantities: the
prefix (``p q``), ``s_G`` (``n_G``) and the causal pass's state at ``N`` (``n_q``).

**Backward-forward** (``Q_N = T T^T``): ``T0 x = T w_[0,N) + O_q sigma_0`` where
``w = T*^T v`` is the anti-causal pass over the whole axis, ``O_q[k] = C_q A_q^k`` and
``sigma_0 = sum_{m >= 0} A_q^m B_q w[-1 - m]`` the causal pass's state at 0. Inside the trial,
``w = T^T (v_0 + v_suf) + O^r xi`` with ``O^r[k] = C_q A_q^(N-1-k)`` and ``xi =
sum_{j >= N} A_q^(j - N) B_q v[j] = -Z_1 A_G^p s_G`` (``Z_1 = A_q Z_1 A_G + B_q C_G``, a Stein
equation). Before the trial, ``w[k] = sum_{k <= j < 0} h[j - k] v[j] + C_q A_q^(-k-1) eta`` with
``eta = sum_{j >= 0} A_q^j B_q v[j]``, so that

``sigma_0 = W eta + sum_{i=1..p} A_q^(i-1) (B_q D_q + A_q W B_q) v[-i]``,
``W = A_q W A_q + B_q C_q``

(``h`` is symmetric, so the adjoint pass has the same realisation). Everything that depends on
``s_G`` is folded into one block of columns: the correction is ``R_G s_G + O_q e`` with the
``n_q`` functionals ``e = W sum_{j < N} A_q^j B_q ((I - L_N SP_N) x)[j] - sum_i K_i g[p - i]``:
rank at most ``n_G + n_q`` (the preview's prefix enters only through ``sigma_0``).

The factors cost ``O(N (n_G + n_q)^2)`` (Schur recursions and FFT products of
:mod:`mimoilc.analysis._toeplitz`), never an ``N x N`` matrix.
"""

from __future__ import annotations

import numpy as np

from mimoilc.analysis._toeplitz import (
    _gramian_columns,
    _qc_realisation,
    _small_run,
    _stein,
)

__all__ = ["edge_factors"]


def edge_factors(tm) -> tuple[np.ndarray, np.ndarray]:
    """Factors ``(R, F^T)`` with ``M - P X P = -R F`` for a trial map of either pass order.

    Parameters
    ----------
    tm : TrialMap
        The map (:class:`~mimoilc.analysis.trialmap.TrialMap`).

    Returns
    -------
    R : ndarray, shape (N q, r)
    Ft : ndarray, shape (N q, r)
        ``F`` transposed. ``r <= p q + n_G + n_q`` for the forward-backward order (or
        ``Q = I``), ``r <= n_G + n_q`` for backward-forward (``n_G``, ``n_q``: states of
        ``Lbar SP`` and of ``q_c``).

    Examples
    --------
    The correction of a backward-forward map has rank ``n_G + n_q`` (here 2 + 2):

    >>> from mimoilc import PreviewFilter, StateSpaceModel, ZeroPhaseFilter
    >>> from mimoilc.analysis.trialmap import TrialMap
    >>> sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0)
    >>> L = PreviewFilter(StateSpaceModel.from_zpk([0.5], [0.2], 2.0, 1.0), 1)
    >>> Q = ZeroPhaseFilter.butterworth(2, 1.0, 1, 1.0, passes="backward-forward")
    >>> R, Ft = edge_factors(TrialMap(sp, L, Q, 50))
    >>> R.shape, Ft.shape
    ((50, 4), (50, 4))
    """
    if tm.Q is not None and tm.Q.passes == "backward-forward":
        return _backward_forward(tm)
    return _forward_backward(tm)


def _markov_head(AG, BG, CG, DG, p):
    """``h[0..p)`` of ``G``: ``(p, q, q)``."""
    h = np.empty((p, CG.shape[0], BG.shape[1]))
    if p:
        h[0] = DG
        CAj = CG.copy()
        for k in range(1, p):
            h[k] = CAj @ BG
            CAj = CAj @ AG
    return h


def _forward_backward(tm):
    """``Q_N = T^T T``: edge quantities ``g[0:p)``, ``s_G(N)`` and ``s_q(N)``."""
    N, q, p = tm.N, tm.q, tm.L.preview
    AG, BG, CG, DG = tm._g()
    qs = _qc_realisation(tm.Q, q)
    Aq, Bq, Cq, Dq = qs
    nG, nq = AG.shape[0], Aq.shape[0]
    r = p * q + nG + nq
    # --- R: response of P X P - M to unit edge quantities (g[0:p), s_G(N), s_q(N))
    Ud = np.zeros((N + p, q, r))
    for i in range(p * q):  # prefix: v[-p + k] = -g[k] for k < p
        Ud[i // q, i % q, i] = -1.0
    CAj = CG.copy()
    for j in range(p):  # suffix: v[N-p+j] = -C_G A_G^j s_G (no zero padding in P X P)
        Ud[N + j, :, p * q: p * q + nG] = -CAj
        CAj = CAj @ AG
    Wd, sd = _small_run(qs, Ud)
    sigma = np.zeros((nq + nG, r))
    sigma[:nq] = sd
    sigma[:nq, p * q + nG:] += np.eye(nq)
    sigma[nq:, p * q: p * q + nG] = np.linalg.matrix_power(AG, p)
    # tail for k >= N: v = -C_G A_G^(k-N) sigma_G into q_c with state sigma_q; the backward
    # pass's state at N is Z sigma with Z = A_q Z A_t + B_q C_t (a Stein equation)
    At = np.block([[Aq, -Bq @ CG], [np.zeros((nG, nq)), AG]])
    Ct = np.hstack([Cq, -Dq @ CG])
    xi = _stein(Aq, At, Bq @ Ct) @ sigma if nq else np.zeros((0, r))
    Y, _ = _small_run(qs, Wd[p:][::-1], xi)
    R = Y[::-1].reshape(N * q, r)
    # --- F: the edge quantities as functionals of x
    Ft = np.zeros((N, q, r))
    h = _markov_head(AG, BG, CG, DG, p)
    for i in range(p):  # g[i] = sum_{j <= i} h[i - j] x[j]
        for j in range(i + 1):
            Ft[j, :, i * q:(i + 1) * q] = h[i - j].T
    Ft[:, :, p * q: p * q + nG] = _gramian_columns(AG, BG, N)
    if nq:
        Fq = _gramian_columns(Aq, Bq, N)  # x -> state of q_c at N, for the input v_M
        Ft[:, :, p * q + nG:] = tm._a_adjoint(Fq)
    return R, Ft.reshape(N * q, r)


def _backward_forward(tm):
    """``Q_N = T T^T``: edge quantities ``s_G(N)`` and ``e`` (see the module)."""
    N, q, p = tm.N, tm.q, tm.L.preview
    AG, BG, CG, DG = tm._g()
    qs = _qc_realisation(tm.Q, q)
    Aq, Bq, Cq, Dq = qs
    nG, nq = AG.shape[0], Aq.shape[0]
    r = nG + nq
    W = _stein(Aq, Aq, Bq @ Cq)  # sum_m A^m B C A^m
    # --- R, first block: the response to s_G through v_suf, xi and sigma_0
    Vs = np.zeros((N, q, nG))
    CAj = CG.copy()
    for j in range(p):  # suffix correction v[N-p+j] = -C_G A_G^j s_G
        Vs[N - p + j] = -CAj
        CAj = CAj @ AG
    AGp = np.linalg.matrix_power(AG, p)
    xi = -_stein(Aq, AG, Bq @ CG) @ AGp  # anti-causal state entering at N, (nq, nG)
    # sum_{j<N} A^j B v_suf[j] + A^N xi: eta's part that depends on s_G
    eta = np.zeros((nq, nG))
    Aqj = np.linalg.matrix_power(Aq, N - p)
    for j in range(p):
        eta += Aqj @ Bq @ Vs[N - p + j]
        Aqj = Aqj @ Aq
    eta += Aqj @ xi  # Aqj = A_q^N here
    S = W @ eta  # sigma_0's part that depends on s_G
    w_in, _ = _small_run(qs, Vs[::-1], xi)  # T^T v_suf + O^r xi, time-reversed
    RG, _ = _small_run(qs, w_in[::-1], S)  # T (...) + O_q S
    Oq, _ = _small_run(qs, np.zeros((N, q, nq)), np.eye(nq))  # O_q = C_q A_q^k
    R = np.concatenate([RG, Oq], axis=2).reshape(N * q, r)  # P X P - M = R F
    # --- F: s_G(N) and e as functionals of x
    Ft = np.zeros((N, q, r))
    Ft[:, :, :nG] = _gramian_columns(AG, BG, N)
    Phi = _gramian_columns(Aq, Bq, N)[::-1]  # Phi[k, j, i] = (A_q^k B_q)[i, j]
    Ft[:, :, nG:] = tm._a_adjoint(Phi @ W.T)
    h = _markov_head(AG, BG, CG, DG, p)
    K0 = Bq @ Dq + Aq @ W @ Bq
    Ai = np.eye(nq)
    for i in range(1, p + 1):  # - K_i g[p - i], K_i = A^(i-1) (B D + A W B)
        Ki = Ai @ K0
        for j in range(p - i + 1):  # g[p-i] = sum_{j <= p-i} h[p-i-j] x[j]
            Ft[j, :, nG:] -= (Ki @ h[p - i - j]).T
        Ai = Ai @ Aq
    return R, Ft.reshape(N * q, r)
