"""Transfer-matrix evaluation ``C (zI - A)^-1 B + D`` at many points, vectorised over the points.

:meth:`mimoilc.core.systems.StateSpaceModel.evaluate` (and so ``freqresp``) delegates here.
Three routes, tried in this order when a model is first evaluated (the form is cached):

1. **Modal**: a well-conditioned eigenvector basis of ``A`` (condition number at most
   :data:`MAX_BASIS_COND`) gives ``C V diag(1/(z - lambda)) V^-1 B``, a sum of first-order
   terms. Above :data:`REFINE_COND` (small models; in :func:`response_entries` and the
   criteria on :data:`REFINE_MIN_POINTS` points or more, above :data:`REFINE_LONG_COND`) the
   residues come from an extended-precision decomposition, so they do not lose the digits the
   condition costs.
2. **Block-modal**: otherwise ``A`` is balanced (exact power-of-two scaling), brought to complex
   Schur form, its eigenvalues are grouped into clusters (equal or within a relative
   :data:`CLUSTER_TOL`), the clusters are made contiguous (LAPACK ``ztrexc``, which moves
   diagonal entries exactly) and decoupled by triangular Sylvester equations (``ztrsyl``). The
   accumulated transformation must again have condition number at most
   :data:`MAX_BASIS_COND`. Each block then has a closed form: a first-order term (one
   eigenvalue); ``r_a, r_b, t r_a r_b`` for a 2x2 block ``[[a, t], [0, b]]``; and for a cluster
   of *exactly* equal eigenvalues ``mu`` (a Jordan structure, e.g. a delay chain at 0) the
   finite sum ``sum_k C N^k B / (z - mu)^(k+1)`` with ``N`` strictly upper triangular
   (nilpotent in floating point: its powers vanish exactly). Larger clusters with unequal
   eigenvalues are solved per point (triangular, size of the cluster).
3. **Schur**: if the guard refuses both, a triangular solve on the complex Schur form
   (:func:`evaluate_schur`, ``O(n^2 q)`` per point, backward stable).

Routes 1 and 2 evaluate as one matrix product ``R(z) W`` per chunk of points, ``R`` holding the
scalar functions (``1/(z - lambda)``, products, powers) and ``W`` the ``p q`` coefficients, so
no temporary of size ``(n_z, n, ...)`` beyond ``R`` is formed. Tests compare every route with a
dense solve per point (``tests/core/test_evaluate_fast.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from scipy.linalg import lapack

from mimoilc.core.extended import extended_modal, extended_split
from mimoilc.core.modal_sum import (  # evaluate_schur, unit_points: re-exported (their old home)
    SumPlan,
    _clusters,
    _one_blas_thread,
    _power_series,
    evaluate_schur,
    evaluate_sum,
    sum_plan,
    unit_points,
)

__all__ = ["MAX_BASIS_COND", "MAX_CHECKED_COND", "CHECK_RTOL", "CLUSTER_TOL", "NEAR_ZERO",
           "REFINE_COND", "REFINE_MAX_STATES", "REFINE_LONG_COND", "REFINE_MIN_POINTS",
           "long_grid_form", "ModalForm", "modal_form", "evaluate_modal",
           "modal_entries", "response_entries", "unit_points", "evaluate_schur"]

#: Largest condition number of the (block-)eigenvector basis the modal routes accept.
MAX_BASIS_COND = 1e6

#: Block-modal forms with a basis condition between :data:`MAX_BASIS_COND` and this are used
#: only after an a posteriori check against the Schur route (:data:`CHECK_RTOL`).
MAX_CHECKED_COND = 1e12

#: Relative agreement with the Schur route that the a posteriori check demands.
CHECK_RTOL = 1e-6

#: Forms (diagonal, or with one near-zero series) with a basis condition above this get extended-
#: precision coefficients (below: at most 4 digits lost; refining a 16-state model costs ~20 ms
#: CPU, and the printer MIMO ZPETC design builds four such models: see REFINE_LONG_COND).
REFINE_COND = 1e4

#: On grids of at least :data:`REFINE_MIN_POINTS` points (evaluating them costs about what
#: refining does), forms with a basis condition above this are refined too (:func:`long_grid_form`).
REFINE_LONG_COND = 10.0

#: See :data:`REFINE_LONG_COND`.
REFINE_MIN_POINTS = 20_000

#: Largest state dimension refined (the extended-precision decomposition costs ~n^3).
REFINE_MAX_STATES = 24

#: Eigenvalues closer than this (relative to ``max(1, |lambda|)``) form one cluster.
CLUSTER_TOL = 1e-5

#: Eigenvalues within this radius form one cluster summed as a series in ``1/z``.
NEAR_ZERO = 0.02


@dataclass
class ModalForm:
    """Sum-of-terms form of a transfer matrix (see the module docstring).

    Attributes
    ----------
    lam : ndarray, shape (n1,)
        Simple poles: the columns ``1 / (z - lam_i)`` of ``R``.
    pairs : ndarray of int, shape (n2, 2)
        Indices ``(i, j)`` into ``lam``: columns ``1 / ((z - lam_i)(z - lam_j))``.
    powers : list of (complex, int)
        ``(mu, K)``: columns ``(z - mu)^-k``, ``k = 1..K``.
    W : ndarray, shape (n1 + n2 + sum K, p q)
        Coefficients of the columns, in the order above.
    solves : list of (T, B, C)
        Blocks evaluated by a triangular solve per point.
    cond : float
        Condition number of the basis transformation (``1`` for unitary).
    series : list of (int, T, B, C)
        Power sums that truncate a convergent series (a cluster near 0 that is not
        nilpotent): index into ``powers`` and the cluster's triangular block. The series holds
        on and outside the unit circle; points inside use the block's triangular solve.

    Examples
    --------
    >>> import numpy as np
    >>> A, B = np.array([[0.5, 0.1], [0.0, 0.2]]), np.array([[1.0], [0.5]])
    >>> C, D = np.array([[1.0, 0.0]]), np.zeros((1, 1))
    >>> form = modal_form(A, B, C)
    >>> isinstance(form, ModalForm), sorted(form.lam.real.round(6).tolist())   # the poles of A
    (True, [0.2, 0.5])
    """

    lam: np.ndarray
    pairs: np.ndarray
    powers: list
    W: np.ndarray
    solves: list = field(default_factory=list)
    cond: float = 1.0
    series: list = field(default_factory=list)

    def __iter__(self):
        """Unpacks to itself alone: ``evaluate_modal(*form, D, z)`` (the tuple-era call) works."""
        return iter((self,))

    @property
    def n_columns(self) -> int:
        """Columns of ``R`` (scalar functions evaluated per point)."""
        return self.W.shape[0]


def _residues(CV: np.ndarray, VB: np.ndarray) -> np.ndarray:
    """Rank-one coefficient rows ``CV[:, i] VB[i, :]``, flattened to ``(n, p q)``."""
    return (CV.T[:, :, None] * VB[:, None, :]).reshape(CV.shape[1], -1)


def modal_form(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> ModalForm | None:
    """The modal or block-modal form of ``(A, B, C)``, or ``None`` (use the Schur route).

    Parameters
    ----------
    A, B, C : ndarray, shapes (n, n), (n, q), (p, n)
        Real state-space matrices, ``n >= 1``.

    Returns
    -------
    ModalForm or None
        ``None`` when no basis with condition number at most :data:`MAX_BASIS_COND` was
        found.

    Examples
    --------
    >>> import numpy as np
    >>> A, B = np.array([[0.5, 0.1], [0.0, 0.2]]), np.array([[1.0], [0.5]])
    >>> C, D = np.array([[1.0, 0.0]]), np.zeros((1, 1))
    >>> modal_form(A, B, C).lam.shape   # two distinct poles: diagonal form
    (2,)
    """
    form = None
    try:
        lam, V = np.linalg.eig(A)
        c = np.linalg.cond(V)
        if c <= MAX_BASIS_COND:
            VB = np.linalg.solve(V, B.astype(complex))
            form = ModalForm(lam, np.zeros((0, 2), dtype=int), [], _residues(C @ V, VB), [],
                             float(c))
    except np.linalg.LinAlgError:
        pass
    if form is None:
        try:
            form = _block_modal_form(A, B, C)
        except (np.linalg.LinAlgError, ValueError):
            return None
    if form is not None and A.shape[0] <= REFINE_MAX_STATES:
        try:
            form = _extended(form, A, B, C)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):  # the double form stands
            pass
    return form


def long_grid_form(model, n_points: int) -> ModalForm | None:
    """``model``'s (block-)modal form for an evaluation at ``n_points`` points.

    On at least :data:`REFINE_MIN_POINTS` points a small form with basis condition between
    :data:`REFINE_LONG_COND` and :data:`REFINE_COND` gets extended-precision coefficients (as
    above :data:`REFINE_COND` always; computed once and cached on the form; the double form if
    the refinement fails or disagrees). Shorter grids keep the double form, so a value does
    not depend on what was evaluated before.

    Parameters
    ----------
    model : StateSpaceModel
    n_points : int

    Returns
    -------
    ModalForm or None

    Examples
    --------
    >>> from mimoilc import StateSpaceModel
    >>> m = StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0)
    >>> long_grid_form(m, 10**5) is m._modal   # basis condition 1: nothing to refine
    True
    """
    form = model._modal
    if (form is None or n_points < REFINE_MIN_POINTS or model.n_states > REFINE_MAX_STATES
            or not REFINE_LONG_COND < form.cond <= REFINE_COND):
        return form
    better = form.__dict__.get("_long_grid")
    if better is None:
        try:
            better = _extended(form, model.A, model.B, model.C, REFINE_LONG_COND)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            better = form
        form.__dict__["_long_grid"] = better
    return better


def _extended(form: ModalForm, A, B, C, threshold: float | None = None) -> ModalForm:
    """``form`` with extended-precision coefficients (:mod:`mimoilc.core.extended`) for simple
    modes (basis condition above :data:`REFINE_COND`) or simple modes plus one near-zero series
    (its block kept for points inside the circle), if they agree with ``form``; else ``form``."""
    threshold = REFINE_COND if threshold is None else threshold
    simple = not form.pairs.size and not form.solves
    if simple and not form.powers and form.cond > threshold:
        ext = extended_modal(A, B, C)
        if ext is None:
            return form
        better = ModalForm(ext[0], form.pairs, [], ext[1], [], form.cond)
        rtol = 1e3 * np.finfo(float).eps * form.cond
    elif simple and len(form.series) == 1 and len(form.powers) == 1 and form.cond > threshold:
        ext = extended_split(A, B, C, NEAR_ZERO, max_terms=4 * A.shape[0] + 16)
        if ext is None or ext[0].size != form.lam.size:
            return form
        lam, W, Ms = ext
        better = ModalForm(lam, form.pairs, [(0j, len(Ms))], np.vstack([W, Ms]), [],
                           form.cond, [(0,) + tuple(form.series[0][1:])])
        rtol = CHECK_RTOL
    else:
        return form
    return better if _agree(better, form, rtol) else form


def _agree(better: ModalForm, form: ModalForm, rtol: float) -> bool:
    """The two forms agree on the unit circle (32 points and the poles' angles) to ``rtol``
    of the largest response there."""
    z = np.exp(1j * np.unique(np.r_[np.linspace(0.0, np.pi, 32), np.abs(np.angle(better.lam))]))
    D0 = np.zeros((1, better.W.shape[1]))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        a, b = evaluate_modal(better, D0, z, unit=True), evaluate_modal(form, D0, z, unit=True)
    return bool(np.all(np.isfinite(a))
                and np.abs(a - b).max() <= rtol * max(np.abs(a).max(), np.finfo(float).tiny))


def _block_modal_form(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> ModalForm | None:
    n = A.shape[0]
    # with permute=False scipy casts LAPACK's unused permutation output to int, which can warn
    # "invalid value encountered in cast"; only the scaling is used here
    with np.errstate(invalid="ignore"):
        Ab, (s, _) = scipy.linalg.matrix_balance(A, permute=False, scale=True, separate=True)
    T, Z = scipy.linalg.schur(Ab.astype(complex), output="complex")
    groups = _clusters(np.diag(T), CLUSTER_TOL)
    # eigenvalues near an exact zero cluster (a delay chain) join it: decoupling them from a
    # long nilpotent chain is ill-conditioned (its resolvent at lambda grows as lambda^-m)
    zero = [k for k, g in enumerate(groups) if g.size > 1 and np.all(np.diag(T)[g] == 0)]
    if zero:
        near = [k for k, g in enumerate(groups)
                if k != zero[0] and np.abs(np.diag(T)[g]).max() <= NEAR_ZERO]
        if near:
            merged = np.concatenate([groups[zero[0]]] + [groups[k] for k in near])
            groups = [g for k, g in enumerate(groups) if k not in near and k != zero[0]]
            groups.append(merged)
    else:
        # no exact zero cluster, but several eigenvalues near 0 (e.g. a balanced truncation of
        # an FIR part): one cluster, summed as a series in 1/z (decoupled one by one they give
        # an ill-conditioned basis)
        near = [k for k, g in enumerate(groups) if np.abs(np.diag(T)[g]).max() <= NEAR_ZERO]
        if sum(groups[k].size for k in near) > 1:
            merged = np.concatenate([groups[k] for k in near])
            groups = [g for k, g in enumerate(groups) if k not in near]
            groups.append(merged)
    order = np.concatenate(groups)
    cur = list(range(n))
    for j, lab in enumerate(order):  # make every cluster contiguous (exact diagonal moves)
        i = cur.index(lab)
        if i != j:
            T, Z, info = lapack.ztrexc(T, Z, i + 1, j + 1)
            if info != 0:
                return None
            cur.insert(j, cur.pop(i))
    Bt = Z.conj().T @ (B / s[:, None])
    Ct = (C * s[None, :]) @ Z
    S = np.eye(n, dtype=complex)
    bounds = np.cumsum([0] + [g.size for g in groups])
    for a, b in zip(bounds[:-2], bounds[1:-1]):  # decouple block [a, b) from [b, n)
        X, scale, info = lapack.ztrsyl(T[a:b, a:b], T[b:, b:], -T[a:b, b:], isgn=-1)
        if info < 0 or not scale > 0:
            return None
        X = X / scale
        if not np.all(np.isfinite(X)):
            return None
        Bt[a:b] -= X @ Bt[b:]
        Ct[:, b:] += Ct[:, a:b] @ X
        S[:, b:] += S[:, a:b] @ X
        T[a:b, b:] = 0.0
    cond = float(np.linalg.cond(S))
    if not cond <= MAX_CHECKED_COND:
        return None
    lam, res, pairs, pair_w, powers, pow_w, solves, series = [], [], [], [], [], [], [], []
    for a, b in zip(bounds[:-1], bounds[1:]):
        Tb, Bb, Cb = T[a:b, a:b], Bt[a:b], Ct[:, a:b]
        d = np.diag(Tb)
        m = b - a
        if m == 1 or (m == 2 and d[0] != d[1]):
            k = len(lam)
            lam.extend(d)
            res.extend(_residues(Cb, Bb))
            if m == 2:
                pairs.append((k, k + 1))
                pair_w.append(Tb[0, 1] * np.outer(Cb[:, 0], Bb[1]).ravel())
        elif np.all(d == d[0]) or np.abs(d).max() <= NEAR_ZERO:
            mu = d[0] if np.all(d == d[0]) else 0.0
            N = Tb - mu * np.eye(m)
            Ms = _power_series(N, Bb, Cb)
            if Ms is None:
                return None
            if Ms:
                if np.any(np.tril(N)):  # a truncated series: valid for |z - mu| >= 1 only
                    series.append((len(powers), Tb.copy(), Bb.copy(), Cb.copy()))
                powers.append((complex(mu), len(Ms)))
                pow_w.extend(Ms)
        else:
            solves.append((Tb.copy(), Bb.copy(), Cb.copy()))
    pq = B.shape[1] * C.shape[0]
    W = np.array(res + pair_w + pow_w, dtype=complex).reshape(-1, pq)
    form = ModalForm(np.array(lam, dtype=complex), np.array(pairs, dtype=int).reshape(-1, 2),
                     powers, W, solves, cond, series)
    if cond > MAX_BASIS_COND and not _agrees_with_schur(form, A, B, C):
        return None
    return form


def _agrees_with_schur(form: ModalForm, A: np.ndarray, B: np.ndarray, C: np.ndarray) -> bool:
    """A posteriori check of a form whose basis condition exceeds :data:`MAX_BASIS_COND`:
    on the unit circle (64 uniform points plus the angles of the poles, where the response
    peaks) it must agree with the backward-stable Schur route to :data:`CHECK_RTOL` of the
    largest response there."""
    lam = np.linalg.eigvals(A)
    w = np.unique(np.r_[np.linspace(0.0, np.pi, 64), np.abs(np.angle(lam))])
    z = np.exp(1j * w)
    T, Z = scipy.linalg.schur(A.astype(complex), output="complex")
    D0 = np.zeros((C.shape[0], B.shape[1]))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ref = evaluate_schur(T, Z.conj().T @ B, C @ Z, D0, z)
        got = evaluate_modal(form, D0, z)
    ok = np.all(np.isfinite(ref), axis=(1, 2))
    if not np.any(ok):
        return False
    scale = np.abs(ref[ok]).max()
    return bool(np.all(np.isfinite(got[ok]))
                and np.abs(got[ok] - ref[ok]).max() <= CHECK_RTOL * scale)


def _plan(form: ModalForm, inside: bool = False) -> SumPlan:
    """The form's :class:`~mimoilc.core.modal_sum.SumPlan` (cached; ``inside``: no series)."""
    name = "_sum_plan_inside" if inside else "_sum_plan"
    key = (id(form.W), form.W.shape)
    cached = form.__dict__.get(name)
    if cached is None or cached[0] != key:
        cached = (key, sum_plan(form, {i for i, *_ in form.series} if inside else set()))
        form.__dict__[name] = cached
    return cached[1]


def modal_entries(form: ModalForm, D: np.ndarray, z: np.ndarray,
                  unit: bool = False) -> np.ndarray:
    """``C (zI - A)^-1 B + D`` entry by entry, shape ``(p q, n_z)``.

    Row ``i q + j`` is entry ``(i, j)``; each row is contiguous over the points.

    Parameters
    ----------
    form : ModalForm
    D : ndarray, shape (p, q)
    z : ndarray of complex, shape (n_z,)
    unit : bool
        True when every ``|z| = 1`` (e.g. :func:`unit_points`).

    Returns
    -------
    ndarray of complex, shape (p q, n_z)

    Examples
    --------
    >>> import numpy as np
    >>> A, B = np.array([[0.5, 0.1], [0.0, 0.2]]), np.eye(2)
    >>> C, D = np.eye(2), np.zeros((2, 2))
    >>> z = np.exp(1j * np.array([0.0, 0.5]))
    >>> H = modal_entries(modal_form(A, B, C), D, z, unit=True)
    >>> ref = np.array([np.linalg.solve(zk * np.eye(2) - A, B) for zk in z])
    >>> H.shape, bool(np.allclose(H.T.reshape(2, 2, 2), ref))
    ((4, 2), True)
    """
    p, q = D.shape
    z = np.asarray(z, dtype=complex).ravel()
    d = np.asarray(D).ravel()
    with _one_blas_thread():
        out = evaluate_sum(_plan(form), d, z, unit)
        inside = np.flatnonzero(np.abs(z) < 1.0) if form.series and not unit else []
        if len(inside):  # truncated series do not hold there: the clusters' solves instead
            zi = z[inside]
            part = evaluate_sum(_plan(form, inside=True), d, zi, False)
            for _, Tb, Bb, Cb in form.series:
                part += evaluate_schur(Tb, Bb, Cb, np.zeros((p, q)), zi).reshape(
                    zi.size, p * q).T
            out[:, inside] = part
    for Tb, Bb, Cb in form.solves:
        out += evaluate_schur(Tb, Bb, Cb, np.zeros((p, q)), z).reshape(z.size, p * q).T
    return out


def evaluate_modal(form: ModalForm, D: np.ndarray, z: np.ndarray,
                   unit: bool = False) -> np.ndarray:
    """``C (zI - A)^-1 B + D`` at the points ``z`` from a :class:`ModalForm`, ``(n_z, p, q)``.

    :func:`modal_entries` viewed with the points on the first axis.

    Parameters
    ----------
    form : ModalForm
        From :func:`modal_form`.
    D : ndarray, shape (p, q)
    z : ndarray of complex, shape (n_z,)
    unit : bool
        True when every ``|z| = 1`` (a frequency response): ``1/z`` is ``conj(z)``.

    Returns
    -------
    ndarray of complex, shape (n_z, p, q)

    Examples
    --------
    >>> import numpy as np
    >>> A, B = np.array([[0.5, 0.1], [0.0, 0.2]]), np.array([[1.0], [0.5]])
    >>> C, D = np.array([[1.0, 0.0]]), np.zeros((1, 1))
    >>> z = np.exp(1j * np.array([0.0, 0.5]))
    >>> H = evaluate_modal(modal_form(A, B, C), D, z)
    >>> ref = [C @ np.linalg.solve(zk * np.eye(2) - A, B) + D for zk in z]
    >>> H.shape, bool(np.allclose(H, ref))
    ((2, 1, 1), True)
    """
    p, q = D.shape
    out = modal_entries(form, D, z, unit)
    return out.T.reshape(out.shape[1], p, q)


def response_entries(model, z: np.ndarray, unit: bool = False) -> np.ndarray:
    """Entries ``(p q, n_z)`` of a state-space model's response at ``z``.

    The route of :meth:`~mimoilc.core.systems.StateSpaceModel.evaluate`, the layout of
    :func:`modal_entries`.

    Parameters
    ----------
    model : StateSpaceModel
    z : ndarray of complex, shape (n_z,)
    unit : bool
        True when every ``|z| = 1``.

    Returns
    -------
    ndarray of complex, shape (p q, n_z)

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc import StateSpaceModel
    >>> P = StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3)   # 0.5 / (z - 0.5): DC gain 1
    >>> response_entries(P, np.array([1.0 + 0j, -1.0 + 0j]), unit=True).round(12)
    array([[ 1.        +0.j, -0.33333333+0.j]])
    """
    z = np.asarray(z, dtype=complex).ravel()
    p, q = model.D.shape
    if model.n_states == 0:
        return np.repeat(model.D.astype(complex).reshape(p * q, 1), z.size, axis=1)
    form = long_grid_form(model, z.size)
    if form is not None:
        return modal_entries(form, model.D, z, unit)
    return evaluate_schur(*model._schur, model.D, z).reshape(z.size, p * q).T
