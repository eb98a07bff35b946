"""Extended-precision modal decompositions (python-flint ball arithmetic), rounded to double.

A diagonal form whose eigenvector basis is not well conditioned loses ``log10(cond)`` digits in
its residues when the decomposition is computed in double precision; computed at
:data:`EXTENDED_PREC` bits and rounded, the residues are correct to double precision (what is
left is the cancellation of the terms in the double-precision sum). :mod:`mimoilc.core.evaluate`
uses :func:`extended_modal` for small diagonal forms and :func:`extended_split` for small
block-modal forms with one series cluster near 0, each kept only if it agrees with the double
form. Tests: ``tests/core/test_modal_sum.py`` (against ball-arithmetic solves per frequency).
"""

from __future__ import annotations

import numpy as np

__all__ = ["EXTENDED_PREC", "extended_modal", "extended_split"]

#: Working precision [bits] of the decompositions.
EXTENDED_PREC = 128


def _acb_mat(M: np.ndarray):
    import flint  # python-flint: a slow import, only for ill-conditioned forms
    M = np.asarray(M)
    return flint.acb_mat([[flint.acb(complex(x)) for x in row] for row in M])


def _to_complex(M) -> np.ndarray:
    return np.array([[complex(float(e.real.mid()), float(e.imag.mid())) for e in row]
                     for row in M.tolist()], dtype=complex)


def extended_modal(A: np.ndarray, B: np.ndarray, C: np.ndarray):
    """Poles and residues from an eigen-decomposition in extended precision, rounded to double.

    ``W`` row ``i`` is ``(C V)[:, i] (V^-1 B)[i, :]`` flattened; ``None`` if the decomposition
    fails. For a real system the poles and residues are made exactly conjugate-symmetric (real
    residues for real poles), as in the exact decomposition.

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
    import flint  # python-flint: a slow import, only for ill-conditioned forms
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
    with np.errstate(invalid="ignore", over="ignore"):
        W = (CV.T[:, :, None] * VB[:, None, :]).reshape(lam.size, -1)
    if not np.all(np.isfinite(W)):
        return None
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
    """Slow modes and one series in ``1/z`` for the eigenvalues near 0, in extended precision.

    The eigenvalues outside ``radius`` become simple modes, those inside one series; all
    coefficients are computed in extended precision and rounded; ``None`` if it fails.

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

    Examples
    --------
    A pole at 0.9 and a coupled pair at +-0.01: ``1/(z - 0.9)`` plus ``z^-1 + 0.99 z^-2 + ...``.

    >>> import numpy as np
    >>> A = np.array([[0.9, 0, 0], [0, 0.01, 1.0], [0, 0, -0.01]])
    >>> B, C = np.array([[1.0], [0.0], [1.0]]), np.array([[1.0, 1.0, 1.0]])
    >>> lam, W, M = extended_split(A, B, C, 0.02, max_terms=40)
    >>> lam.real.round(12).tolist(), W.real.round(12).tolist(), M[:2].real.round(12).tolist()
    ([0.9], [[1.0]], [[1.0], [0.99]])
    """
    import flint  # python-flint: a slow import, only for ill-conditioned forms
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
    with np.errstate(invalid="ignore", over="ignore"):  # non-finite: refused below
        W = (CR[:, slow].T[:, :, None] * RBc[slow][:, None, :]).reshape(
            int(slow.sum()), C.shape[0] * B.shape[1])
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
