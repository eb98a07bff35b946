"""Verification of the two-block route's filter (E11; E3 for ``achieved_norm``): accurate
responses and the verified norms of one filter from one shared evaluation.

The filter kept by the level scan (:mod:`mimoilc.hinf.two_block`) is checked on a dense grid
with local refinement three times: the stacked norm of the solved closed loop (``gamma``), the
true E11 cost with the zero-phase ``Q`` (``achieved_norm``) and the peak gain of ``Lbar``. All
three need ``Lbar(e^jw)``, which costs more than everything else per point (a triangular solve
on the complex Schur form, :func:`accurate_response`). :func:`linf_norms` runs the grid and
refinement of :func:`mimoilc.analysis.norms.linf_norm` for the three functions in lockstep, so
``Lbar`` is evaluated once per grid and refinement round for all of them: each function's grid,
brackets and result are those :func:`~mimoilc.analysis.norms.linf_norm` computes for it alone
(``tests/hinf/test_hinf_verify.py``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import scipy.linalg

from mimoilc.analysis.norms import NormResult
from mimoilc.core.systems import StateSpaceModel
from mimoilc.errors import NonFiniteError, ShapeError

# Internals of mimoilc.hinf.design_hinf (its two routes); importable, not part of the API.
__all__: list[str] = []


class LevelScreen:
    """Single-block route: does SB10DD's controller ``X`` at level ``g`` meet it?

    ``True`` when ``sigma_max([W z^-p I - X SP1, -rho X]) <= g (1 + rtol)`` on the grid
    ``w`` (the caller's: 257 uniform points). On badly scaled plants (a belt drive whose
    ``|SP|`` spans 1e11) SB10DD returns "admissible" controllers far above the level, even
    below the closed-form bound ``|a|^-p`` (tests/hinf/test_hinf_belt.py); its controller in
    its own coordinates is accurate to ~1e-5 relative, the central one stays below its level:
    ``rtol = 1e-3`` separates them.
    """

    def __init__(self, sp1: StateSpaceModel, wf: np.ndarray, w: np.ndarray, p_eff: int,
                 rho: float, rtol: float = 1e-3):
        q = sp1.shape[1]
        self.w, self.rho, self.rtol, self.Ts = w, rho, rtol, sp1.Ts
        self.zp = (wf * np.exp(-1j * w * p_eff))[:, None, None] * np.eye(q)
        self.sp = sp1.freqresp(w)

    def __call__(self, res, g: float) -> bool:
        if not isinstance(res, tuple):
            return False
        with np.errstate(all="ignore"):
            x = StateSpaceModel(*res, self.Ts).freqresp(self.w)
            E = self.zp - x @ self.sp
            if self.rho:
                E = np.concatenate([E, -self.rho * x], axis=2)
            s = float(np.max(np.linalg.svd(E, compute_uv=False)[:, 0]))
        return bool(np.isfinite(s) and s <= g * (1.0 + self.rtol))


def schur_data(m: StateSpaceModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Complex Schur form ``A = Z T Z^H`` of a real model as ``(T, Z^H B, C Z)``.

    LAPACK's real Schur form (``dgees``, standardised: every 2x2 diagonal block
    ``[[a, b], [c, a]]`` with ``b c < 0`` holds a conjugate pair ``a +- j sqrt(-b c)``) is made
    triangular by one unitary rotation per 2x2 block, applied to all blocks at once
    (``G`` block diagonal, so ``G^H T G`` stays upper triangular): the form
    :func:`mimoilc.core.simulate.schur_form` returns (``zgees`` on the complexified matrix),
    at a third of its cost for tens of states, up to rounding (tested against it and against
    dense solves).

    Parameters
    ----------
    m : StateSpaceModel
        ``n >= 1`` states.

    Returns
    -------
    T : ndarray of complex, shape (n, n)
        Upper triangular, the poles on its diagonal.
    Zb : ndarray of complex, shape (n, q)
    CZ : ndarray of complex, shape (p, n)

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> m = StateSpaceModel([[0.5, -0.4], [0.4, 0.5]], [[1.0], [0.0]], [[1.0, 0.0]], [[0.0]], 1.0)
    >>> T, Zb, CZ = schur_data(m)
    >>> bool(T[1, 0] == 0), np.sort_complex(np.diag(T)).round(6).tolist()
    (True, [(0.5-0.4j), (0.5+0.4j)])
    """
    Tr, Zr = scipy.linalg.schur(m.A, output="real")
    n = Tr.shape[0]
    G = np.eye(n, dtype=complex)
    k = np.flatnonzero(np.diag(Tr, -1) != 0.0)  # 2x2 blocks at (k, k + 1)
    if k.size:
        b, c = Tr[k, k + 1], Tr[k + 1, k]
        mu = np.sqrt(-b * c)  # the pair a +- j mu; b c < 0 in the standardised form
        nv = np.hypot(b, mu)
        v1, v2 = b / nv, 1j * mu / nv  # eigenvector of a + j mu: (b, j mu) / |.|
        G[k, k], G[k + 1, k] = v1, v2
        G[k, k + 1], G[k + 1, k + 1] = -np.conj(v2), np.conj(v1)
    T = np.triu(G.conj().T @ Tr @ G)
    Z = Zr @ G
    return T, Z.conj().T @ m.B, m.C @ Z


def accurate_response(lbar: StateSpaceModel, w: np.ndarray, schur=None) -> np.ndarray:
    """``Lbar(e^jw)`` by the Schur route: what ``I - Lbar SP`` at ~1e-9 needs.

    The modal form of the scan's filters loses ~1e-8 near ``w = 0`` (where ``Lbar SP ~ I``
    cancels), the Schur route ~1e-10 (against dense solves, ``tests/hinf``). The arithmetic of
    :func:`mimoilc.core.modal_sum.evaluate_schur` (a triangular solve per point), in blocks of
    :data:`FEW_POINTS` points.

    Parameters
    ----------
    lbar : StateSpaceModel, q x p
    w : ndarray, shape (n,)
        Frequencies [rad/sample].
    schur : tuple, optional
        ``(T, Zb, CZ)`` of ``lbar`` (:func:`schur_data`); default its ``_schur`` form.

    Returns
    -------
    ndarray of complex, shape (n, q, p)
    """
    if lbar.n_states == 0:
        return np.broadcast_to(lbar.D.astype(complex), (w.size,) + lbar.shape).copy()
    z = np.exp(1j * w)
    T, Zb, CZ = lbar._schur if schur is None else schur
    if z.size <= FEW_POINTS:
        return schur_few_points(T, Zb, CZ, lbar.D, z)
    return np.concatenate([schur_few_points(T, Zb, CZ, lbar.D, z[s:s + FEW_POINTS])
                           for s in range(0, z.size, FEW_POINTS)])


#: Points per call of :func:`schur_few_points` in :func:`accurate_response`. The back
#: substitution reads the later states' rows once per state; in blocks of this many points
#: (44 states, 2 inputs: ~0.4 MB) they stay in the cache: measured 20-25 % less CPU than
#: :func:`mimoilc.core.modal_sum.evaluate_schur` in one pass on 700-1400 points at 44 states.
FEW_POINTS = 256


def schur_few_points(T, Zb, CZ, D, z):
    """``D + CZ (zI - T)^-1 Zb`` (``T`` upper triangular) by back substitution, shape
    ``(n_z, p, q)``: :func:`mimoilc.core.modal_sum.evaluate_schur`'s arithmetic with the
    reciprocals formed once (3x faster for tens of points; tested against it and dense solves)."""
    n, q = Zb.shape
    nz = z.size
    inv = 1.0 / (z[None, :] - np.diag(T)[:, None])
    inv = np.repeat(inv[:, None, :], q, axis=1).reshape(n, q * nz)
    X = np.repeat(Zb[:, :, None], nz, axis=2).reshape(n, q * nz) * inv
    for i in range(n - 2, -1, -1):
        X[i] += (T[i, i + 1:] @ X[i + 1:]) * inv[i]
    return (CZ @ X).reshape(CZ.shape[0], q, nz).transpose(2, 0, 1) + D[None]


def linf_norms(evaluate: Callable[[np.ndarray], np.ndarray], w: np.ndarray,
               specs: Sequence[tuple[int, float]], n_zoom: int = 9) -> list[NormResult]:
    """``sup_w s_k(w)`` of several functions computed together, each by grid and refinement.

    The algorithm of :func:`mimoilc.analysis.norms.linf_norm` (the grid's largest local maxima,
    then bracket zooms of ``n_zoom`` points per bracket until every bracket is narrower than
    ``xtol``), run for every function at once: each refinement round evaluates the distinct
    points of all functions still refining in one call, and each function uses only its own
    points. The results are those of ``linf_norm`` applied to each function alone.

    Parameters
    ----------
    evaluate : callable
        ``w -> s`` with ``s`` of shape ``(k, n)``: the values (largest singular values, >= 0)
        of the ``k`` functions at the ``n`` frequencies ``w`` [rad/sample].
    w : ndarray
        The grid [rad/sample] (clipped to ``[0, pi]``, sorted, duplicates dropped).
    specs : sequence of (int, float)
        ``(n_peaks, xtol)`` per function, as in ``linf_norm``.
    n_zoom : int
        Points per bracket per round (odd, >= 5).

    Returns
    -------
    list of NormResult
        One per function; ``n_evaluations`` counts the grid and that function's own points.

    Raises
    ------
    ShapeError
        Empty grid.
    NonFiniteError
        A value is NaN on the grid or during refinement (``inf`` is returned as the norm).

    Examples
    --------
    >>> import numpy as np
    >>> f = lambda w: np.stack([np.abs(np.sin(w)), np.abs(np.cos(w))])
    >>> r = linf_norms(f, np.linspace(0.0, np.pi, 50), [(2, 1e-10), (2, 1e-10)])
    >>> [round(x.norm, 12) for x in r], round(r[0].worst_w, 6)
    ([1.0, 1.0], 1.570796)
    """
    w = np.unique(np.clip(np.atleast_1d(np.asarray(w, dtype=float)), 0.0, np.pi))
    if w.size == 0:
        raise ShapeError("empty frequency grid")
    S = np.asarray(evaluate(w))
    if np.any(np.isnan(S)):
        raise NonFiniteError("frequency response is NaN on the grid")
    n_zoom = max(5, int(n_zoom) | 1)
    t = np.linspace(0.0, 1.0, n_zoom)
    out: list = [None] * len(specs)
    state = {}  # function -> [lo, hi, best_s, best_w, n_eval, xtol]
    for k, (n_peaks, xtol) in enumerate(specs):
        s = S[k]
        if np.any(np.isinf(s)):
            i = int(np.argmax(np.isinf(s)))
            out[k] = NormResult(float("inf"), float(w[i]), w.size)
            continue
        if w.size < 3:
            i = int(np.argmax(s))
            out[k] = NormResult(float(s[i]), float(w[i]), w.size)
            continue
        left = np.r_[-np.inf, s[:-1]]
        right = np.r_[s[1:], -np.inf]
        idx = np.flatnonzero((s >= left) & (s >= right))
        idx = idx[np.argsort(s[idx])[::-1][:n_peaks]]
        state[k] = [w[np.maximum(idx - 1, 0)], w[np.minimum(idx + 1, w.size - 1)],
                    float(np.max(s)), float(w[int(np.argmax(s))]), w.size, float(xtol)]
    for _ in range(200):
        active = [k for k, st in state.items() if not np.all(st[1] - st[0] <= st[5])]
        if not active:
            break
        pts = {k: state[k][0][:, None] + (state[k][1] - state[k][0])[:, None] * t[None, :]
               for k in active}
        # brackets of several functions often coincide (a peak of E11's cost is one of the
        # stacked norm): each distinct point is evaluated once
        u, back = np.unique(np.concatenate([pts[k].ravel() for k in active]),
                            return_inverse=True)
        vals_all = np.asarray(evaluate(u))[:, back]
        start = 0
        for k in active:
            lo, hi = state[k][0], state[k][1]
            p = pts[k]
            vals = vals_all[k, start:start + p.size].reshape(p.shape)
            start += p.size
            state[k][4] += p.size
            if np.any(np.isnan(vals)):
                raise NonFiniteError("frequency response is NaN during refinement")
            j = np.argmax(vals, axis=1)
            rows = np.arange(p.shape[0])
            i = int(np.argmax(vals[rows, j]))
            if vals[i, j[i]] > state[k][2]:
                state[k][2], state[k][3] = float(vals[i, j[i]]), float(p[i, j[i]])
            step = (hi - lo) / (n_zoom - 1)
            c = p[rows, j]
            state[k][0] = np.maximum(c - step, 0.0)
            state[k][1] = np.minimum(c + step, np.pi)
    for k, st in state.items():
        out[k] = NormResult(st[2], st[3], st[4])
    return out
