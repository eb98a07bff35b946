"""The sum of scalar terms of a (block-)modal form, evaluated at many points (E3-E8 sweeps).

:mod:`mimoilc.core.evaluate` writes ``C (zI - A)^-1 B`` as ``sum_k W_k phi_k(z)`` with scalar
functions ``phi_k`` (first-order terms ``1/(z - lambda)``, products of two of them, powers
``(z - mu)^-k``) and constant coefficient rows ``W_k`` (``p q`` entries). This module compiles
that form once into a :class:`SumPlan` and evaluates it chunk by chunk, laid out so that every
elementwise operation runs over a contiguous row of points:

* ``Phi`` is ``(n_functions, chunk)``: one contiguous row per function, so ``z - lambda`` and
  its reciprocal are one vectorised complex operation over all simple modes;
* powers are recurrences (one complex product per power, no reciprocal), and on the unit
  circle ``1 / z = conj(z)``;
* terms with a real pole (or a power at a real ``mu``) and an exactly real coefficient row go
  into a real matrix product on the (re, im) pairs of their values (half the flops of a
  complex one). Coefficients that are real only in exact arithmetic are *not* rounded to
  their real part: in an ill-conditioned block-modal form the rounding errors of the terms
  cancel in the sum, and dropping a part of them costs digits;
* terms whose coefficient row is exactly zero are dropped.

The result is ``(p q, n_z)``: one contiguous row per entry, what the loop products of the
criteria (:func:`mimoilc.core.linalg.loop_sigma_max`) consume without transposing.
Diagonal forms whose eigenvector basis is not well conditioned lose ``log10(cond)`` digits in
their residues; :func:`extended_modal` recomputes the eigen-decomposition in extended precision
(python-flint's ``acb_mat.eig`` at :data:`EXTENDED_PREC` bits) so that the residues are correct
to double precision.

Tests: ``tests/core/test_modal_sum.py`` (against one dense solve per point).
"""

from __future__ import annotations

from dataclasses import dataclass

import flint
import numpy as np

__all__ = ["SumPlan", "sum_plan", "evaluate_sum", "extended_modal", "extended_split",
           "EXTENDED_PREC"]

#: Working precision [bits] of :func:`extended_modal`.
EXTENDED_PREC = 128


@dataclass
class SumPlan:
    """A compiled :class:`~mimoilc.core.evaluate.ModalForm` (see the module docstring).

    Attributes
    ----------
    lam_c : ndarray of complex, shape (k1,)
        Simple modes with complex coefficients; the first ``2 n_pairs`` are the two factors
        of the products (``lam_c[i]`` and ``lam_c[n_pairs + i]``).
    n_pairs : int
        Products ``1 / ((z - a)(z - b))`` (2x2 blocks of the block-modal form).
    powers_c, powers_r : list of (complex, int)
        ``(mu, K)``: the functions ``(z - mu)^-k``, ``k = 1..K``, with complex / real
        coefficients.
    lam_r : ndarray of float, shape (k2,)
        Simple real modes with exactly real coefficients.
    Wc : ndarray of complex, shape (p q, kc)
        Coefficients of the complex block ``[lam_c, products, powers_c]``.
    Wr : ndarray of float, shape (p q, kr)
        Coefficients of the real block ``[lam_r, powers_r]``.
    """

    lam_c: np.ndarray
    n_pairs: int
    powers_c: list
    lam_r: np.ndarray
    powers_r: list
    Wc: np.ndarray
    Wr: np.ndarray

    @property
    def n_functions(self) -> int:
        """Scalar functions evaluated per point."""
        return self.Wc.shape[1] + self.Wr.shape[1]


def _real_term(lam: complex, W: np.ndarray) -> bool:
    """A real pole with an exactly real coefficient: the real matrix product."""
    return lam.imag == 0.0 and not np.any(W.imag)


def sum_plan(form, skip_powers=frozenset()) -> SumPlan:
    """Compile a modal form (``lam, pairs, powers, W``) into a :class:`SumPlan`.

    Parameters
    ----------
    form : ModalForm
        From :func:`mimoilc.core.evaluate.modal_form`.
    skip_powers : set of int
        Indices into ``form.powers`` to leave out.

    Returns
    -------
    SumPlan
    """
    lam = np.asarray(form.lam, dtype=complex)
    W = np.asarray(form.W, dtype=complex)
    n1 = lam.size
    pairs = np.asarray(form.pairs, dtype=int).reshape(-1, 2)
    pq = W.shape[1]
    nonzero = np.any(W != 0, axis=1)
    if pairs.size and np.unique(pairs.ravel()).size != pairs.size:
        raise ValueError("a mode in two products")  # not produced by modal_form
    keep = np.flatnonzero(nonzero[n1:n1 + len(pairs)])  # products with a nonzero coefficient
    pair_rows = n1 + keep
    first, second = pairs[keep, 0], pairs[keep, 1]
    factors = set(first.tolist()) | set(second.tolist())
    others = [i for i in range(n1) if i not in factors and nonzero[i]]
    real_simple = [i for i in others if _real_term(lam[i], W[i:i + 1])]
    cplx_simple = [i for i in others if not _real_term(lam[i], W[i:i + 1])]
    order_c = list(first) + list(second) + cplx_simple
    cols_c = [W[order_c], W[pair_rows]]
    cols_r = [W[real_simple].real]
    powers_c, powers_r = [], []
    k = n1 + form.pairs.reshape(-1, 2).shape[0]
    for j, (mu, K) in enumerate(form.powers):
        M = W[k:k + K]
        k += K
        if j in skip_powers:
            continue
        used = np.flatnonzero(np.any(M != 0, axis=1))
        if not used.size:
            continue
        K = int(used[-1]) + 1  # trailing zero powers are not evaluated
        if _real_term(complex(mu), M[:K]):
            powers_r.append((complex(mu), K))
            cols_r.append(M[:K].real)
        else:
            powers_c.append((complex(mu), K))
            cols_c.append(M[:K])
    Wc = np.concatenate(cols_c, axis=0).T.copy() if cols_c else np.zeros((pq, 0), complex)
    Wr = np.concatenate(cols_r, axis=0).T.copy() if cols_r else np.zeros((pq, 0))
    return SumPlan(lam[order_c], len(first), powers_c, lam[real_simple].real, powers_r,
                   np.ascontiguousarray(Wc, dtype=complex), np.ascontiguousarray(Wr, dtype=float))


def _powers(Phi: np.ndarray, k: int, zz: np.ndarray, zc: np.ndarray | None, mu: complex,
            K: int) -> None:
    """Rows ``k .. k+K-1`` of ``Phi``: ``(z - mu)^-j``, ``j = 1..K`` (``zc = conj(z)`` on the
    unit circle, used for ``mu = 0``)."""
    row = Phi[k]
    if mu == 0 and zc is not None:
        row[:] = zc
    else:
        np.subtract(zz, mu, out=row)
        np.reciprocal(row, out=row)
    for j in range(1, K):
        np.multiply(Phi[k + j - 1], row, out=Phi[k + j])


def evaluate_sum(plan: SumPlan, d: np.ndarray, z: np.ndarray, unit: bool = False,
                 chunk: int | None = None) -> np.ndarray:
    """``d + sum_k W_k phi_k(z)`` for every point, shape ``(p q, n_z)`` (complex).

    Parameters
    ----------
    plan : SumPlan
    d : ndarray, shape (p q,)
        The constant term (``D`` flattened row by row).
    z : ndarray of complex, shape (n_z,)
    unit : bool
        True when every ``|z| = 1`` (a frequency response): ``1/z = conj(z)``.
    chunk : int, optional
        Points per chunk (default: ``Phi`` about 0.5 MB, in cache).

    Returns
    -------
    ndarray of complex, shape (p q, n_z)
    """
    z = np.ascontiguousarray(z, dtype=complex).ravel()
    pq = d.size
    kc, kr = plan.Wc.shape[1], plan.Wr.shape[1]
    nf = kc + kr
    out = np.empty((pq, z.size), dtype=complex)
    out[:] = np.asarray(d, dtype=complex).reshape(pq, 1)
    if nf == 0 or z.size == 0:
        return out
    if chunk is None:
        chunk = max(256, min(4096, 2**15 // nf))
    n1c, npair, n1r = plan.lam_c.size, plan.n_pairs, plan.lam_r.size
    Phi = np.empty((nf, min(chunk, z.size)), dtype=complex)
    tmp_c = np.empty((pq, Phi.shape[1]), dtype=complex)
    tmp_r = np.empty((pq, 2 * Phi.shape[1]))
    lam_c = plan.lam_c[:, None]
    lam_r = plan.lam_r[:, None].astype(complex)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for s in range(0, z.size, chunk):
            zz = z[s:s + chunk]
            m = zz.size
            P = Phi[:, :m] if m == Phi.shape[1] else np.empty((nf, m), dtype=complex)
            zc = np.conj(zz) if unit else None
            if n1c:
                np.subtract(zz, lam_c, out=P[:n1c])
                np.reciprocal(P[:n1c], out=P[:n1c])
            k = n1c
            if npair:
                np.multiply(P[:npair], P[npair:2 * npair], out=P[k:k + npair])
                k += npair
            for mu, K in plan.powers_c:
                _powers(P, k, zz, zc, mu, K)
                k += K
            if n1r:
                np.subtract(zz, lam_r, out=P[k:k + n1r])
                np.reciprocal(P[k:k + n1r], out=P[k:k + n1r])
                k += n1r
            for mu, K in plan.powers_r:
                _powers(P, k, zz, zc, mu, K)
                k += K
            o = out[:, s:s + m]
            if kc:
                tc = tmp_c[:, :m] if m == tmp_c.shape[1] else np.empty((pq, m), complex)
                np.matmul(plan.Wc, P[:kc], out=tc)
                o += tc
            if kr:
                # real coefficients times complex functions: one real product on the
                # (re, im) pairs of the rows
                tr = tmp_r[:, :2 * m] if m == Phi.shape[1] else np.empty((pq, 2 * m))
                np.matmul(plan.Wr, P[kc:].view(float), out=tr)
                o += tr.view(complex)
    return out


def _acb_mat(M: np.ndarray):
    M = np.asarray(M)
    return flint.acb_mat([[flint.acb(complex(x)) for x in row] for row in M])


def _to_complex(M) -> np.ndarray:
    return np.array([[complex(float(e.real.mid()), float(e.imag.mid())) for e in row]
                     for row in M.tolist()], dtype=complex)


def extended_modal(A: np.ndarray, B: np.ndarray, C: np.ndarray):
    """Poles and residues ``(lambda, W)`` from an eigen-decomposition in extended precision,
    rounded to double (``W`` row ``i`` is ``(C V)[:, i] (V^-1 B)[i, :]`` flattened); ``None``
    if it fails. For a real system the poles and residues are made exactly conjugate-symmetric
    (real residues for real poles), as in the exact decomposition.

    ``C V (zI - Lambda)^-1 V^-1 B`` is exact for the computed basis ``V`` up to the
    residual ``V^-1 A V - Lambda`` (about ``2^-EXTENDED_PREC cond(V)``), so the rounded
    residues are accurate to double precision for bases far worse conditioned than the double
    computation tolerates. Cost: about ``(n / 16)^3 * 0.1`` s.

    Parameters
    ----------
    A, B, C : ndarray, shapes (n, n), (n, q), (p, n)

    Returns
    -------
    (lam, W) or None
        ndarray of complex, shapes (n,), (n, p q).

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[0.5, 1e3], [0.0, 0.5 + 1e-6]])   # eigenvector basis condition ~1e18
    >>> lam, W = extended_modal(A, np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]))
    >>> i = int(np.argmin(lam.real))   # the pole at 0.5: residue 1e3 / (0.5 - (0.5 + 1e-6))
    >>> exact = 1e3 / (0.5 - (0.5 + 1e-6))
    >>> bool(abs(W[i, 0] - exact) <= 1e-12 * abs(exact))
    True
    """
    old = flint.ctx.prec
    flint.ctx.prec = EXTENDED_PREC
    try:
        E, R = _acb_mat(A).eig(right=True, algorithm="approx")
        CV = _acb_mat(C) * R
        VB = R.solve(_acb_mat(B))
        lam = np.array([complex(float(e.real.mid()), float(e.imag.mid())) for e in E])
        CV, VB = _to_complex(CV), _to_complex(VB)
    except (ValueError, ZeroDivisionError, ArithmeticError):
        return None
    finally:
        flint.ctx.prec = old
    if not (np.all(np.isfinite(lam)) and np.all(np.isfinite(CV)) and np.all(np.isfinite(VB))):
        return None
    W = (CV.T[:, :, None] * VB[:, None, :]).reshape(lam.size, -1)
    if not any(np.iscomplexobj(M) for M in (A, B, C)):
        return _conjugate_symmetric(lam, W)
    return lam, W


def _conjugate_symmetric(lam: np.ndarray, W: np.ndarray):
    """For a real system: real poles get real residues and complex poles exact conjugate
    partners (poles and residues), as the exact decomposition has them (the extended-precision
    values differ from that by rounding only); ``None`` if the poles do not pair up."""
    lam, W = lam.copy(), W.copy()
    scale = np.maximum(1.0, np.abs(lam))
    real = np.abs(lam.imag) <= 1e-13 * scale
    lam[real] = lam[real].real
    W[real] = W[real].real
    upper = np.flatnonzero(~real & (lam.imag > 0))
    lower = list(np.flatnonzero(~real & (lam.imag < 0)))
    if len(upper) != len(lower):
        return None
    for i in upper:
        d = np.abs(lam[lower] - np.conj(lam[i]))
        k = int(np.argmin(d))
        if d[k] > 1e-12 * scale[i]:
            return None
        j = lower.pop(k)
        lam[j], W[j] = np.conj(lam[i]), np.conj(W[i])
    return lam, W


def extended_split(A: np.ndarray, B: np.ndarray, C: np.ndarray, radius: float,
                   max_terms: int):
    """The eigenvalues outside ``radius`` as simple modes and those inside as one series in
    ``1/z``, all coefficients computed in extended precision and rounded; ``None`` if it fails.

    With the spectral projector ``P`` onto the invariant subspace of the eigenvalues inside
    ``radius`` (``P = V_f (V^-1)_f``, from the extended-precision eigenvectors),
    ``C (zI - A)^-1 B = sum_slow W_i / (z - lambda_i) + sum_k C A^k P B z^-(k+1)``; the series
    converges on the unit circle like ``radius^k`` (after the transient of a non-normal
    cluster) and is cut once the terms stay below ``1e-17`` of their sum.

    Parameters
    ----------
    A, B, C : ndarray, shapes (n, n), (n, q), (p, n)
    radius : float
        Eigenvalues with ``|lambda| <= radius`` form the series.
    max_terms : int
        At most this many series terms (``None`` if more are needed).

    Returns
    -------
    (lam, W, M) or None
        Slow poles ``(k,)``, their residues ``(k, p q)`` and the series coefficients
        ``(K, p q)`` (real for a real system).
    """
    old = flint.ctx.prec
    flint.ctx.prec = EXTENDED_PREC
    try:
        Am, Bm, Cm = _acb_mat(A), _acb_mat(B), _acb_mat(C)
        E, R = Am.eig(right=True, algorithm="approx")
        lam = np.array([complex(float(e.real.mid()), float(e.imag.mid())) for e in E])
        fast = np.abs(lam) <= radius
        if fast.sum() < 2:
            return None
        n = lam.size
        RB = R.solve(Bm)
        CR = _to_complex(Cm * R)
        RBc = _to_complex(RB)
        # P B = R_f (R^-1 B)_f: zero the slow rows of R^-1 B
        mask = flint.acb_mat([[1 if (i == j and fast[i]) else 0 for j in range(n)]
                              for i in range(n)])
        X = R * (mask * RB)
        Ms, total, small = [], 0.0, 0
        cnorm = float(np.abs(C).sum(axis=1).max())
        while len(Ms) < max_terms:
            M = _to_complex(Cm * X).ravel()
            Ms.append(M)
            total += float(np.abs(M).max())
            xn = float(np.abs(_to_complex(X)).max()) * X.nrows()
            small = small + 1 if cnorm * xn <= 1e-17 * max(total, 1e-300) else 0
            if small >= 3:
                break
            X = Am * X
        else:
            return None
    except (ValueError, ZeroDivisionError, ArithmeticError):
        return None
    finally:
        flint.ctx.prec = old
    Ms = Ms[:len(Ms) - small] if small and len(Ms) > small else Ms
    slow = ~fast
    W = (CR[:, slow].T[:, :, None] * RBc[slow][:, None, :]).reshape(int(slow.sum()), -1)
    M = np.array(Ms)
    real = not any(np.iscomplexobj(x) for x in (A, B, C))
    if real:
        sym = _conjugate_symmetric(lam[slow], W)
        if sym is None:
            return None
        lam_s, W = sym
        M = M.real.astype(complex)
    else:
        lam_s = lam[slow]
    if not (np.all(np.isfinite(W)) and np.all(np.isfinite(M))):
        return None
    return lam_s, W, M
