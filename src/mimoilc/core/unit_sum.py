"""Modal sums on the unit circle without complex division, fused with E3's loop (E3, E8).

On ``z = e^{jw} = c + j s`` a first-order term is ``1/(z - lambda) = (x - j y) / d`` with
``x = c - Re lambda``, ``y = s - Im lambda`` and ``d = x^2 + y^2`` formed from the differences
(never as ``1 + |lambda|^2 - 2 Re(z conj lambda)``, which cancels for lightly damped poles):
real operations on contiguous rows instead of numpy's complex reciprocal. Exact conjugate
pairs share ``x`` and ``x^2``, real modes share ``s^2``. A :class:`UnitPlan` is a
:class:`~mimoilc.core.modal_sum.SumPlan` laid out for that (products of two modes and powers
in ``1/z = conj(z)`` by complex products, ``D`` as a row of ones), so each chunk of a few
thousand frequencies is elementwise work in cache and one matrix product.

:func:`loop_sigma_unit` evaluates ``|q_c|^2 sigma_max(I - z^p Lbar SP)`` chunk by chunk from
one ``cos w, sin w``; since ``|z^p| = 1``, ``sigma_max(I - z^p X) = sigma_max(X - conj(z)^p
I)``, so the preview changes the diagonal only; for 2x2 loops the closed-form ``sigma_max``
is applied in place, other shapes go to :func:`~mimoilc.core.linalg.loop_sigma_entries`.
:func:`loop_sigma_models` is the criteria's entry (``None`` where it does not apply).
Tests: ``tests/core/test_unit_sum.py`` (direct solves per frequency, python-control, 128-bit
ball arithmetic).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mimoilc._validate import check_same_ts
from mimoilc.core.evaluate import _plan, long_grid_form
from mimoilc.core.filters import PreviewFilter, ZeroPhaseFilter
from mimoilc.core.linalg import default_grid, loop_sigma_entries
from mimoilc.core.modal_sum import SumPlan, _one_blas_thread
from mimoilc.core.systems import StateSpaceModel

__all__ = ["UnitPlan", "unit_plan", "unit_plan_of", "loop_sigma_unit",
           "loop_sigma_models", "CHUNK"]

#: Frequencies per chunk of the fused evaluation.
CHUNK = 2048


@dataclass
class UnitPlan:
    """A :class:`~mimoilc.core.modal_sum.SumPlan` and ``D`` laid out for the unit circle.

    Attributes
    ----------
    a, b : ndarray of float, shape (m,)
        Real and imaginary parts of the simple modes, in the order: the factors of the
        products (``2 n_pairs``, as in the sum plan), other modes without an exact partner,
        ``n_conj`` modes with ``b > 0`` and then their exact conjugates (same order), and
        ``n_real`` modes with ``b = 0``.
    n_pairs : int
        Products ``1 / ((z - a)(z - b))`` of the first ``2 n_pairs`` modes.
    n_conj, n_real : int
        Exact conjugate pairs and real modes (they share work: ``Re z - a``, ``(Im z)^2``).
    powers : list of (complex, int)
        ``(mu, K)``: the functions ``(z - mu)^-k``, ``k = 1..K``.
    W : ndarray of complex, shape (p q, n_functions + 1)
        Coefficients of the functions (simple modes, products, powers), then ``D`` (row
        ``i q + j`` is entry ``(i, j)``).

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.core.evaluate import ModalForm
    >>> from mimoilc.core.modal_sum import sum_plan
    >>> form = ModalForm(np.array([0.5 + 0.1j, 0.5 - 0.1j, 0.2]), np.zeros((0, 2), int), [],
    ...                  np.array([[1.0 + 1j], [1.0 - 1j], [2.0]]))
    >>> up = unit_plan(sum_plan(form), np.array([3.0]))
    >>> up.n_conj, up.n_real, up.W.tolist()   # residues (pair, real), then D
    (1, 1, [[(1+1j), (1-1j), (2+0j), (3+0j)]])
    """

    a: np.ndarray
    b: np.ndarray
    n_pairs: int
    n_conj: int
    n_real: int
    powers: list
    W: np.ndarray

    @property
    def n_functions(self) -> int:
        """Scalar functions per point."""
        return self.W.shape[1] - 1

    @property
    def n_entries(self) -> int:  # p q
        return self.W.shape[0]


def _mode_order(lam: np.ndarray, first: int):
    """Indices of ``lam[first:]`` (offset by ``first``) as (others, upper, lower, real): exact
    conjugate partners (equal real parts, opposite imaginary parts) and exactly real modes."""
    rest = list(range(first, lam.size))
    real = [i for i in rest if lam[i].imag == 0]
    lower = {}
    for i in rest:
        if lam[i].imag < 0:
            lower.setdefault(complex(np.conj(lam[i])), []).append(i)
    upper, low = [], []
    for i in rest:
        if lam[i].imag > 0 and lower.get(complex(lam[i])):
            upper.append(i)
            low.append(lower[complex(lam[i])].pop())
    used = set(real) | set(upper) | set(low)
    return [i for i in rest if i not in used], upper, low, real


def unit_plan(plan: SumPlan, d: np.ndarray) -> UnitPlan:
    """The :class:`UnitPlan` of a sum plan and its constant term ``d`` (``D`` row by row).

    Parameters
    ----------
    plan : SumPlan
    d : ndarray, shape (p q,)

    Returns
    -------
    UnitPlan

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.core.evaluate import ModalForm
    >>> from mimoilc.core.modal_sum import sum_plan
    >>> form = ModalForm(np.array([0.5]), np.zeros((0, 2), int), [(0j, 2)],
    ...                  np.array([[2.0], [1.0], [0.5]]))     # 2/(z-0.5) + 1/z + 0.5/z^2
    >>> up = unit_plan(sum_plan(form), np.zeros(1))
    >>> up.a.tolist(), up.powers, up.n_functions
    ([0.5], [(0j, 2)], 3)
    """
    d = np.asarray(d, dtype=complex).ravel()
    kc = plan.Wc.shape[1]
    n_pc = sum(K for _, K in plan.powers_c)
    n1c, n1r = plan.lam_c.size, plan.lam_r.size
    lam = np.concatenate([plan.lam_c, plan.lam_r.astype(complex)])
    Wsimple = np.concatenate([plan.Wc[:, :n1c], plan.Wr[:, :n1r]], axis=1).astype(complex)
    others, upper, lower, real = _mode_order(lam, 2 * plan.n_pairs)
    order = list(range(2 * plan.n_pairs)) + others + upper + lower + real
    W = np.concatenate([Wsimple[:, order], plan.Wc[:, n1c:n1c + plan.n_pairs],
                        plan.Wc[:, kc - n_pc:], plan.Wr[:, n1r:], d[:, None]], axis=1)
    lam = lam[order]
    b = lam.imag.copy()
    b[len(order) - len(real):] = 0.0
    return UnitPlan(np.ascontiguousarray(lam.real), b, plan.n_pairs, len(upper), len(real),
                    list(plan.powers_c) + list(plan.powers_r),
                    np.ascontiguousarray(W, dtype=complex))


def unit_plan_of(model, n_points: int = 0) -> UnitPlan | None:
    """The :class:`UnitPlan` of a model's (block-)modal form, cached on the form.

    ``None`` when the model has no such form or has blocks solved per point.

    Parameters
    ----------
    model : StateSpaceModel
    n_points : int
        Points to be evaluated: the form is :func:`~mimoilc.core.evaluate.long_grid_form`'s.

    Returns
    -------
    UnitPlan or None

    Examples
    --------
    >>> from mimoilc import StateSpaceModel
    >>> up = unit_plan_of(StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0))
    >>> up.a.tolist(), up.n_entries
    ([0.5], 1)
    """
    d = np.asarray(model.D, dtype=complex).ravel()
    if model.n_states == 0:
        e = np.zeros(0)
        return UnitPlan(e, e, 0, 0, 0, [], d[:, None].copy())
    form = long_grid_form(model, n_points)
    if form is None or form.solves:
        return None
    plan = _plan(form)
    cached = form.__dict__.get("_unit_plan")
    if cached is None or cached[0] is not plan:
        cached = (plan, unit_plan(plan, d))
        form.__dict__["_unit_plan"] = cached
    return cached[1]


class _Work:
    """Work arrays of one chunk size for :func:`_basis`."""

    def __init__(self, up: UnitPlan, m: int):
        self.Phi = np.empty((up.W.shape[1], m), dtype=complex)
        self.real = np.empty((4, max(up.a.size, 1), m))


def _simple(a, b, c, s, out, x, y, t):
    """``out = 1/(z - (a + j b))`` for every mode (rows) and point (columns) at
    ``z = c + j s``: ``conj(z - lambda) / d`` with ``d = (c - a)^2 + (s - b)^2`` from the
    differences (``x, y, t``: real work arrays of ``out``'s shape)."""
    np.subtract(c, a[:, None], out=x)
    np.subtract(b[:, None], s, out=y)
    np.multiply(x, x, out=t)
    x2 = out.real  # scratch
    np.multiply(y, y, out=x2)
    t += x2
    np.divide(x, t, out=out.real)
    np.divide(y, t, out=out.imag)


def _conjugate(a, b, c, s, up_out, lo_out, work):
    """:func:`_simple` for the modes ``a + j b`` and ``a - j b`` at once: ``c - a`` and its
    square are shared."""
    x, t, y, d = work
    np.subtract(c, a[:, None], out=x)
    np.multiply(x, x, out=t)
    for sign, out in ((1.0, up_out), (-1.0, lo_out)):
        np.subtract(sign * b[:, None], s, out=y)
        np.multiply(y, y, out=d)
        d += t
        np.divide(x, d, out=out.real)
        np.divide(y, d, out=out.imag)


def _real_modes(a, c, s2, ns, out, x, t):
    """:func:`_simple` for real modes (``s2 = s^2``, ``ns = -s`` shared)."""
    np.subtract(c, a[:, None], out=x)
    np.multiply(x, x, out=t)
    t += s2
    np.divide(x, t, out=out.real)
    np.divide(ns, t, out=out.imag)


def _basis(up: UnitPlan, c: np.ndarray, s: np.ndarray, zc: np.ndarray, work: _Work,
           s2: np.ndarray):
    """The functions at ``z = c + j s`` (``zc = conj(z) = c - j s``, ``s2 = s^2``) and a row of
    ones, shape ``(n_functions + 1, m)`` (a view into ``work``)."""
    m = c.size
    Phi = work.Phi[:, :m]
    nf = up.n_functions
    Phi[nf] = 1.0
    m1 = up.a.size
    n_gen = m1 - 2 * up.n_conj - up.n_real
    R = work.real[:, :, :m]
    if n_gen:
        _simple(up.a[:n_gen], up.b[:n_gen], c, s, Phi[:n_gen], *R[:3, :n_gen])
    k = n_gen
    if up.n_conj:
        kp = up.n_conj
        _conjugate(up.a[k:k + kp], up.b[k:k + kp], c, s, Phi[k:k + kp],
                   Phi[k + kp:k + 2 * kp], R[:, :kp])
        k += 2 * kp
    if up.n_real:
        _real_modes(up.a[k:m1], c, s2, zc.imag, Phi[k:m1], *R[:2, :up.n_real])
    k = m1
    npair = up.n_pairs
    if npair:
        np.multiply(Phi[:npair], Phi[npair:2 * npair], out=Phi[k:k + npair])
        k += npair
    for mu, K in up.powers:
        if mu == 0:  # 1/z = conj(z) on the circle
            Phi[k] = zc
        else:
            _simple(np.array([mu.real]), np.array([mu.imag]), c, s, Phi[k:k + 1],
                    *R[:3, :1])
        for j in range(k + 1, k + K):
            np.multiply(Phi[j - 1], Phi[k], out=Phi[j])
        k += K
    return Phi


def _points(c, s):  # conj(z) (complex) and s^2 for a chunk
    zc = np.empty(c.size, dtype=complex)
    zc.real = c
    np.negative(s, out=zc.imag)
    return zc, s * s


def _unit_entries(up: UnitPlan, w: np.ndarray, chunk: int = CHUNK) -> np.ndarray:
    """``C (zI - A)^-1 B + D`` entry by entry at ``z = e^{jw}``, ``(p q, n)`` (complex): the
    plan alone, what the tests compare with dense solves."""
    w = np.ascontiguousarray(w, dtype=float).ravel()
    out = np.empty((up.W.shape[0], w.size), dtype=complex)
    work = _Work(up, min(chunk, w.size))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"), _one_blas_thread():
        for s0 in range(0, w.size, chunk):
            ww = w[s0:s0 + chunk]
            c, s = np.cos(ww), np.sin(ww)
            zc, s2 = _points(c, s)
            out[:, s0:s0 + ww.size] = up.W @ _basis(up, c, s, zc, work, s2)
    return out


def _power(z: np.ndarray, k: int) -> np.ndarray:
    """``z^k`` for ``|z| = 1``: repeated products for small ``|k|`` (a few ulps), else
    ``e^{j k w}`` from the angle (as the criteria's preview)."""
    if k < 0:
        return np.conj(_power(z, -k))
    if k == 0:
        return np.ones(z.size, dtype=complex)
    if k <= 8:
        out = z.copy()
        for _ in range(k - 1):
            out *= z
        return out
    ang = k * np.angle(z)
    out = np.empty(z.size, dtype=complex)
    np.cos(ang, out=out.real)
    np.sin(ang, out=out.imag)
    return out


def loop_sigma_unit(sp_plan: UnitPlan, lbar_plan: UnitPlan, shape: tuple[int, int],
                    preview: int, Q, w: np.ndarray, chunk: int = CHUNK) -> np.ndarray:
    """``|q_c|^2 sigma_max(I - z^p Lbar SP)`` on ``z = e^{jw}`` (E3; E8 without ``Q``), fused.

    ``SP``, ``L = z^p Lbar``, ``|q_c|^2`` and the loop (the closed forms of
    :func:`mimoilc.core.linalg.loop_sigma_entries`) are evaluated chunk by chunk from one
    ``cos w``, ``sin w`` (see the module docstring), so no temporary grows with the grid.

    Parameters
    ----------
    sp_plan, lbar_plan : UnitPlan
        Of ``SP`` (``p x q``) and ``Lbar`` (``q x p``).
    shape : (int, int)
        ``(p, q)``.
    preview : int
        ``p`` of ``L = z^p Lbar``.
    Q : ZeroPhaseFilter or None
        ``Q = q I`` (its :meth:`~mimoilc.core.filters.ZeroPhaseFilter.gain_on_circle`);
        ``None`` for ``Q = I``.
    w : ndarray of float, shape (n,)
        Frequencies [rad/sample].
    chunk : int
        Frequencies per chunk.

    Returns
    -------
    ndarray of float, shape (n,)

    Examples
    --------
    ``SP = 0.5 / (z - 0.5)`` and its exact inverse ``L = z (2 - z^-1)``: E3 is 0 up to
    rounding.

    >>> import numpy as np
    >>> from mimoilc import StateSpaceModel
    >>> sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0)
    >>> lbar = StateSpaceModel([[0.0]], [[1.0]], [[-1.0]], [[2.0]], 1.0)   # 2 - z^-1
    >>> plans = [unit_plan_of(m) for m in (sp, lbar)]
    >>> bool(loop_sigma_unit(*plans, (1, 1), 1, None, np.linspace(0, np.pi, 5)).max() < 1e-15)
    True
    """
    w = np.ascontiguousarray(w, dtype=float).ravel()
    out = np.empty(w.size)
    m0 = min(chunk, w.size)
    work_sp, work_l = _Work(sp_plan, m0), _Work(lbar_plan, m0)
    G = np.empty((sp_plan.n_entries, m0), dtype=complex)
    Le = np.empty((lbar_plan.n_entries, m0), dtype=complex)
    loop = np.empty((2, 4, m0), dtype=complex)
    C, S = np.cos(w), np.sin(w)
    gain = None
    if Q is not None:  # one call over the grid (its per-call set-up is not per chunk)
        z = np.empty(w.size, dtype=complex)
        z.real, z.imag = C, S
        gain = Q.gain_on_circle(z)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"), _one_blas_thread():
        for s0 in range(0, w.size, chunk):
            c, s = C[s0:s0 + chunk], S[s0:s0 + chunk]
            m = c.size
            zc, s2 = _points(c, s)
            z = np.conj(zc)
            g, le = G[:, :m], Le[:, :m]
            np.matmul(sp_plan.W, _basis(sp_plan, c, s, zc, work_sp, s2), out=g)
            np.matmul(lbar_plan.W, _basis(lbar_plan, c, s, zc, work_l, s2), out=le)
            if shape == (2, 2):
                out[s0:s0 + m] = _sigma_2x2(le, g, _power(zc, preview), loop)
                if gain is not None:
                    out[s0:s0 + m] *= gain[s0:s0 + m]
                continue
            if preview:
                le *= _power(z, preview)
            out[s0:s0 + m] = loop_sigma_entries(None if gain is None else gain[s0:s0 + m],
                                                le, g, shape)
    return out


def _sigma_2x2(le: np.ndarray, g: np.ndarray, zcp: np.ndarray, work: np.ndarray) -> np.ndarray:
    """``sigma_max(I - z^p Lbar SP) = sigma_max(Lbar SP - conj(z)^p I)`` per point from the
    entry rows (``zcp = conj(z)^p``), closed form; points whose squares would overflow or
    lose digits (entries beyond ``1e+-100``) by the SVD."""
    m = g.shape[1]
    M, T = work[0, :, :m], work[1, :, :m]
    L, G = le.reshape(2, 2, m), g.reshape(2, 2, m)
    np.multiply(L[:, 0:1], G[0:1], out=M.reshape(2, 2, m))
    np.multiply(L[:, 1:2], G[1:2], out=T.reshape(2, 2, m))
    M += T
    M[0] -= zcp
    M[3] -= zcp
    V = T.view(float)
    np.multiply(M.view(float), M.view(float), out=V)
    N = V[:, 0::2] + V[:, 1::2]  # |m_ij|^2
    r1 = N[0] + N[1]
    r2 = N[2] + N[3]
    C = np.conj(M[2:4], out=T[:2])
    C *= M[:2]
    x = C[0] + C[1]  # m00 conj(m10) + m01 conj(m11)
    xv = x.view(float)
    xv *= xv
    ax = xv[0::2] + xv[1::2]
    ax *= 4.0
    tot = r1 + r2
    hi, lo = tot.max(), tot.min()
    bad = None
    if not (hi <= 1e200 and lo >= 1e-200):  # also NaN: find the points
        bad = ~((tot <= 1e200) & ((tot >= 1e-200) | (tot == 0)))
        bad &= np.all(np.isfinite(M), axis=0)
    r1 -= r2
    r1 *= r1
    r1 += ax
    np.sqrt(r1, out=r1)
    tot += r1
    tot *= 0.5
    out = np.sqrt(tot, out=tot)
    if bad is not None and np.any(bad):
        X = M[:, bad].T.reshape(-1, 2, 2)
        out[bad] = np.linalg.svd(X, compute_uv=False)[:, 0]
    return out


def _plain_grid(w) -> np.ndarray | None:
    """``w`` as a float grid if it is plainly valid for a criterion (1-D, at least 2 finite
    points in ``[0, pi]``), else ``None`` (the general route raises the error)."""
    if w is None:
        return default_grid()
    w = np.asarray(w)
    if w.dtype.kind not in "iuf" or w.ndim != 1 or w.size < 2:
        return None
    w = w.astype(float)
    if not (np.all(np.isfinite(w)) and w.min() >= 0 and w.max() <= np.pi * (1 + 1e-12)):
        return None
    return w


def loop_sigma_models(sp, L, Q, w):
    """E3 of models (E8's ``sigma_max(I - L SP)`` with ``Q = None``) by :func:`loop_sigma_unit`.

    ``Q`` is a scalar :class:`~mimoilc.core.filters.ZeroPhaseFilter` or ``None``. ``None`` when the route does not apply: ``SP`` not a model, ``L`` not a
    :class:`~mimoilc.core.filters.PreviewFilter` without running sums whose ``Lbar`` is a
    model, a model without a (block-)modal form, a grid or shape that is not plainly valid,
    or a value that is not finite (poles on the circle: the general route takes the limit).
    On at least :data:`~mimoilc.core.evaluate.REFINE_MIN_POINTS` frequencies the forms are
    those of :func:`~mimoilc.core.evaluate.long_grid_form`.

    Parameters
    ----------
    sp : StateSpaceModel
        ``p x q``.
    L : PreviewFilter
        ``q x p``.
    Q : ZeroPhaseFilter or None
    w : array_like, shape (n,), or None
        Frequencies [rad/sample] (``None``: :func:`~mimoilc.core.linalg.default_grid`).

    Returns
    -------
    (w, values) or None
        The grid and the criterion, shapes ``(n,)``.

    Raises
    ------
    SamplingTimeError
        ``SP``, ``L`` and ``Q`` have different sampling times.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc import PreviewFilter, StateSpaceModel
    >>> sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0)
    >>> L = PreviewFilter(StateSpaceModel([[0.0]], [[1.0]], [[-1.0]], [[2.0]], 1.0), 1)
    >>> w, v = loop_sigma_models(sp, L, None, np.linspace(0, np.pi, 5))
    >>> bool(v.max() < 1e-15)
    True
    """
    if not (isinstance(sp, StateSpaceModel) and isinstance(L, PreviewFilter)
            and L.integrators is None and isinstance(L.lbar, StateSpaceModel)
            and (Q is None or isinstance(Q, ZeroPhaseFilter))):
        return None
    p, q = sp.shape
    if L.shape != (q, p) or (Q is not None and Q.n_channels != q):
        return None
    check_same_ts(sp.Ts, L.Ts, *(() if Q is None else (Q.Ts,)))
    w = _plain_grid(w)
    if w is None:
        return None
    plans = [unit_plan_of(m, w.size) for m in (sp, L.lbar)]
    if plans[0] is None or plans[1] is None:
        return None
    values = loop_sigma_unit(plans[0], plans[1], sp.shape, L.preview, Q, w)
    return (w, values) if np.all(np.isfinite(values)) else None
