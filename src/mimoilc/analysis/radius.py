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
(Bauer-Fike with the backward error), so that a radius within it of 1 decides nothing.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from mimoilc.analysis.stein import WINDOWS, SteinCertificate, stein_certificate  # noqa: F401

__all__ = ["SteinCertificate", "stein_certificate", "structure_radius", "dense_radius",
           "dense_radius_facts"]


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
