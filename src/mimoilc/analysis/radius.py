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
* **A Stein (discrete Lyapunov) certificate** (``Q`` of either pass order,
  :func:`stein_certificate`, in :mod:`mimoilc.analysis.stein`, re-exported here).

Dense eigenvalues, where they are affordable, are not exact either: :func:`dense_radius_facts`
takes exact facts from the dense map's structure (block triangular; block rows or columns
zero outside their diagonal block) and otherwise states the accuracy of the computed radius
(the departure from normality of the Schur form plus the backward error, and the
eigenvector condition only where that leaves the verdict open), so that a radius within it
of 1 decides nothing.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from scipy.linalg import lapack

from mimoilc.analysis.stein import WINDOWS, SteinCertificate, stein_certificate  # noqa: F401
from mimoilc.core.threads import one_blas_thread

__all__ = ["SteinCertificate", "stein_certificate", "structure_radius", "dense_radius",
           "dense_radius_facts", "arnoldi_radius", "block_triangular_radius"]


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


def arnoldi_radius(M) -> float | None:
    """Arnoldi (ARPACK) estimate of the spectral radius of a dense map, without accuracy.

    A few hundred products with ``M`` instead of its Schur form (``O(n^2)`` each against
    ``O(n^3)``: about 5-10 ms against 0.15 s for ``n = 400``). Not a certificate (the largest
    Ritz value of a non-normal map can be far from exact): the caller proves a bound by other
    means, e.g. the norm, and reports this as the value.

    Parameters
    ----------
    M : ndarray, shape (n, n)

    Returns
    -------
    float or None
        The largest modulus among the Ritz values; ``None`` if ARPACK found none.

    Examples
    --------
    >>> import numpy as np
    >>> M = np.diag(np.linspace(-0.9, 0.5, 50)) + 0.01 * np.eye(50, k=1)
    >>> round(arnoldi_radius(M), 12)
    0.9
    """
    import scipy.sparse.linalg as sla  # only here and in the operator route

    M = np.asarray(M, dtype=float)
    n = M.shape[0]
    if n < 8:  # ARPACK needs k + 2 < n; a small map's eigenvalues cost nothing
        return float(np.max(np.abs(np.linalg.eigvals(M))))
    v0 = np.random.default_rng(1).standard_normal(n)
    try:
        lam = sla.eigs(M, k=1, which="LM", tol=0.0, v0=v0, maxiter=1000,
                       ncv=min(n - 1, 40), return_eigenvectors=False)
    except sla.ArpackNoConvergence as exc:
        lam = exc.eigenvalues
    except sla.ArpackError:
        return None
    if lam is None or np.size(lam) == 0 or not np.all(np.isfinite(lam)):
        return None
    return float(np.max(np.abs(lam)))


@one_blas_thread()  # dgees and the SVD of 1000 rows: 6x the CPU on two threads under load
def dense_radius_facts(M, block: int = 1, level: float = 1.0) -> dict:
    """The spectral radius of a dense map with the accuracy of its computed eigenvalues.

    A block-triangular ``M`` (exact zeros above, or below, its ``block x block`` diagonal
    blocks: ``Q = I`` maps of causal loops) has the eigenvalues of its diagonal blocks: for
    ``block = 1`` its diagonal entries, exactly (``check == "structure"``). Otherwise the
    eigenvalues come from the real Schur form ``T`` (LAPACK ``dgees``, no Schur vectors). The
    accuracy rests on the backward stability of the QR algorithm: ``T`` is exactly orthogonally
    similar to some ``M + E`` with ``||E||_2 <= ||E||_F <= delta = n eps ||M||_F`` (a generous
    constant for LAPACK's backward error, which includes the eigenvalues of ``T``'s 2 x 2
    blocks). Two bounds on the distance of every eigenvalue of ``M`` from the computed ones
    follow, and the smaller is used (``error``):

    * **Henrici** (departure from normality, always computed, no eigenvectors): in the complex
      Schur form ``D + N`` of ``M + E``, ``||N||_F^2 = ||T||_F^2 - sum |lambda_i|^2`` (taken
      from ``T``'s entries without cancellation); if ``mu`` is an eigenvalue of ``M`` at
      distance ``d > ||N||_2`` from every computed one, ``||(mu I - M - E)^-1||_2 <= 1 /
      (d - ||N||_2)``, and ``mu I - M`` singular needs ``||E||_2 >= d - ||N||_2``; so
      ``d <= ||N||_F + delta``. Rigorous given ``delta``; sharp for nearly normal maps, useless
      for strongly non-normal ones.
    * **Bauer-Fike**, only when the first leaves the verdict undecided (a disc across the unit
      circle or ``level``): ``error = kappa(V) delta`` with ``kappa(V)`` the condition number
      of the eigenvector matrix of ``T`` (back substitution in the complex triangular form;
      infinite for a numerically defective map). First order in the rounding of the computed
      eigenvectors: a stated accuracy, not interval arithmetic.

    ``rho(M) <= r + error`` (``below``). The discs of radius ``error`` around the computed
    eigenvalues contain the true ones, component by component (by continuity from ``M + E``
    to ``M``): if none meets the unit circle, the count outside it is the true count, so
    ``r > 1 + error`` proves ``rho > 1`` (``at_least = 1``) and ``r < 1 - error`` proves
    ``rho < 1``; a verdict with a disc across the circle is undecided (neither bound decides).
    Block rows or columns of ``M`` without entries outside their diagonal block give exact
    eigenvalues (``at_least``; e.g. samples that never learn).

    Parameters
    ----------
    M : ndarray, shape (n, n)
        The trial map (e.g. :func:`mimoilc.analysis.lifted.lifted_operator`).
    block : int
        Block size ``q`` of the lifted map (for the triangular test).
    level : float
        The level the caller compares ``below`` with (``1 - margin`` in a search; default 1):
        the eigenvectors are computed only when the Henrici bound decides neither
        ``rho < level`` nor ``rho >= 1``.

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
    eigenvalues of this Jordan-like map spread to a radius of about 0.6 (0.62 or 0.64, by the
    BLAS kernel's rounding), and the facts say they decide nothing:

    >>> import numpy as np, scipy.linalg
    >>> M = scipy.linalg.toeplitz(np.r_[0.5, -np.ones(19)], np.r_[0.5, np.zeros(19)])
    >>> f = dense_radius_facts(M)
    >>> f["spectral_radius"], f["check"], f["error"]
    (0.5, 'structure', 0.0)
    >>> f = dense_radius_facts(M + 1e-16 * np.triu(np.ones((20, 20)), 1))
    >>> f["spectral_radius"] > 0.55, f["check"], f["below"] > 1, f["at_least"]
    (True, 'dense', True, None)

    A normal map is accurate to rounding (its departure from normality is zero):

    >>> f = dense_radius_facts(np.diag([0.3, -0.8]) + 1e-3 * np.array([[0, 1], [1, 0]]))
    >>> f["check"], f["error"] < 1e-13, f["below"] < 1
    ('dense', True, True)
    """
    M = np.asarray(M, dtype=float)
    n = M.shape[0]
    q = max(int(block), 1)
    tri = block_triangular_radius(M, q)
    if tri is not None:
        return tri
    exact_low, k_iso = _isolated_blocks(M, q)
    eps = np.finfo(float).eps
    delta = n * eps * float(np.linalg.norm(M))
    T, lam = _real_schur(M)
    iso = ""
    if exact_low is not None:
        iso = (f"{k_iso} block row(s)/column(s) without entries outside their diagonal block "
               f"(exact eigenvalues: radius >= {exact_low:.7g}); ")
    if T is None:  # the QR algorithm did not converge (non-finite entries, ...)
        return dict(spectral_radius=float("nan"), error=float("inf"), below=float("inf"),
                    at_least=exact_low, check="dense",
                    note=iso + "dense eigenvalues not computed (the QR algorithm failed)")
    absl = np.abs(lam)
    r = float(np.max(absl))
    dep = _departure(T)
    err = float((dep + delta) * (1.0 + 4.0 * n * eps))
    how = (f"Henrici: departure from normality {dep:.2g} of the Schur form plus backward error "
           f"{delta:.2g}")
    if not _decided(absl, r, err, level, exact_low):
        kappa = _eigenvector_condition(T)
        bf = kappa * delta if np.isfinite(kappa) else np.inf
        if bf < err:
            err = float(bf)
            how = f"Bauer-Fike: backward error {delta:.2g}, eigenvector condition {kappa:.3g}"
        elif not np.isfinite(kappa) or kappa * delta >= 0.1:
            how += f"; eigenvector condition {kappa:.3g}"
    across = bool(np.any(np.abs(absl - 1.0) <= err))
    below = float(np.nextafter(r + err, np.inf))
    at_least = 1.0 if (r > 1.0 and not across) else None
    if exact_low is not None:
        at_least = max(at_least or 0.0, exact_low)
    note = (f"dense eigenvalues, accurate to {err:.2g} ({how})" if err < 0.1 or below <= level
            else
            f"dense eigenvalues of a strongly non-normal or numerically defective map "
            f"({how}): their accuracy decides nothing")
    return dict(spectral_radius=r, error=err, below=below, at_least=at_least, check="dense",
                note=iso + note)


def block_triangular_radius(M, block: int = 1) -> dict | None:
    """The exact spectral-radius facts of a block-triangular map, else ``None``.

    ``M`` with exact zeros above (or below) its ``block x block`` diagonal blocks has the
    eigenvalues of those blocks (``O(n^2)`` to test, against the ``O(n^3)`` Schur form).

    Parameters
    ----------
    M : ndarray, shape (n, n)
    block : int
        Block size ``q``.

    Returns
    -------
    dict or None
        As :func:`dense_radius_facts` (``check == "structure"``, ``error == 0``).

    Examples
    --------
    >>> import numpy as np
    >>> block_triangular_radius(np.array([[0.5, 0.0], [3.0, -0.7]]))["spectral_radius"]
    0.7
    >>> block_triangular_radius(np.array([[0.5, 1.0], [3.0, -0.7]])) is None
    True
    """
    M = np.asarray(M, dtype=float)
    n = M.shape[0]
    q = max(int(block), 1)
    if n % q:
        return None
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
    return None


def _real_schur(M):
    """``(T, eigenvalues)`` of the real Schur form of ``M`` (``dgees`` without Schur vectors),
    or ``(None, None)`` when the QR algorithm fails."""
    n = M.shape[0]
    T, _, wr, wi, _, _, info = lapack.dgees(lambda x, y: None, M, compute_v=0,
                                            lwork=max(1, 34 * n))
    if info != 0:
        return None, None
    return T, wr + 1j * wi


def _departure(T) -> float:
    """``||N||_F`` of the complex Schur form ``D + N`` similar to the real Schur form ``T``.

    ``||N||_F^2 = ||T||_F^2 - sum |lambda|^2``, summed without cancellation: the entries above
    the diagonal outside the 2 x 2 blocks, plus ``(a - d)^2 + (b + c)^2`` for each block
    ``[[a, b], [c, d]]`` (``a^2 + b^2 + c^2 + d^2 - 2 (a d - b c)``; its eigenvalues have
    ``|lambda|^2 = a d - b c`` each).
    """
    sub = np.diagonal(T, -1)
    k = np.flatnonzero(sub)
    U = np.triu(T, 1)
    U[k, k + 1] = 0.0
    a, b, c, d = T[k, k], T[k, k + 1], T[k + 1, k], T[k + 1, k + 1]
    return float(np.sqrt(np.vdot(U, U).real + np.sum((a - d) ** 2 + (b + c) ** 2)))


def _decided(absl, r, err, level, exact_low) -> bool:
    """Whether discs of radius ``err`` already decide ``rho < level`` or ``rho >= 1``."""
    if exact_low is not None and exact_low >= 1.0:
        return True
    if np.nextafter(r + err, np.inf) <= level:
        return True
    return bool(r > 1.0 and not np.any(np.abs(absl - 1.0) <= err))


def _eigenvector_condition(T) -> float:
    """2-norm condition number of the (unit-column) eigenvector matrix of a real Schur form.

    The 2 x 2 blocks are triangularised by unitary rotations (a similarity that keeps the
    condition number), then each eigenvector of the upper-triangular ``R`` by back
    substitution, all at once row by row: ``x_i = -sum_j r_ij x_j / (r_ii - r_kk)``, a
    difference below ``eps ||R||_F`` replaced by that (LAPACK ``trevc``'s rule). ``inf`` when
    the vectors overflow or are numerically dependent.
    """
    R = np.array(T, dtype=complex)
    n = R.shape[0]
    for k in np.flatnonzero(np.diagonal(T, -1)):
        B = R[k:k + 2, k:k + 2]
        lam = np.linalg.eigvals(B)[0]
        v = np.array([B[0, 1], lam - B[0, 0]]) if B[0, 1] != 0 else np.array([lam - B[1, 1],
                                                                              B[1, 0]])
        v = v / np.linalg.norm(v)
        G = np.array([[v[0], -np.conj(v[1])], [v[1], np.conj(v[0])]])  # unitary, G e1 = v
        R[k:k + 2, :] = G.conj().T @ R[k:k + 2, :]
        R[:, k:k + 2] = R[:, k:k + 2] @ G
        R[k + 1, k] = 0.0
    t = np.diagonal(R).copy()
    smin = max(np.finfo(float).eps * float(np.linalg.norm(R)), np.finfo(float).tiny)
    X = np.eye(n, dtype=complex)
    with np.errstate(all="ignore"):
        for i in range(n - 2, -1, -1):
            den = t[i] - t[i + 1:]
            small = np.abs(den) < smin
            den[small] = smin
            X[i, i + 1:] = -(R[i, i + 1:] @ X[i + 1:, i + 1:]) / den
        if not np.all(np.isfinite(X)):
            return np.inf
        X /= np.linalg.norm(X, axis=0)
        sv = np.linalg.svd(X, compute_uv=False)
    if not np.all(np.isfinite(sv)) or sv[-1] <= 0:
        return np.inf
    return float(sv[0] / sv[-1])


def _isolated_blocks(M, q: int):
    """``(max |eigenvalue|, count)`` of the diagonal blocks whose block row or column of ``M``
    is zero outside the block (exact eigenvalues of ``M``: e.g. samples that never learn),
    or ``(None, 0)``."""
    n = M.shape[0]
    if n % q:
        return None, 0
    nb = n // q
    nz = (M != 0).reshape(nb, q, nb, q)
    inner = np.einsum("iaib->i", nz.astype(np.int64))
    rows = nz.sum(axis=(1, 2, 3))
    cols = nz.sum(axis=(0, 1, 3))
    hits = np.flatnonzero((rows == inner) | (cols == inner))
    if hits.size == 0:
        return None, 0
    low = max(float(np.max(np.abs(np.linalg.eigvals(M[k * q:(k + 1) * q, k * q:(k + 1) * q]))))
              for k in hits)
    return low, int(hits.size)
