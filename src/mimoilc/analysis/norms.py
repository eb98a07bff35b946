"""L-infinity norms on the unit circle, verified by a dense grid plus local refinement.

The convergence condition E3 and the H-infinity cost E11 (theory pages: The ILC loop, H-infinity) are
L-infinity norms, ``sup_{w in [0, pi]} sigma_max(G(e^{jw}))``, of objects that need not be causal
or stable (a preview filter ``L`` is non-causal). This module computes them without relying on
``control.norm`` (which returns ``inf`` for poles close to the unit circle and needs a causal,
stable model):

1. evaluate ``sigma_max`` on a dense grid, vectorised over frequency; for a state-space model the
   grid is enriched near ``w = 0`` (logarithmic) and around the angle of every pole close to the
   unit circle (spacing proportional to ``1 - |pole|``), where resonance peaks are narrow;
2. refine the largest local maxima by a vectorised bracket-zoom (``n_zoom`` points per bracket
   per round, bracket shrunk around the best point each round) to ``xtol`` rad/sample.

The result is a lower bound on the true supremum that is exact up to ``xtol`` when the grid
resolves every peak. For state-space models :func:`hamiltonian_check` gives an independent,
grid-free certificate ``||G||_inf < gamma`` (Hamiltonian eigenvalues of the bilinear-transformed
model; Boyd, Balakrishnan and Kabamba 1989).

References
----------
S. Boyd, V. Balakrishnan, P. Kabamba, "A bisection method for computing the H-infinity norm of a
transfer matrix and related problems", Math. Control Signals Systems 2 (1989) 207-219.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from mimoilc.core.linalg import enriched_grid, sigma_max
from mimoilc.core.systems import StateSpaceModel
from mimoilc.errors import NonFiniteError, ShapeError

__all__ = ["NormResult", "linf_norm", "hamiltonian_check"]


@dataclass(frozen=True)
class NormResult:
    """An L-infinity norm and where it is attained.

    Attributes
    ----------
    norm : float
        ``sup_w sigma_max(G(e^{jw}))`` (lower bound, exact up to the refinement tolerance).
    worst_w : float
        Frequency [rad/sample] of the supremum, in ``[0, pi]``.
    n_evaluations : int
        Number of frequency points evaluated (grid plus refinement).

    Examples
    --------
    ``0.5 / (z - 0.5)`` peaks at DC with gain 1; the result unpacks as ``(norm, worst_w)``:

    >>> from mimoilc import StateSpaceModel
    >>> from mimoilc.analysis.norms import linf_norm
    >>> norm, worst_w = linf_norm(StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0))
    >>> round(norm, 9), worst_w
    (1.0, 0.0)
    """

    norm: float
    worst_w: float
    n_evaluations: int

    def __iter__(self):  # allows ``norm, w = linf_norm(...)``
        return iter((self.norm, self.worst_w))


def _as_response(obj: Any) -> tuple[Callable[[np.ndarray], np.ndarray], np.ndarray | None]:
    """A callable ``w -> (n_freq, p, q)`` and the poles (if known) of ``obj``."""
    if isinstance(obj, StateSpaceModel):
        return obj.freqresp, obj.poles()
    lbar = getattr(obj, "lbar", None)
    if isinstance(lbar, StateSpaceModel):  # PreviewFilter: |z^p| = 1 does not move peaks
        return obj.freqresp, lbar.poles()
    if callable(obj):
        return obj, None
    if hasattr(obj, "freqresp"):
        return obj.freqresp, None
    raise ShapeError(f"cannot evaluate a frequency response of {type(obj).__name__}")


def linf_norm(
    sys: Any,
    w: np.ndarray | None = None,
    *,
    n_grid: int = 2000,
    n_peaks: int = 8,
    n_zoom: int = 9,
    xtol: float = 1e-10,
    poles: np.ndarray | None = None,
) -> NormResult:
    """``sup_{w in [0, pi]} sigma_max(G(e^{jw}))`` by a dense grid and local refinement.

    Parameters
    ----------
    sys : StateSpaceModel, PreviewFilter, object with ``freqresp(w)``, or callable
        A callable must map a 1-D grid [rad/sample] to an array ``(n_freq, p, q)``. Stable,
        unstable and non-causal systems are all fine (it is an L-infinity norm on the circle).
    w : ndarray, optional
        The coarse grid [rad/sample]; default :func:`mimoilc.core.linalg.enriched_grid` (enriched near the poles of
        a state-space model, or the extra ``poles`` given).
    n_grid : int
        Uniform points of the default grid.
    n_peaks : int
        Number of largest local maxima of the grid that are refined.
    n_zoom : int
        Points per bracket per refinement round (odd, >= 5).
    xtol : float
        Refinement stops when every bracket is narrower than this [rad/sample].
    poles : ndarray, optional
        Extra poles to enrich the default grid around (e.g. of the factors of a callable).

    Returns
    -------
    NormResult
        ``norm`` and ``worst_w`` (iterable as a pair).

    Raises
    ------
    NonFiniteError
        The response is NaN somewhere on the grid (``inf`` is returned as the norm).

    Examples
    --------
    >>> from mimoilc import StateSpaceModel
    >>> r = linf_norm(StateSpaceModel.from_zpk([], [0.5], 1.0, 1e-3))
    >>> round(r.norm, 6)   # 1 / (1 - 0.5), at w = 0
    2.0
    """
    f, sys_poles = _as_response(sys)
    if w is None:
        allp = [p for p in (sys_poles, poles) if p is not None and np.size(p)]
        w = enriched_grid(n_grid, np.concatenate(allp) if allp else None)
    w = np.unique(np.clip(np.atleast_1d(np.asarray(w, dtype=float)), 0.0, np.pi))
    if w.size == 0:
        raise ShapeError("empty frequency grid")
    s = sigma_max(f(w))
    if np.any(np.isnan(s)):
        raise NonFiniteError("frequency response is NaN on the grid")
    n_eval = w.size
    if np.any(np.isinf(s)):
        i = int(np.argmax(np.isinf(s)))
        return NormResult(float("inf"), float(w[i]), n_eval)
    # local maxima of the grid values (endpoints count)
    if w.size < 3:
        i = int(np.argmax(s))
        return NormResult(float(s[i]), float(w[i]), n_eval)
    left = np.r_[-np.inf, s[:-1]]
    right = np.r_[s[1:], -np.inf]
    idx = np.flatnonzero((s >= left) & (s >= right))
    idx = idx[np.argsort(s[idx])[::-1][:n_peaks]]
    best_s = float(np.max(s))
    best_w = float(w[int(np.argmax(s))])
    lo = w[np.maximum(idx - 1, 0)]
    hi = w[np.minimum(idx + 1, w.size - 1)]
    n_zoom = max(5, int(n_zoom) | 1)
    t = np.linspace(0.0, 1.0, n_zoom)
    for _ in range(200):
        if np.all(hi - lo <= xtol):
            break
        pts = lo[:, None] + (hi - lo)[:, None] * t[None, :]
        vals = sigma_max(f(pts.ravel())).reshape(pts.shape)
        n_eval += pts.size
        if np.any(np.isnan(vals)):
            raise NonFiniteError("frequency response is NaN during refinement")
        j = np.argmax(vals, axis=1)
        rows = np.arange(pts.shape[0])
        k = int(np.argmax(vals[rows, j]))
        if vals[k, j[k]] > best_s:
            best_s, best_w = float(vals[k, j[k]]), float(pts[k, j[k]])
        step = (hi - lo) / (n_zoom - 1)
        c = pts[rows, j]
        lo = np.maximum(c - step, 0.0)
        hi = np.minimum(c + step, np.pi)
    return NormResult(best_s, best_w, n_eval)


def _bilinear(model: StateSpaceModel):
    """Continuous-time ``(Ac, Bc, Cc, Dc)`` with ``Gc(s) = G((1 + s) / (1 - s))``.

    The unit circle maps onto the imaginary axis (``z = -1`` to ``s = inf``), so
    ``||Gc||_Linf = ||G||_Linf``.
    """
    A, B, C, D = model.A, model.B, model.C, model.D
    n = A.shape[0]
    M = np.linalg.solve((A + np.eye(n)).T, np.eye(n)).T  # (A + I)^-1
    Ac = M @ (A - np.eye(n))
    Bc = np.sqrt(2.0) * M @ B
    Cc = np.sqrt(2.0) * C @ M
    Dc = D - C @ M @ B
    return Ac, Bc, Cc, Dc


def hamiltonian_check(model: StateSpaceModel, gamma: float, tol: float = 1e-8) -> bool:
    """Certificate that ``||G||_Linf < gamma`` on the unit circle, without a grid.

    The model is mapped to continuous time by the bilinear transform (:func:`_bilinear`); then
    ``sup_w sigma_max(G) < gamma`` iff ``sigma_max(Dc) < gamma`` and the Hamiltonian

    ``H = [[Ac + Bc R^-1 Dc^T Cc, Bc R^-1 Bc^T], [-Cc^T (I + Dc R^-1 Dc^T) Cc, -(.)^T]]``,
    ``R = gamma^2 I - Dc^T Dc``, has no eigenvalue on the imaginary axis (Boyd et al. 1989;
    valid for stable and unstable models without poles on the circle).

    Parameters
    ----------
    model : StateSpaceModel
        No pole at ``z = -1`` (the transform's singular point).
    gamma : float
        Level to certify (> 0).
    tol : float
        Eigenvalues with ``|Re| < tol * max(1, |lambda|)`` count as imaginary.

    Returns
    -------
    bool
        True if the norm is certified below ``gamma``.

    Examples
    --------
    ``||0.5 / (z - 0.5)||_Linf = 1``:

    >>> from mimoilc import StateSpaceModel
    >>> g = StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0)
    >>> hamiltonian_check(g, 1.01), hamiltonian_check(g, 0.99)
    (True, False)
    """
    if model.n_states == 0:
        return bool(np.linalg.norm(model.D, 2) < gamma)
    Ac, Bc, Cc, Dc = _bilinear(model)
    if np.linalg.norm(Dc, 2) >= gamma:
        return False
    q = Dc.shape[1]
    R = gamma ** 2 * np.eye(q) - Dc.T @ Dc
    Ri = np.linalg.inv(R)
    A1 = Ac + Bc @ Ri @ Dc.T @ Cc
    H = np.block([
        [A1, Bc @ Ri @ Bc.T],
        [-Cc.T @ (np.eye(Dc.shape[0]) + Dc @ Ri @ Dc.T) @ Cc, -A1.T],
    ])
    ev = np.linalg.eigvals(H)
    return not bool(np.any(np.abs(ev.real) < tol * np.maximum(1.0, np.abs(ev))))
