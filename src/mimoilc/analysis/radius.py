"""Certified spectral-radius facts of the finite-trial map ``M = Q_N (I - L_N SP_N)`` (E2)
without its dense eigenvalues (theory pages: Finite trials).

An Arnoldi estimate of the spectral radius certifies nothing for a non-normal map, and the
norm bound of :mod:`mimoilc.analysis.trialmap` decides only monotonic convergence. Two proofs
cover the other cases:

* **Structure** (``Q = I``): without preview ``M = I - G_N`` is block lower-triangular Toeplitz
  (``G = Lbar SP``), so its eigenvalues are those of its first Markov parameter
  ``I - G(0)``; with a preview of ``p >= 1`` samples the last ``p`` block rows of ``M`` are
  identity rows (those samples never learn), so 1 is an eigenvalue and the iteration does not
  converge; if moreover ``G(0) = ... = G(p-1) = 0`` exactly, the rest is triangular again and
  the eigenvalues are 1 and those of ``I - G(p)`` (:func:`structure_radius`).
* **A Stein (discrete Lyapunov) certificate** (forward-backward ``Q``,
  :func:`stein_certificate`): ``rho(M) < b`` if some ``P > 0`` has ``b^2 P - M^T P M > 0``
  (for an eigenpair ``M x = lambda x``: ``(b^2 - |lambda|^2) x^* P x > 0``). With ``T0 = P X P``
  the compression of the symbol (``||T0|| <= s = ||X||_inf``, SLICOT AB13DD) and the exact
  finite-rank edge correction ``M = T0 - R F`` of :meth:`~mimoilc.analysis.trialmap.TrialMap.edge_factors`,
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

Cost: ``O(N q (K q + r)^2)`` for the factorisations and ``O((K q + r)^3)`` for the small
problems, against ``O((N q)^3)`` for dense eigenvalues.

Dense eigenvalues, where they are affordable, are not exact either: :func:`dense_radius_facts`
takes exact facts from the dense map's structure (block triangular; block rows or columns
zero outside their diagonal block) and otherwise states the accuracy of the computed radius
(Bauer-Fike with the backward error), so that a radius within it of 1 decides nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from mimoilc._validate import require_memory
from mimoilc.errors import ResourceError

__all__ = ["SteinCertificate", "stein_certificate", "structure_radius", "dense_radius",
           "dense_radius_facts"]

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
        ``s``, the certified upper bound on ``||X||_inf``.

    Examples
    --------
    >>> from mimoilc.analysis.radius import SteinCertificate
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


def _orth(X, rtol=1e-12):
    """Orthonormal basis of the numerical range of ``X`` (singular values above ``rtol``)."""
    u, sv, _ = np.linalg.svd(X, full_matrices=False)
    if sv.size == 0 or sv[0] == 0:
        return np.zeros((X.shape[0], 0))
    return u[:, sv > rtol * sv[0]]


def stein_certificate(tm, level: float, windows=WINDOWS, tol: float = 1e-10):
    """Prove ``rho(M) < level`` for a trial map by a Stein inequality (see the module).

    Parameters
    ----------
    tm : TrialMap
        The map (``Q`` forward-backward or ``None``).
    level : float
        The bound to prove, ``> 0``.
    windows : sequence of int
        Window lengths ``K`` to try, in order (each at most a quarter of the trial).
    tol : float
        Relative accuracy of the symbol peak (SLICOT AB13DD).

    Returns
    -------
    SteinCertificate or None
        ``None`` when no proof was found (which proves nothing either way): a backward-forward
        ``Q``, a symbol peak ``>= level``, or every window failed.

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
    Q = tm.Q
    if Q is not None and Q.passes != "forward-backward":
        return None
    s = tm.symbol_norm(tol)[0] * (1.0 + 2.0 * tol)
    delta = level * level - s * s
    if not delta > 0:
        return None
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
        guard = 1e-10 * scale
        if margin > guard and p_margin > guard:
            return SteinCertificate(float(level), K, margin, p_margin, float(guard), float(s))
    return None


def structure_radius(tm) -> dict | None:
    """Spectral-radius facts that the structure of a map with ``Q = I`` gives exactly.

    Parameters
    ----------
    tm : TrialMap
        The map; only ``Q = None`` has structure here.

    Returns
    -------
    dict or None
        ``spectral_radius`` (exact, or ``None`` when only a lower bound is known),
        ``at_least`` (a certified lower bound, or ``None``) and ``note`` (why). ``None`` when
        ``Q`` is not the identity.

    Examples
    --------
    Without preview the eigenvalues are those of ``I - Lbar(inf) SP(inf)``; here
    ``1 - 0.5 * 1``:

    >>> from mimoilc import PreviewFilter, StateSpaceModel
    >>> from mimoilc.analysis.trialmap import TrialMap
    >>> sp = StateSpaceModel([[0.5]], [[1.0]], [[1.0]], [[1.0]], 1.0)
    >>> tm = TrialMap(sp, PreviewFilter(StateSpaceModel.gain(0.5, 1.0)), None, 50)
    >>> structure_radius(tm)["spectral_radius"]
    0.5
    """
    if tm.Q is not None:
        return None
    g = tm._hG
    p = tm.L.preview
    if p == 0:
        rho = float(np.max(np.abs(np.linalg.eigvals(np.eye(tm.q) - g[0]))))
        return dict(spectral_radius=rho, at_least=rho,
                    note="Q = I without preview: block lower-triangular Toeplitz, eigenvalues "
                         "those of I - Lbar(inf) SP(inf)")
    if np.all(g[:p] == 0.0):
        rho = max(1.0, float(np.max(np.abs(np.linalg.eigvals(np.eye(tm.q) - g[p])))))
        return dict(spectral_radius=rho, at_least=rho,
                    note=f"Q = I, preview {p}, Lbar SP of relative degree >= {p}: block "
                         f"triangular, eigenvalues 1 (the last {p} samples never learn) and "
                         f"those of I - G({p})")
    return dict(spectral_radius=None, at_least=1.0,
                note=f"Q = I with a preview of {p} samples: eigenvalue 1 (the last {p} samples "
                     "never learn)")


def dense_map(tm) -> np.ndarray:
    """The dense ``(N q) x (N q)`` matrix of a :class:`~mimoilc.analysis.trialmap.TrialMap`."""
    n = tm.N * tm.q
    return tm.apply(np.eye(n).reshape(tm.N, tm.q, n)).reshape(n, n)


def dense_radius(tm) -> float:
    """The largest modulus of the computed (dense) eigenvalues of ``M``, without accuracy.

    ``O((N q)^2)`` memory and ``O((N q)^3)`` time; the callers check the size first. Not the
    exact spectral radius: the eigenvalues of a strongly non-normal map are far more sensitive
    than rounding (a triangular Toeplitz map with ``Q = I`` and no preview has one eigenvalue
    of multiplicity ``N q``, which dense eigenvalues spread over a circle: true radius 0.5,
    computed 0.575 at ``N = 20``). :func:`dense_radius_facts` states the accuracy and what it
    decides; :func:`structure_radius` gives such maps exactly.

    Parameters
    ----------
    tm : TrialMap

    Returns
    -------
    float

    Examples
    --------
    The dense lifted matrix's eigenvalues (:func:`mimoilc.analysis.lifted.lifted_operator`):

    >>> import numpy as np
    >>> from mimoilc import PreviewFilter, StateSpaceModel, ZeroPhaseFilter
    >>> from mimoilc.analysis.lifted import lifted_operator
    >>> from mimoilc.analysis.trialmap import TrialMap
    >>> sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0)
    >>> L = PreviewFilter(StateSpaceModel.gain(1.0, 1.0), 1)
    >>> Q = ZeroPhaseFilter.butterworth(2, 1.0, 1, 1.0)
    >>> M = lifted_operator(sp, L, Q, 30)
    >>> r = dense_radius(TrialMap(sp, L, Q, 30))
    >>> bool(abs(r - np.max(np.abs(np.linalg.eigvals(M)))) < 1e-12)
    True
    """
    M = dense_map(tm)
    return float(np.max(np.abs(scipy.linalg.eigvals(M, overwrite_a=True, check_finite=False))))


def dense_radius_facts(M, block: int = 1) -> dict:
    """The spectral radius of a dense map with the accuracy of its computed eigenvalues.

    A block-triangular ``M`` (exact zeros above, or below, its ``block x block`` diagonal
    blocks: ``Q = I`` maps of causal loops) has the eigenvalues of its diagonal blocks: for
    ``block = 1`` its diagonal entries, exactly (``check == "structure"``). Otherwise the
    computed eigenvalues are the exact ones of some ``M + E`` with ``||E||_2 <= delta =
    n eps ||M||_F`` (the backward stability of the QR algorithm), and by the Bauer-Fike theorem
    every eigenvalue of ``M`` lies within ``error = kappa(V) delta`` of a computed one
    (``kappa(V)``: condition number of the computed eigenvector matrix; infinite for a
    numerically defective map), so ``rho(M) <= r + error`` (``below``). The discs of radius
    ``error`` around the computed eigenvalues contain the true ones, component by component:
    if none meets the unit circle, the count outside it is the true count, so ``r > 1 + error``
    proves ``rho > 1`` (``at_least = 1``) and ``r < 1 - error`` proves ``rho < 1``; a verdict
    with a disc across the circle is undecided (neither bound decides). First order in the
    rounding of the eigenvector matrix: a stated accuracy, not interval arithmetic.

    Parameters
    ----------
    M : ndarray, shape (n, n)
        The trial map (e.g. :func:`mimoilc.analysis.lifted.lifted_operator`).
    block : int
        Block size ``q`` of the lifted map (for the triangular test).

    Returns
    -------
    dict
        ``spectral_radius`` (largest computed modulus), ``error`` (its accuracy; 0 for the
        structure, ``inf`` when unknown), ``below`` (``rho(M) < below``), ``at_least``
        (``rho(M) >= at_least``, or ``None``), ``check`` (``"structure"`` or ``"dense"``),
        ``note`` (the accuracy in words).

    Examples
    --------
    A lower-triangular Toeplitz map: the diagonal gives the radius exactly. With rounding
    errors of ``1e-16`` above the diagonal (what an FFT convolution leaves) the dense
    eigenvalues of this Jordan-like map spread to radius 0.64, and the facts say they decide
    nothing:

    >>> import numpy as np, scipy.linalg
    >>> M = scipy.linalg.toeplitz(np.r_[0.5, -np.ones(19)], np.r_[0.5, np.zeros(19)])
    >>> f = dense_radius_facts(M)
    >>> f["spectral_radius"], f["check"], f["error"]
    (0.5, 'structure', 0.0)
    >>> f = dense_radius_facts(M + 1e-16 * np.triu(np.ones((20, 20)), 1))
    >>> round(f["spectral_radius"], 2), f["check"], f["below"] > 1, f["at_least"]
    (0.64, 'dense', True, None)

    A normal map is accurate to rounding:

    >>> f = dense_radius_facts(np.diag([0.3, -0.8]) + 1e-3 * np.array([[0, 1], [1, 0]]))
    >>> f["check"], f["error"] < 1e-13, f["below"] < 1
    ('dense', True, True)
    """
    M = np.asarray(M, dtype=float)
    n = M.shape[0]
    q = max(int(block), 1)
    if n % q == 0:
        blk = np.arange(n) // q
        above = blk[:, None] < blk[None, :]
        for mask in (above, above.T):
            if not np.any(M[mask]):
                d = np.concatenate([np.linalg.eigvals(M[k:k + q, k:k + q])
                                    for k in range(0, n, q)])
                r = float(np.max(np.abs(d)))
                return dict(spectral_radius=r, error=0.0, below=None, at_least=r,
                            check="structure",
                            note="block triangular: the eigenvalues of its diagonal blocks")
    exact_low, k_iso = _isolated_blocks(M, q)
    lam, V = scipy.linalg.eig(M, check_finite=False)
    r = float(np.max(np.abs(lam)))
    delta = n * np.finfo(float).eps * float(np.linalg.norm(M))
    sv = np.linalg.svd(V, compute_uv=False)
    kappa = float(sv[0] / sv[-1]) if sv[-1] > 0 else np.inf
    err = kappa * delta if np.isfinite(kappa) else np.inf
    across = bool(np.any(np.abs(np.abs(lam) - 1.0) <= err))
    below = float(np.nextafter(r + err, np.inf))
    at_least = 1.0 if (r > 1.0 and not across) else None
    iso = ""
    if exact_low is not None:
        at_least = max(at_least or 0.0, exact_low)
        iso = (f"{k_iso} block row(s)/column(s) without entries outside their diagonal block "
               f"(exact eigenvalues: radius >= {exact_low:.7g}); ")
    return dict(spectral_radius=r, error=float(err), below=below, at_least=at_least,
                check="dense",
                note=iso + (f"dense eigenvalues, accurate to {err:.2g} (Bauer-Fike: backward error "
                      f"{delta:.2g}, eigenvector condition {kappa:.3g})" if err < 0.1 else
                      f"dense eigenvalues of a numerically defective map (eigenvector condition "
                      f"{kappa:.3g}): their accuracy decides nothing"))


def _isolated_blocks(M, q: int):
    """``(max |eigenvalue|, count)`` of the diagonal blocks whose block row or column of ``M``
    is zero outside the block (exact eigenvalues of ``M``: e.g. samples that never learn),
    or ``(None, 0)``."""
    n = M.shape[0]
    if n % q:
        return None, 0
    low, count = None, 0
    for k in range(0, n, q):
        blockk = M[k:k + q, k:k + q]
        inner = np.count_nonzero(blockk)
        if (np.count_nonzero(M[k:k + q, :]) == inner
                or np.count_nonzero(M[:, k:k + q]) == inner):
            r = float(np.max(np.abs(np.linalg.eigvals(blockk))))
            low, count = r if low is None else max(low, r), count + 1
    return low, count
