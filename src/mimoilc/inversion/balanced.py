"""Balanced realisation of ``Lbar = P(z) / (z^n0 s(z))`` in extended precision (E10 ZPETC, ZMETC).

The Smith-form filters are assembled exactly as ``L = P(z) / (z^K s(z))`` (``P`` a polynomial
matrix with rational coefficients, ``s`` the stable part of the last invariant factor;
:mod:`mimoilc.inversion.assemble`), so ``Lbar = z^-preview L = P(z) / (z^n0 s(z))`` with
``n0 = K + preview``. A shift register on ``P`` in series with sections of ``1/s`` per output
has ``(n0 + deg s) p + q deg s`` states, is not minimal (``P`` has rank one at the roots of
``s`` that only the last invariant factor carries) and has entries as large as the coefficients
of ``P`` (``1e7`` on the printer); reducing it afterwards in double precision moved its response
by about ``1e-6``. Here nothing is rounded before the realisation is balanced:

1. exact split in rational arithmetic (:func:`exact_split`):
   ``Lbar = F_0 + sum_{k=1}^{n0} F_k z^-k + R(z) / s(z)``, ``deg R < deg s``;
2. a modal realisation of it in ball arithmetic at ``prec`` bits: a shift register for the
   ``F_k`` and, per root ``lam`` of ``s`` (isolated at that precision), ``p`` states with the
   residue ``R(lam) / s'(lam)``; its Gramians in closed form (``1 / (1 - lam_k conj(lam_l))`` and
   finite sums), then real coordinates for conjugate pairs. Close roots give huge residues that
   cancel (the printer has two roots ``2.4e-8`` apart with residues ``2.8e10``); at ``prec`` bits
   the cancellation costs nothing. With a repeated root the exact companion form is used instead,
   its Gramians by doubling;
3. square-root balancing: ``Wc = Lc Lc^T``, ``Wo = Lo Lo^T`` (Cholesky at ``prec`` bits), the SVD
   ``Lo^T Lc = U S V^T`` in double precision (it resolves Hankel singular values down to about
   ``eps`` times the largest), the projection ``T = Lc V_r S_r^-1/2``,
   ``T^-1 = S_r^1/2 V_r^T Lc^-1`` applied at ``prec`` bits; only the
   reduced, balanced matrices are rounded to double. The truncated states' Hankel singular
   values bound the change: ``||Lbar - Lbar_r||_inf <= 2 sum_{i>r} HSV_i``.

:func:`exact_response` evaluates ``P / (z^n0 s)`` in ball arithmetic for the check made by
:func:`mimoilc.inversion.realise.realise_filter`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from mimoilc.core.systems import StateSpaceModel
from mimoilc.inversion.polymatrix import ExactPolyMatrix, poly_to_float

if TYPE_CHECKING:  # annotations only: python-flint is imported where it is used
    from flint import arb_mat

__all__ = ["exact_split", "realise_balanced", "exact_response", "check_grid"]


def _series_inverse(s, n: int) -> list:
    """The first ``n`` coefficients of ``1 / s(z)`` as a power series (``s(0) != 0``), exact."""
    from flint import fmpq  # python-flint: a slow import, on the exact route only
    c = s.coeffs() + [fmpq(0)] * n
    inv = [fmpq(1) / c[0]]
    for k in range(1, n):
        acc = fmpq(0)
        for j in range(1, k + 1):
            acc += c[j] * inv[k - j]
        inv.append(-acc / c[0])
    return inv


def exact_split(P: ExactPolyMatrix, s, n0: int):
    """``P / (z^n0 s) = F_0 + sum_{k=1}^{n0} F_k z^-k + R / s``, exactly.

    Parameters
    ----------
    P : ExactPolyMatrix
        Numerator, shape ``(q, p)``, ``deg P <= n0 + deg s``.
    s : fmpq_poly
        Denominator with ``s(0) != 0`` and ``deg s >= 0``.
    n0 : int
        Power of ``z`` in the denominator (``>= 0``).

    Returns
    -------
    F : list of list of list of fmpq
        ``F[k][i][j]``, ``k = 0 .. n0`` (``F[0]`` the direct feedthrough).
    R : list of list of fmpq_poly
        ``R[i][j]``, each of degree ``< deg s``.

    Examples
    --------
    ``z^2 / (z (2 z - 1)) = 1/2 + (1/4) / (z - 1/2)``:

    >>> from flint import fmpq_poly
    >>> F, R = exact_split(ExactPolyMatrix.from_rows([[fmpq_poly([0, 0, 1])]]),
    ...                    fmpq_poly([-1, 2]), 1)
    >>> F[0][0][0], F[1][0][0], R[0][0]
    (1/2, 0, 1/2)
    """
    from flint import fmpq, fmpq_poly  # python-flint: a slow import, on the exact route only
    q, p = P.shape
    inv = _series_inverse(s, n0)
    sinv = fmpq_poly(inv)
    ds = s.degree()
    lc = s.leading_coefficient()
    F = [[[fmpq(0)] * p for _ in range(q)] for _ in range(n0 + 1)]
    R = [[fmpq_poly([])] * p for _ in range(q)]
    for i in range(q):
        for j in range(p):
            Pij = P[i, j]
            low = fmpq_poly((Pij * sinv).coeffs()[:n0]) if n0 else fmpq_poly([])
            rest = Pij - low * s
            cs = rest.coeffs()
            if any(c != 0 for c in cs[:n0]):  # cannot happen: exact arithmetic
                raise ArithmeticError("the series split left a remainder below z^n0")
            r1 = rest.right_shift(n0) if n0 else rest
            f0 = r1.coeffs()[ds] / lc if r1.degree() >= ds and ds >= 0 and r1.degree() >= 0 else fmpq(0)
            if r1.degree() > ds:
                raise ValueError("deg P > n0 + deg s: Lbar is not proper")
            R[i][j] = r1 - s * f0
            F[0][i][j] = f0
            lc_ = low.coeffs() + [fmpq(0)] * (n0 - len(low.coeffs()))
            for k in range(1, n0 + 1):
                F[k][i][j] = lc_[n0 - k]
    return F, R


def _fmpq_float(x) -> float:
    return int(x.p) / int(x.q)


def _modal(F, R, s, n0: int, q: int, p: int):
    """``sum F_k z^-k + R / s`` in real modal form with its Gramians, in ball arithmetic at the
    working precision (radii dropped); ``None`` if ``s`` has a repeated root.

    States: the shift register ``f_i = u(t - i)`` (``i = 1 .. n0``) and, per root ``lam`` of
    ``s``, ``xi+ = lam xi + u`` with output ``Res xi``, ``Res = R(lam) / s'(lam)`` (``p`` states
    per root). The shift register is empty after ``n0`` steps, so both Gramians are finite sums
    of ``n0 + 1`` terms plus a tail on the modal states alone, in closed form:
    ``Wc = sum_{t<=n0} A^t B B^H A^tH + Lam^(n0+1) Kc Lam^(n0+1)H`` with
    ``Kc_kl = I / (1 - lam_k conj(lam_l))``, and ``Wo`` likewise with ``Ko_kl = Res_k^H Res_l /
    (1 - conj(lam_k) lam_l)``. A conjugate pair ``(xi, conj(xi))`` then becomes the real pair
    ``(Re xi, Im xi)``.
    """
    from flint import acb, acb_mat, acb_poly  # python-flint: a slow import, on the exact route only
    roots = s.complex_roots() if s.degree() > 0 else []
    if any(m > 1 for _, m in roots):
        return None
    lam = [r for r, _ in roots]
    ds = len(lam)
    nf, n = n0 * p, (n0 + ds) * p
    zero, one = acb(0), acb(1)
    dsp = acb_poly(s.derivative())
    Rp = [[acb_poly(R[i][j]) for j in range(p)] for i in range(q)]
    C = [[zero] * n for _ in range(q)]
    for k in range(1, n0 + 1):
        for i in range(q):
            for j in range(p):
                C[i][(k - 1) * p + j] = acb(F[k][i][j])
    for k, r in enumerate(lam):
        den = dsp(r)
        for i in range(q):
            for j in range(p):
                C[i][nf + k * p + j] = Rp[i][j](r) / den
    Al = [[zero] * n for _ in range(n)]
    for k in range(p, nf):
        Al[k][k - p] = one
    for k in range(ds):
        for j in range(p):
            Al[nf + k * p + j][nf + k * p + j] = lam[k]
    A, Ca = acb_mat(Al), acb_mat(C)
    B = acb_mat([[one if (i < p or i >= nf) and i % p == j else zero for j in range(p)]
                 for i in range(n)])
    # finite parts: t = 0 .. n0
    Wc = acb_mat(n, n)
    Wo = acb_mat(n, n)
    X, Y = B, Ca
    for _ in range(n0 + 1):
        Wc += X * X.conjugate().transpose()
        Wo += Y.conjugate().transpose() * Y
        X, Y = (A * X).mid(), (Y * A).mid()
    # tails on the modal states: Lam^(n0+1) K Lam^(n0+1)H
    Cm = [[C[i][nf + c] for c in range(ds * p)] for i in range(q)]
    Gm = (acb_mat(Cm).conjugate().transpose() * acb_mat(Cm)).tolist() if ds else []
    lp = [lam[k] ** (n0 + 1) for k in range(ds)]
    Kc = [[zero] * n for _ in range(n)]
    Ko = [[zero] * n for _ in range(n)]
    for k in range(ds):
        for m in range(ds):
            fc = lp[k] * lp[m].conjugate() / (one - lam[k] * lam[m].conjugate())
            fo = lp[k].conjugate() * lp[m] / (one - lam[k].conjugate() * lam[m])
            for j in range(p):
                Kc[nf + k * p + j][nf + m * p + j] = fc
                for jj in range(p):
                    Ko[nf + k * p + j][nf + m * p + jj] = Gm[k * p + j][m * p + jj] * fo
    Wc += acb_mat(Kc)
    Wo += acb_mat(Ko)
    # complex -> real coordinates: x = S xi (pairs (lam, conj lam) -> (Re xi, Im xi))
    S = [[zero] * n for _ in range(n)]
    Si = [[zero] * n for _ in range(n)]
    for i in range(nf):
        S[i][i] = Si[i][i] = one
    real = [bool(r.imag.contains(0)) for r in lam]
    done = [False] * ds
    half, j_ = acb(0.5), acb(0, 1)
    for k in range(ds):
        if done[k]:
            continue
        ik = nf + k * p
        if real[k]:
            for j in range(p):
                S[ik + j][ik + j] = Si[ik + j][ik + j] = one
            done[k] = True
            continue
        m = min((m for m in range(ds) if not done[m] and m != k),
                key=lambda m: abs(complex(lam[m] - lam[k].conjugate())))
        im = nf + m * p
        done[k] = done[m] = True
        for j in range(p):  # (xi_k, xi_m = conj xi_k) -> (Re, Im)
            S[ik + j][ik + j], S[ik + j][im + j] = half, half
            S[im + j][ik + j], S[im + j][im + j] = -half * j_, half * j_
            Si[ik + j][ik + j], Si[ik + j][im + j] = one, j_
            Si[im + j][ik + j], Si[im + j][im + j] = one, -j_
    Sm, Sim = acb_mat(S), acb_mat(Si)
    Wcr = Sm * Wc * Sm.conjugate().transpose()
    Wor = Sim.conjugate().transpose() * Wo * Sim
    return tuple(M.real.mid() for M in (Sm * A * Sim, Sm * B, Ca * Sim, Wcr, Wor))


def _exact_realisation(F, R, s, n0: int, q: int, p: int):
    """``F_0 + sum F_k z^-k + R / s`` as exact rational ``(A, B, C, D)`` (lists of ``fmpq``):
    a shift register on the inputs (``n0 p`` states) beside a block-companion controllable form
    of ``R / s`` (``p deg s`` states). Controllable, in general not observable."""
    from flint import fmpq  # python-flint: a slow import, on the exact route only
    ds = max(s.degree(), 0)
    nf = n0 * p
    n = nf + p * ds
    Z = fmpq(0)
    A = [[Z] * n for _ in range(n)]
    B = [[Z] * p for _ in range(n)]
    C = [[Z] * n for _ in range(q)]
    for k in range(1, n0):
        for j in range(p):
            A[k * p + j][(k - 1) * p + j] = fmpq(1)
    for j in range(p if n0 else 0):
        B[j][j] = fmpq(1)
    for k in range(1, n0 + 1):
        for i in range(q):
            for j in range(p):
                C[i][(k - 1) * p + j] = F[k][i][j]
    sc = s.coeffs()
    for j in range(p if ds else 0):
        o = nf + j * ds
        for m in range(ds - 1):
            A[o + m][o + m + 1] = fmpq(1)
        for m in range(ds):
            A[o + ds - 1][o + m] = -sc[m] / sc[-1]
        B[o + ds - 1][j] = fmpq(1) / sc[-1]
        for i in range(q):
            rc = R[i][j].coeffs() + [Z] * ds
            for m in range(ds):
                C[i][o + m] = rc[m]
    D = [[F[0][i][j] for j in range(p)] for i in range(q)]
    return A, B, C, D


def _arb(rows) -> arb_mat:
    from flint import arb, arb_mat  # python-flint: a slow import, on the exact route only
    return arb_mat([[arb(x) for x in r] for r in rows])


def _to_float(M: arb_mat) -> np.ndarray:
    return np.array([[float(x.mid()) for x in r] for r in M.tolist()], dtype=float).reshape(
        M.nrows(), M.ncols())


def _gramian(A: arb_mat, Q: arb_mat, max_doublings: int = 64) -> arb_mat | None:
    """``W = sum_k A^k Q A^kT`` by doubling (``W += A_k W A_k^T``, ``A_k <- A_k^2``), in
    high-precision floating point (ball radii dropped at each step: the result is checked
    afterwards); ``None`` if ``A^(2^k)`` has not decayed below ``2^-prec``."""
    import flint  # python-flint: a slow import, on the exact route only
    W, Ak = Q, A
    floor = 2.0 ** (-flint.ctx.prec)
    for _ in range(max_doublings):
        W = (W + Ak * W * Ak.transpose()).mid()
        Ak = (Ak * Ak).mid()
        if max(abs(float(x.mid())) for x in Ak.entries()) <= floor:
            return W
    return None


def _cholesky(W: arb_mat) -> arb_mat | None:
    """Lower Cholesky factor of the symmetric positive semidefinite ``W + delta I``,
    ``delta = 2^(40 - prec) max diag(W)`` (a singular Gramian of a non-minimal realisation
    then has a factor; the shift moves the HSVs by about ``2^(20 - prec/2)`` of the largest);
    ``None`` if a pivot is not positive at the working precision."""
    import flint  # python-flint: a slow import, on the exact route only
    from flint import arb, arb_mat
    n = W.nrows()
    Wl = W.tolist()
    delta = arb(2.0) ** (40 - flint.ctx.prec) * max((Wl[i][i] for i in range(n)),
                                                  key=lambda x: float(x.mid()))
    L = [[arb(0)] * n for _ in range(n)]
    for j in range(n):
        d = (Wl[j][j] + delta - sum((L[j][k] * L[j][k] for k in range(j)), arb(0))).mid()
        if not d > 0:
            return None
        L[j][j] = d.sqrt()
        for i in range(j + 1, n):
            L[i][j] = ((Wl[i][j] - sum((L[i][k] * L[j][k] for k in range(j)), arb(0)))
                       / L[j][j]).mid()
    return arb_mat(L)


def realise_balanced(P: ExactPolyMatrix, s, n0: int, Ts: float, *,
                     hsv_tols: tuple = (1e-7,), prec: int = 192):
    """``Lbar = P / (z^n0 s)`` balanced and truncated in extended precision (module docstring).

    The exact realisation of :func:`exact_split` (rational entries) is balanced with its
    Gramians computed in ``prec``-bit floating point; the states whose Hankel singular value is
    below ``hsv_tol`` times the largest are truncated in the same precision (one model per entry
    of ``hsv_tols``), and only the
    balanced, reduced matrices are rounded to double.

    Parameters
    ----------
    P : ExactPolyMatrix
        Numerator, shape ``(q, p)``, ``deg P <= n0 + deg s``.
    s : fmpq_poly
        Denominator with all roots strictly inside the unit circle and ``s(0) != 0``.
    n0 : int
        Power of ``z`` in the denominator.
    Ts : float
        Sample time [s].
    hsv_tols : sequence of float
        Relative truncation levels of the Hankel singular values, one model each.
    prec : int
        Working precision [bits].

    Returns
    -------
    models : list of StateSpaceModel
        One per ``hsv_tols``; empty when the extended-precision Gramians fail (a Gramian not
        positive definite at ``prec`` bits, or, in the companion route, a pole too close to
        the unit circle).
    hsv : ndarray
        All Hankel singular values, descending; ``2 sum(hsv[m.n_states:])`` bounds the
        H-infinity norm of model ``m``'s truncation error.
    route : str
        ``"modal"``, ``"companion"`` (a repeated root of ``s``) or ``"static"`` (no states).

    Examples
    --------
    >>> from flint import fmpq_poly
    >>> P = ExactPolyMatrix.from_rows([[fmpq_poly([0, 0, 1])]])  # z^2 / (z (2 z - 1))
    >>> models, hsv, route = realise_balanced(P, fmpq_poly([-1, 2]), 1, 1.0)
    >>> route, models[0].n_states, round(float(models[0].freqresp([0.0])[0, 0, 0].real), 12)
    ('modal', 1, 1.0)
    """
    import flint  # python-flint: a slow import, on the exact route only
    q, p = P.shape
    F, R = exact_split(P, s, n0)
    Df = np.array([[_fmpq_float(F[0][i][j]) for j in range(p)] for i in range(q)],
                  dtype=float).reshape(q, p)
    if n0 * p + max(s.degree(), 0) * p == 0:
        return [StateSpaceModel.gain(Df, Ts)] * len(hsv_tols), np.zeros(0), "static"
    old = flint.ctx.prec
    try:
        flint.ctx.prec = prec
        mats, route = _modal(F, R, s, n0, q, p), "modal"
        if mats is None:  # a repeated root: the exact companion form, Gramians by doubling
            A, B, C, _ = _exact_realisation(F, R, s, n0, q, p)
            Aa, Ba, Ca = _arb(A), _arb(B), _arb(C)
            Wc = _gramian(Aa, Ba * Ba.transpose())
            Wo = _gramian(Aa.transpose(), Ca.transpose() * Ca)
            mats, route = (Aa, Ba, Ca, Wc, Wo), "companion"
        Aa, Ba, Ca, Wc, Wo = mats
        if Wc is None or Wo is None:
            return [], np.zeros(0), route
        Lc, Lo = _cholesky(Wc), _cholesky(Wo)
        if Lc is None or Lo is None:
            return [], np.zeros(0), route
        n = Aa.nrows()
        # square-root method: the SVD of Lo^T Lc resolves HSVs down to eps HSV_1
        _, hsv, Vt = np.linalg.svd(_to_float((Lo.transpose() * Lc).mid()))
        if not hsv[0] > 0:
            return [StateSpaceModel.gain(Df, Ts)] * len(hsv_tols), hsv, route
        U = Vt.T
        Lci = Lc.solve(_arb(np.eye(n).tolist()))
        models = []
        for tol in hsv_tols:
            r = max(1, int(np.sum(hsv > tol * hsv[0])))
            sq = np.sqrt(hsv[:r])
            Ur = _arb(U[:, :r].tolist())
            T = Lc * Ur * _arb(np.diag(1.0 / sq).tolist())
            Ti = _arb(np.diag(sq).tolist()) * Ur.transpose() * Lci
            models.append(StateSpaceModel(_to_float(Ti * Aa * T), _to_float(Ti * Ba),
                                          _to_float(Ca * T), Df, Ts))
    finally:
        flint.ctx.prec = old
    return models, hsv, route


def check_grid(s, n_uniform: int = 129) -> np.ndarray:
    """A check grid of ``[0, pi]``: uniform points plus the angles of the roots of ``s``.

    The angles are where lightly damped poles make the response peak.

    Parameters
    ----------
    s : fmpq_poly
        The denominator.
    n_uniform : int
        Number of uniformly spaced points.

    Returns
    -------
    ndarray, shape (n_freq,)
        Sorted frequencies [rad/sample].

    Examples
    --------
    >>> from flint import fmpq_poly
    >>> check_grid(fmpq_poly([1, 0, 1]) * fmpq_poly([4, 0, 1]), 3).round(4).tolist()
    [0.0, 1.5708, 3.1416]
    """
    w = np.linspace(0.0, np.pi, n_uniform)
    if s.degree() > 0:
        r = np.roots(poly_to_float(s)[::-1])
        w = np.union1d(w, np.abs(np.angle(r)))
    return w


def exact_response(P: ExactPolyMatrix, s, n0: int, w, prec: int = 128) -> np.ndarray:
    """``P(z) / (z^n0 s(z))`` at ``z = e^{jw}`` in ball arithmetic, rounded, shape ``(n_freq, q, p)``.

    Parameters
    ----------
    P : ExactPolyMatrix
        Numerator, shape ``(q, p)``.
    s : fmpq_poly
        Denominator.
    n0 : int
        Power of ``z`` in the denominator.
    w : array_like, shape (n_freq,)
        Frequencies [rad/sample].
    prec : int
        Working precision [bits].

    Returns
    -------
    ndarray of complex

    Examples
    --------
    >>> from flint import fmpq_poly
    >>> P = ExactPolyMatrix.from_rows([[fmpq_poly([0, 0, 1])]])
    >>> complex(exact_response(P, fmpq_poly([-1, 2]), 1, [0.0])[0, 0, 0])
    (1+0j)
    """
    import flint  # python-flint: a slow import, on the exact route only
    from flint import acb, acb_poly
    w = np.atleast_1d(np.asarray(w, dtype=float))
    q, p = P.shape
    old = flint.ctx.prec
    out = np.empty((w.size, q, p), dtype=complex)
    try:
        flint.ctx.prec = prec
        Pp = [[acb_poly(P[i, j]) for j in range(p)] for i in range(q)]
        sp = acb_poly(s)
        for k, wk in enumerate(w):
            z = acb(0, float(wk)).exp()
            den = sp(z) * z ** n0
            for i in range(q):
                for j in range(p):
                    out[k, i, j] = complex(Pp[i][j](z) / den)
    finally:
        flint.ctx.prec = old
    return out
