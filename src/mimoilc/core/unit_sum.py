"""E3 and E8 of models on the unit circle in one chunked pass (the criteria's fast route).

:func:`loop_sigma_unit` evaluates ``|q_c|^2 sigma_max(I - z^p Lbar SP)`` on ``z = e^{jw}``
chunk by chunk (:data:`CHUNK` frequencies, work buffers reused). The entries of ``SP`` and
``Lbar`` come from the modal sum of a :class:`UnitPlan` (a
:class:`~mimoilc.core.modal_sum.SumPlan` with ``D`` as a row of ones), by one of two routes:

* uniform grids of at least :data:`ARC_MIN_POINTS` points (``default_grid``, ``linspace``;
  :func:`~mimoilc.core.arc_series.uniform_step`): the shared power series of
  :mod:`~mimoilc.core.arc_series` on arcs of :data:`~mimoilc.core.arc_series.SPAN` points,
  each chunk's product to the highest degree its arcs need, the arcs near a pole and the
  points after the last whole arc by the direct pass; the points (for the preview and ``Q``)
  as ``z0 (1 + v)`` from the arcs' centres and the shared offsets;
* other grids: the direct pass, one ``e^{jw}`` per point for ``SP``, ``Lbar``, the preview and
  ``Q``, the functions per point and one matrix product per chunk.

Then, since ``|z^p| = 1``, ``sigma_max(I - z^p X) = sigma_max(X - conj(z)^p I)`` (the preview
on the diagonal); for 2x2 loops the closed-form ``sigma_max`` in place (the SVD where squares
would overflow), other shapes by :func:`~mimoilc.core.linalg.loop_sigma_entries`; ``|q_c|^2``
as :meth:`~mimoilc.core.filters.ZeroPhaseFilter.gain_on_circle`, per chunk. One thread (the
calling one, one BLAS thread).

Where the time goes (the printer, 10^5 frequencies; ``cProfile`` of the series route on the
shared machine, about 46 ms a pass under the profiler): the closed-form 2x2 ``sigma_max`` with
the loop product 29 %, ``|q_c|^2`` 17 %, the series at the points (the products with the
basis) 17 %, the series' coefficients 15 %, the uniform-grid check 6 %, the arcs near the
printer's poles by the direct pass 6 % (1 % and 2 % of the arcs of ``SP`` and ``Lbar``), the
rest slicing and per-call overhead. Most chunks need degree 6-7 (chunks next to the
resonances 15-18). The direct pass (``perf``): the complex reciprocal 17 %, the products 20 %,
``z - lambda`` 8 %, complex products 8 %, ``cos``/``sin`` 4.5 %, the rest per-call overhead.

Measured and not used (CPU time, interleaved runs; the series route's in
:mod:`~mimoilc.core.arc_series`). Direct pass: a second thread (slower idle and busy: the GIL between short numpy calls); chunks of 1024 / 2048 / 8192
(+31 / +22 / +6 %); the residue sums as a real ``dgemm`` (+8 %); powers by doubling (+4 %);
``|q_c|^2`` as one real product (+3 %) or on the whole grid (+13 %); blocked reciprocals
(+3 %); first-order terms in real arithmetic (+48 %); the whole pass in real planes (+24 %).

:func:`loop_sigma_models` is the criteria's entry (``None`` where the route does not apply).
Tests: ``tests/core/test_unit_sum.py`` (dense solves per frequency, python-control, 128-bit
ball arithmetic) and ``tests/core/test_arc_series.py`` (the series route).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from mimoilc._validate import check_same_ts
from mimoilc.core.arc_series import arc_basis, arc_coefficients, arc_values, uniform_step
from mimoilc.core.evaluate import _plan, long_grid_form
from mimoilc.core.filters import PreviewFilter, ZeroPhaseFilter, _poly_gain
from mimoilc.core.linalg import default_grid, loop_sigma_entries
from mimoilc.core.modal_sum import SumPlan, _one_blas_thread, unit_points
from mimoilc.core.systems import StateSpaceModel

__all__ = ["UnitPlan", "unit_plan", "unit_plan_of", "loop_sigma_unit", "loop_sigma_models",
           "CHUNK", "ARC_MIN_POINTS"]

#: Frequencies per chunk (measured best of 1024-8192 on the printer; see the module docstring).
CHUNK = 4096
#: Uniform grids of at least this many points take the arc series (:func:`_run_arcs`;
#: measured break-even on the printer and a random 2x2 loop: 2x slower at 2048 points).
ARC_MIN_POINTS = 16384
#: Chunks of arcs whose series coefficients are computed together (bounds their memory).
ARC_BLOCK = 64


@dataclass
class UnitPlan:
    """A :class:`~mimoilc.core.modal_sum.SumPlan` and ``D`` as one coefficient matrix.

    Attributes
    ----------
    lam : ndarray of complex, shape (m,)
        Simple modes ``1/(z - lam)`` (the first ``2 n_pairs`` are the factors of the
        products, as in the sum plan).
    n_pairs : int
        Products ``1 / ((z - a)(z - b))`` of the first ``2 n_pairs`` modes.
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
    >>> form = ModalForm(np.array([0.5 + 0.1j, 0.2]), np.zeros((0, 2), int), [],
    ...                  np.array([[1.0 + 1j], [2.0]]))
    >>> unit_plan(sum_plan(form), np.array([3.0])).W.tolist()   # residues, then D
    [[(1+1j), (2+0j), (3+0j)]]
    """

    lam: np.ndarray
    n_pairs: int
    powers: list
    W: np.ndarray

    @property
    def n_functions(self) -> int:
        """Scalar functions per point."""
        return self.W.shape[1] - 1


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
    >>> up.lam.tolist(), up.powers, up.n_functions
    ([(0.5+0j)], [(0j, 2)], 3)
    """
    d = np.asarray(d, dtype=complex).ravel()
    kc = plan.Wc.shape[1]
    n_pc = sum(K for _, K in plan.powers_c)
    n1c, n1r = plan.lam_c.size, plan.lam_r.size
    W = np.concatenate([plan.Wc[:, :n1c], plan.Wr[:, :n1r], plan.Wc[:, n1c:n1c + plan.n_pairs],
                        plan.Wc[:, kc - n_pc:], plan.Wr[:, n1r:], d[:, None]], axis=1)
    return UnitPlan(np.concatenate([plan.lam_c, plan.lam_r.astype(complex)]), plan.n_pairs,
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
    >>> unit_plan_of(StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0)).lam.tolist()
    [(0.5+0j)]
    """
    d = np.asarray(model.D, dtype=complex).ravel()
    if model.n_states == 0:
        return UnitPlan(np.zeros(0, complex), 0, [], d[:, None].copy())
    form = long_grid_form(model, n_points)
    if form is None or form.solves:
        return None
    plan = _plan(form)
    cached = form.__dict__.get("_unit_plan")
    if cached is None or cached[0] is not plan:
        cached = (plan, unit_plan(plan, d))
        form.__dict__["_unit_plan"] = cached
    return cached[1]


def _basis(up: UnitPlan, z: np.ndarray, zc: np.ndarray, Phi: np.ndarray) -> np.ndarray:
    """The functions at the points ``z`` (``zc = conj(z) = 1/z``) and a row of ones, written
    into ``Phi[:, :m]`` (returned)."""
    m = z.size
    Phi = Phi[:, :m]
    nf, m1, npair = up.n_functions, up.lam.size, up.n_pairs
    Phi[nf] = 1.0
    if m1:
        np.subtract(z, up.lam[:, None], out=Phi[:m1])
        np.reciprocal(Phi[:m1], out=Phi[:m1])
    k = m1
    if npair:
        np.multiply(Phi[:npair], Phi[npair:2 * npair], out=Phi[k:k + npair])
        k += npair
    for mu, K in up.powers:
        if mu == 0:
            Phi[k] = zc
        else:
            np.subtract(z, mu, out=Phi[k])
            np.reciprocal(Phi[k], out=Phi[k])
        for j in range(k + 1, k + K):
            np.multiply(Phi[j - 1], Phi[k], out=Phi[j])
        k += K
    return Phi


def _unit_entries(up: UnitPlan, w: np.ndarray) -> np.ndarray:
    """``C (zI - A)^-1 B + D`` entry by entry at ``z = e^{jw}``, ``(p q, n)``: the plan alone,
    what the tests compare with dense solves."""
    z = unit_points(w)
    Phi = np.empty((up.W.shape[1], z.size), dtype=complex)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return up.W @ _basis(up, z, np.conj(z), Phi)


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
    return unit_points(k * np.angle(z))


def _sections(Q) -> list:
    """``Q``'s polynomials in ``z^-1`` as (numerators, denominators), trimmed, in the order
    of :meth:`~mimoilc.core.filters.ZeroPhaseFilter.gain_on_circle`; ``[]`` for ``Q = None``."""
    if Q is None:
        return []
    if Q.sos is None:
        return [(np.asarray(Q.b, float), np.asarray(Q.a, float))]
    return [(np.trim_zeros(sec[:3], "b"), np.trim_zeros(sec[3:], "b")) for sec in Q.sos]


def _gain(sections: list, zc: np.ndarray) -> np.ndarray:
    """``|q_c|^2`` from :func:`_sections` (as ``gain_on_circle``)."""
    out = np.ones(zc.size)
    for num, den in sections:
        out *= _poly_gain(num, zc)
        out /= _poly_gain(den, zc)
    return out


def _buffers(rows: list, m0: int):
    """Flat buffers of ``rows[i] * m0`` complex numbers and a ``(2, 4, m0)`` one (2x2 algebra)
    cut from one per-thread buffer (fresh megabytes cost ~1000 page faults a call)."""
    rows = list(rows) + [8]
    buf = getattr(_LOCAL, "buf", None)
    if buf is None or buf.size < sum(rows) * m0:
        buf = _LOCAL.buf = np.empty(sum(rows) * m0, dtype=complex)
    edges = np.cumsum([0] + rows) * m0
    parts = [buf[a:b] for a, b in zip(edges[:-1], edges[1:])]
    return parts[:-1], parts[-1].reshape(2, 4, m0)


def _finish(le, g, zz, zc, shape, preview, sections, loop):
    """The criterion at the points ``zz`` (``zc = conj(zz)``) from the entry rows."""
    gain = _gain(sections, zc) if sections else None
    if shape == (2, 2):
        val = _sigma_2x2(le, g, _power(zc, preview), loop)
        if gain is not None:
            val *= gain
        return val
    if preview:
        le *= _power(zz, preview)
    return loop_sigma_entries(gain, le, g, shape)


def _run(sp_plan, lbar_plan, shape, preview, sections, z, out):
    """:func:`loop_sigma_unit` on the points ``z`` into ``out``, chunk by chunk."""
    m0 = min(CHUNK, z.size)
    (P1, P2, G, Le), loop = _buffers([sp_plan.W.shape[1], lbar_plan.W.shape[1],
                                      sp_plan.W.shape[0], lbar_plan.W.shape[0]], m0)
    P1, P2, G, Le = (x.reshape(-1, m0) for x in (P1, P2, G, Le))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for s0 in range(0, z.size, CHUNK):
            zz = z[s0:s0 + CHUNK]
            m = zz.size
            zc = np.conj(zz)
            g, le = G[:, :m], Le[:, :m]
            np.matmul(sp_plan.W, _basis(sp_plan, zz, zc, P1), out=g)
            np.matmul(lbar_plan.W, _basis(lbar_plan, zz, zc, P2), out=le)
            out[s0:s0 + m] = _finish(le, g, zz, zc, shape, preview, sections, loop)


def _exact_arcs(up, served, w, span, out):
    """The entries ``out`` (``(p q, arcs * span)``) on the arcs ``~served`` at ``e^{j w}``."""
    hard = np.flatnonzero(~served)
    if not hard.size:
        return
    pts = (hard[:, None] * span + np.arange(span)).ravel()
    z = unit_points(w[pts])
    Phi = np.empty((up.W.shape[1], pts.size), dtype=complex)
    out[:, pts] = up.W @ _basis(up, z, np.conj(z), Phi)


def _run_arcs(sp_plan, lbar_plan, shape, preview, sections, w, step, out):
    """:func:`loop_sigma_unit` on a uniform grid ``w`` (step ``step``) by the arc series (see
    the module docstring); the points after the last whole arc by :func:`_run`."""
    basis = arc_basis(step)
    span, h, P = basis.span, basis.span // 2, basis.degree
    per = max(1, CHUNK // span)  # arcs per chunk
    n_arcs = w.size // span
    m0 = per * span
    z0 = unit_points(w[h:n_arcs * span:span])
    (G, Le, Z), loop = _buffers([sp_plan.W.shape[0], lbar_plan.W.shape[0], 1], m0)
    opv = 1.0 + basis.v
    block = ARC_BLOCK * per  # arcs whose coefficients are held at once (memory O(block))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for b0 in range(0, n_arcs, block):
            series = [(up, *arc_coefficients(up, z0[b0:b0 + block], basis.r, P))
                      for up in (sp_plan, lbar_plan)]
            for a0 in range(b0, min(b0 + block, n_arcs), per):
                na = min(per, n_arcs - a0)
                s0, m, c0 = a0 * span, na * span, a0 - b0
                zz = Z[:m]
                np.multiply(z0[a0:a0 + na, None], opv, out=zz.reshape(na, span))
                zc = np.conj(zz)
                rows = []
                for (up, E, degree), buf in zip(series, (G, Le)):
                    d = degree[c0:c0 + na]
                    served = d <= P
                    top = int(d[served].max()) if served.any() else 0
                    x = arc_values(E[:, c0:c0 + na, :top + 1], basis,
                                   buf[:up.W.shape[0] * m].reshape(-1, m))
                    _exact_arcs(up, served, w[s0:s0 + m], span, x)
                    rows.append(x)
                out[s0:s0 + m] = _finish(rows[1], rows[0], zz, zc, shape, preview, sections,
                                         loop)
    rest = n_arcs * span
    if rest < w.size:
        _run(sp_plan, lbar_plan, shape, preview, sections, unit_points(w[rest:]), out[rest:])


_LOCAL = threading.local()  # per calling thread: the work buffer of _run (the largest one needed)


def loop_sigma_unit(sp_plan: UnitPlan, lbar_plan: UnitPlan, shape: tuple[int, int],
                    preview: int, Q, w: np.ndarray) -> np.ndarray:
    """``|q_c|^2 sigma_max(I - z^p Lbar SP)`` on ``z = e^{jw}`` (E3; E8 without ``Q``), fused.

    See the module docstring.

    Parameters
    ----------
    sp_plan, lbar_plan : UnitPlan
        Of ``SP`` (``p x q``) and ``Lbar`` (``q x p``).
    shape : (int, int)
        ``(p, q)``.
    preview : int
        ``p`` of ``L = z^p Lbar``.
    Q : ZeroPhaseFilter or None
        ``Q = q I``; ``None`` for ``Q = I``.
    w : ndarray of float, shape (n,)
        Frequencies [rad/sample].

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
    step = uniform_step(w) if w.size >= ARC_MIN_POINTS else None
    with _one_blas_thread():
        if step is None:
            _run(sp_plan, lbar_plan, shape, preview, _sections(Q), unit_points(w), out)
        else:
            _run_arcs(sp_plan, lbar_plan, shape, preview, _sections(Q), w, step, out)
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
