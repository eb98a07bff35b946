"""A Stein (discrete Lyapunov) certificate of ``rho(M) < b`` for the finite-trial map
``M = Q_N (I - L_N SP_N)`` (E2), for ``Q`` of either pass order (theory pages: Finite trials).

By :func:`stein_certificate`: ``rho(M) < b`` if some ``P > 0`` has ``b^2 P - M^T P M > 0``
(for an eigenpair ``M x = lambda x``: ``(b^2 - |lambda|^2) x^* P x > 0``). With ``T0 = P X P``
the compression of the symbol (``||T0|| <= s = ||X||_inf``, SLICOT AB13DD) and the exact
finite-rank edge correction ``M = T0 - R F`` of :meth:`~mimoilc.analysis.trialmap.TrialMap.edge_factors`
(the same ``T0`` for both pass orders, only ``R`` and ``F`` differ: :mod:`mimoilc.analysis.edges`),
``M^T M = T0^T T0 + L1`` with ``L1`` of rank ``<= 2 r`` known in factored form. Take
``P = I + U Y U^T`` with ``U`` orthonormal (the first and last ``K`` samples of the trial plus
the ranges of the edge factors) and ``Y`` the solution of the projected Stein equation
``b^2 Y - a Y a^T = U^T L1 U``, ``a = U^T M^T U``. Then
``b^2 P - M^T P M >= (b^2 - s^2) I + B`` with ``B`` symmetric of low rank whose range is
spanned by ``Z = qr([U, M^T U, F^T, M^T R])``, so positivity reduces, by Weyl's inequality,
to the smallest eigenvalue of the small matrix ``(b^2 - s^2) I + Z^T B Z`` and of ``I + Y``:
both computed exactly up to rounding, with a guard for it. The choice of ``Y`` is only a
guess; the check is a proof. It needs ``s < b`` (the long-trial criterion below the level);
the window ``K`` is doubled until the check succeeds or becomes as costly as the dense problem.

**Off the unit circle.** ``s < b`` fails for maps whose symbol peak exceeds the level although
the finite-trial radius is below it (Example 7 near its cut-off). The weighted map
``M_R = D M D^-1``, ``D = diag(R^-k)`` (per sample), has the same eigenvalues; its Toeplitz
part ``D T0 D^-1`` has the coefficients ``c_n R^-n``, i.e. the symbol ``X(R z)``, so its norm is
at most the peak of ``||X||`` on the circle ``|z| = R``
(:meth:`~mimoilc.analysis.trialmap.TrialMap.symbol_norm` with ``radius``; valid inside the
annulus where ``X`` is analytic, between the poles of ``Lbar SP`` and ``q_c`` and the reciprocals
of ``q_c``'s), and its edge correction is ``(D R)(F D^-1)``, still exact. The certificate
above then runs on ``M_R`` with that peak (:func:`best_radius` picks ``R``); the weight's
spread ``R^(N-1)`` multiplies the rounding of the products, so it is limited
(:data:`MAX_AMPLIFICATION`) and multiplies the guard.

Cost: ``O(N q (K q + r)^2)`` for the factorisations and ``O((K q + r)^3)`` for the small
problems, against ``O((N q)^3)`` for dense eigenvalues.

"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from mimoilc._validate import require_memory
from mimoilc.core.threads import one_blas_thread
from mimoilc.errors import ResourceError

__all__ = ["SteinCertificate", "stein_certificate", "best_radius", "WINDOWS"]

#: Windows ``K`` (samples at each end of the trial) tried in turn by :func:`stein_certificate`.
WINDOWS = (32, 64, 128)


@dataclass(frozen=True)
class SteinCertificate:
    """A proof that ``rho(M) < level``: the margins of the two positivity checks.

    Attributes
    ----------
    level : float
        The proved bound on the spectral radius.
    window : int
        Samples at each end of the trial in ``U``.
    margin : float
        Smallest eigenvalue of ``(b^2 - s^2) I + Z^T B Z`` (positive), above ``guard``.
    p_margin : float
        Smallest eigenvalue of ``I + Y`` (positive: ``P > 0``), above ``guard``.
    guard : float
        Rounding allowance both margins had to exceed.
    symbol_peak : float
        ``s``, the certified upper bound on the symbol's peak over ``|z| = radius``.
    radius : float
        The circle of the symbol peak: the certificate is for the weighted map ``D M D^-1``,
        ``D = diag(radius^-k)`` (the same eigenvalues); 1 for ``M`` itself.

    Examples
    --------
    >>> from mimoilc.analysis.stein import SteinCertificate
    >>> c = SteinCertificate(0.99, 32, 0.05, 0.5, 1e-8, 0.9)
    >>> c.margin > c.guard and c.p_margin > c.guard
    True
    """

    level: float
    window: int
    margin: float
    p_margin: float
    guard: float
    symbol_peak: float
    radius: float = 1.0


def _orth(X, rtol=1e-12):
    """Orthonormal basis of the numerical range of ``X`` (singular values above ``rtol``)."""
    u, sv, _ = np.linalg.svd(X, full_matrices=False)
    if sv.size == 0 or sv[0] == 0:
        return np.zeros((X.shape[0], 0))
    return u[:, sv > rtol * sv[0]]


def stein_certificate(tm, level: float, windows=WINDOWS, tol: float = 1e-10):
    """Prove ``rho(M) < level`` for a trial map by a Stein inequality (see the module).

    First on ``M`` itself (symbol peak on the unit circle); if that fails, on the weighted map
    ``D M D^-1`` whose symbol peak is the smallest over the admissible circles
    (:func:`best_radius`).

    Parameters
    ----------
    tm : TrialMap
        The map (``Q`` of either pass order, or ``None``).
    level : float
        The bound to prove, ``> 0``.
    windows : sequence of int
        Window lengths ``K`` to try, in order (each at most a quarter of the trial).
    tol : float
        Relative accuracy of the symbol peak (SLICOT AB13DD).

    Returns
    -------
    SteinCertificate or None
        ``None`` when no proof was found (which proves nothing either way): a symbol peak
        ``>= level`` on every admissible circle, or every window failed.

    Examples
    --------
    A map with norm above 1 whose spectral radius is below 1:

    >>> from mimoilc import PreviewFilter, StateSpaceModel, ZeroPhaseFilter
    >>> from mimoilc.analysis.trialmap import TrialMap
    >>> sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0)
    >>> L = PreviewFilter(StateSpaceModel.from_zpk([0.5], [0.0], 2.0, 1.0), 1)
    >>> tm = TrialMap(sp, L, ZeroPhaseFilter.butterworth(2, 2.5, 1, 1.0), 300)
    >>> c = stein_certificate(tm, 0.99)
    >>> c is not None and c.level == 0.99
    True
    """
    with one_blas_thread():  # thin products and small Stein equations: one thread
        s = tm.symbol_norm(tol)[0] * (1.0 + 2.0 * tol)
        if s < level:
            cert = _certify(_Weighted(tm, 1.0), level, windows, s)
            if cert is not None:
                return cert
        radius, s_r = best_radius(tm, tol)
        if radius == 1.0 or not s_r < level:
            return None
        return _certify(_Weighted(tm, radius), level, windows, s_r)


#: Largest ``max(D) / min(D)`` of the weight ``D = diag(R^-k)``: rounding in the weighted
#: products grows by this factor (the guard of the certificate grows with it).
MAX_AMPLIFICATION = 1e4


def best_radius(tm, tol: float = 1e-10, steps: int = 24) -> tuple[float, float]:
    """The circle ``|z| = R`` with the smallest symbol peak among the admissible ones.

    Admissible: inside the symbol's annulus of analyticity
    (:meth:`~mimoilc.analysis.trialmap.TrialMap.symbol_annulus`, with a relative margin of
    ``1e-3``) and with ``R^(N-1)`` within :data:`MAX_AMPLIFICATION` of 1. The peak's
    logarithm is convex in ``log R`` (Hadamard's three-circle theorem: ``log ||X(z)||`` is
    subharmonic), so a golden-section search of ``steps`` evaluations finds the smallest one.

    Parameters
    ----------
    tm : TrialMap
    tol : float
        Relative accuracy of each peak (SLICOT AB13DD).
    steps : int
        Peak evaluations of the golden-section search.

    Returns
    -------
    (float, float)
        ``R`` and the certified peak there (the value times ``1 + 2 tol``); ``(1.0, peak)``
        when no other circle is better or admissible.

    Examples
    --------
    >>> from mimoilc import PreviewFilter, StateSpaceModel, ZeroPhaseFilter
    >>> from mimoilc.analysis.trialmap import TrialMap
    >>> sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0)
    >>> L = PreviewFilter(StateSpaceModel.from_zpk([0.5], [0.0], 2.0, 1.0), 1)
    >>> tm = TrialMap(sp, L, ZeroPhaseFilter.butterworth(2, 2.5, 1, 1.0), 300)
    >>> R, peak = best_radius(tm)
    >>> bool(peak <= tm.symbol_norm()[0] * (1 + 2e-10))
    True
    """
    def peak(x):
        return tm.symbol_norm(tol, radius=float(np.exp(x)))[0] * (1.0 + 2.0 * tol)

    p1 = peak(0.0)
    r_in, r_out = tm.symbol_annulus()
    span = np.log(MAX_AMPLIFICATION) / max(tm.N - 1, 1)
    lo = max(np.log(r_in) + 1e-3 if r_in > 0 else -span, -span)
    hi = min(np.log(r_out) - 1e-3 if np.isfinite(r_out) else span, span)
    if not lo < 0.0 < hi:
        return 1.0, p1
    g = (np.sqrt(5.0) - 1.0) / 2.0
    a, b = lo, hi
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = peak(c), peak(d)
    for _ in range(max(steps - 3, 0)):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = peak(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = peak(d)
    x, fx = (c, fc) if fc < fd else (d, fd)
    if not fx < p1:
        return 1.0, p1
    return float(np.exp(x)), float(fx)


class _Weighted:
    """``D M D^-1`` with ``D = diag(R^-k)`` (per sample, all channels): its adjoint and its
    edge factors ``(D R, D^-1 F^T)``; ``R = 1`` is ``M`` itself."""

    def __init__(self, tm, radius):
        self.tm, self.radius = tm, float(radius)
        self.N, self.q = tm.N, tm.q
        k = np.arange(tm.N)
        self.d = np.exp(-k * np.log(self.radius))  # R^-k
        self.amplification = float(np.max(self.d) / np.min(self.d))

    def apply_adjoint(self, y):
        """``D^-1 M^T D y`` for ``y`` shaped ``(N, q, m)``."""
        if self.radius == 1.0:
            return self.tm.apply_adjoint(y)
        d = self.d[:, None, None]
        return self.tm.apply_adjoint(y * d) / d

    def edge_factors(self):
        R, Ft = self.tm.edge_factors()
        if self.radius == 1.0:
            return R, Ft
        d = np.repeat(self.d, self.q)[:, None]
        return R * d, Ft / d


def _certify(tm, level, windows, s):
    """The Stein check of the module on a (weighted) map with symbol peak ``s < level``."""
    delta = level * level - s * s
    N, q = tm.N, tm.q
    n = N * q

    def mt(X):
        return tm.apply_adjoint(X.reshape(N, q, -1)).reshape(n, -1)

    R, Ft = tm.edge_factors()
    nr, nf = np.linalg.norm(R, axis=0), np.linalg.norm(Ft, axis=0)
    d = np.sqrt(np.divide(nf, nr, out=np.ones_like(nr), where=(nr > 0) & (nf > 0)))
    R, Ft = R * d, Ft / d  # R F unchanged; balanced columns keep the rounding allowance small
    MtR = mt(R) if R.shape[1] else R
    RtR = R.T @ R
    for K in windows:
        K = int(min(K, N // 4))
        if K < 1:
            continue
        try:  # the stacked bases [U, M^T U, F^T, M^T R] and their factors, a few copies
            require_memory(8.0 * n * 6 * (2 * K * q + 2 * R.shape[1]),
                           "the Stein certificate of the finite-trial map")
        except ResourceError:
            break
        idx = np.r_[0:K * q, n - K * q:n]
        E = np.zeros((n, idx.size))
        E[idx, np.arange(idx.size)] = 1.0
        U = _orth(np.hstack([E, Ft, MtR]))
        if U.shape[1] > n // 2:  # as costly as the dense problem: give up
            break
        MtU = mt(U)
        a = U.T @ MtU
        UF, UM = U.T @ Ft, U.T @ MtR
        ell = -(UM @ UF.T) - UF @ UM.T - UF @ RtR @ UF.T  # U^T L1 U
        try:
            Y = scipy.linalg.solve_discrete_lyapunov(a / level, ell / level**2)
        except (np.linalg.LinAlgError, ValueError):
            continue
        Y = 0.5 * (Y + Y.T)
        if not np.all(np.isfinite(Y)):
            continue
        # B = -L1 + b^2 U Y U^T - (M^T U) Y (M^T U)^T, its range inside that of Z
        Z, _ = np.linalg.qr(np.hstack([U, MtU, Ft, MtR]))
        ZU, ZM, ZF, ZR = Z.T @ U, Z.T @ MtU, Z.T @ Ft, Z.T @ MtR
        C = (level**2 * (ZU @ Y @ ZU.T) - ZM @ Y @ ZM.T
             + ZR @ ZF.T + ZF @ ZR.T + ZF @ RtR @ ZF.T)
        C = 0.5 * (C + C.T)
        margin = float(np.linalg.eigvalsh(delta * np.eye(C.shape[0]) + C)[0])
        p_margin = float(np.linalg.eigvalsh(np.eye(Y.shape[0]) + Y)[0])
        scale = ((1.0 + np.linalg.norm(Y, 2)) * (1.0 + np.linalg.norm(ZM, 2) ** 2)
                 + 2.0 * np.linalg.norm(ZR, 2) * np.linalg.norm(ZF, 2)
                 + np.linalg.norm(ZF, 2) ** 2 * np.linalg.norm(RtR, 2))
        guard = 1e-10 * scale * tm.amplification  # rounding of the weighted products
        if margin > guard and p_margin > guard:
            return SteinCertificate(float(level), K, margin, p_margin, float(guard), float(s),
                                    tm.radius)
    return None
