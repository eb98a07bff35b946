"""A loop's frequency data on one grid: ``SP``, ``L``, ``Q`` (and ``S``) evaluated together.

:func:`frequency_data` is what every frequency-domain criterion (:mod:`~mimoilc.analysis.criteria`)
and the fixed points (:mod:`~mimoilc.analysis.fixedpoint`) start from: the process sensitivity as
a model *or* an :class:`~mimoilc.core.frf.FRF` (measured data), the filters evaluated on the same
grid, shapes and sampling times checked. For learning filters with running sums (integrating
loops) the pair ``L SP`` is returned in factored form.
"""

from __future__ import annotations

import numpy as np

from mimoilc.core.evaluate import response_entries, unit_points
from mimoilc.core.filters import PreviewFilter, ZeroPhaseFilter
from mimoilc.core.frf import FRF, as_frf, is_frd, response_on
from mimoilc.core.integrators import IntegratorFactor, deflate, deflate_response
from mimoilc.core.linalg import default_grid
from mimoilc.core.systems import StateSpaceModel, check_same_ts
from mimoilc.errors import NonFiniteError, OptionError, ShapeError

__all__ = ["frequency_data", "loop_entries"]


def _check_grid(w, min_points: int = 2) -> np.ndarray:
    w = np.asarray(w)
    if w.dtype.kind not in "iuf":
        raise OptionError(f"frequency grid must be real numbers [rad/sample], got {w.dtype}")
    w = np.atleast_1d(w.astype(float))
    if w.ndim != 1 or w.size < min_points:
        if min_points == 1:
            raise OptionError("a frequency grid needs at least one frequency in [0, pi] "
                              "rad/sample, got none")
        raise OptionError(f"a criterion needs a 1-D grid of at least 2 frequencies in [0, pi] "
                          f"rad/sample, got {w.size}: one point says nothing about convergence")
    if not np.all(np.isfinite(w)):
        raise NonFiniteError("frequency grid contains NaN or inf")
    if w.min() < 0 or w.max() > np.pi * (1 + 1e-12):
        raise OptionError(f"frequency grid must lie in [0, pi] rad/sample (w / (2 pi Ts) in Hz); "
                          f"got [{w.min():.6g}, {w.max():.6g}]")
    return w


def _grid_and_sp(sp, w, min_points: int = 2):
    if w is not None:
        w = _check_grid(w, min_points)
    if is_frd(sp):  # control.FrequencyResponseData: rad/s -> rad/sample with its dt
        sp = as_frf(sp)
    if isinstance(sp, FRF):
        w = _check_grid(sp.w, min_points) if w is None else w
        return response_on(sp, w) + ("frf",)
    if w is None:
        w = default_grid()
    return response_on(sp, w) + ("model",)


def _filter_data(obj, w, Ts, n, name):
    if obj is None:
        return np.broadcast_to(np.eye(n, dtype=complex), (len(w), n, n))
    _, data, ts = response_on(obj, w)
    check_same_ts(Ts, ts)
    return data


def frequency_data(sp, L, Q, w, min_points: int = 2):
    """``(w, SP, L, Q, Ts, kind)`` on one grid, with shapes and sampling times checked.

    For a learning filter with running sums (``L = L~ D^-1``, integrating loops, see
    :mod:`mimoilc.core.integrators`) the pair is returned in factored form
    ``(D^-1 SP, L~)``: every product ``L SP`` (and ``L diag(SP)``, ``D`` being diagonal) is then
    exact, also at ``w = 0`` where ``L`` is infinite and ``SP`` zero.

    Parameters
    ----------
    sp : model or FRF, p x q
        Process sensitivity (a ``control.FrequencyResponseData`` is read as an FRF).
    L : PreviewFilter or model or FRF, q x p
        The learning filter.
    Q : ZeroPhaseFilter or model or FRF, q x q, or None
        The robustness filter; ``None`` means ``Q = I``.
    w : ndarray or None
        Grid [rad/sample] in ``[0, pi]``; an FRF's own grid by default, else
        :func:`~mimoilc.core.linalg.default_grid`.
    min_points : int
        Fewest grid points accepted (criteria need 2, fixed points 1).

    Returns
    -------
    tuple
        ``(w, SP, L, Q, Ts, kind)``: the grid, the three responses shaped ``(n_freq, ., .)``,
        the sampling time [s] and ``"model"`` or ``"frf"``.

    Raises
    ------
    OptionError, NonFiniteError
        A grid that is not real, too short, outside ``[0, pi]`` or not finite.
    ShapeError
        Filters whose shapes do not fit ``SP``.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc import PreviewFilter, StateSpaceModel
    >>> from mimoilc.analysis.loopdata import frequency_data
    >>> sp = StateSpaceModel.gain([[1.0, 0.2], [0.1, 1.0]], 1.0)
    >>> L = PreviewFilter(StateSpaceModel.gain(0.5 * np.eye(2), 1.0))
    >>> w, G, Ld, Qd, Ts, kind = frequency_data(sp, L, None, np.array([0.0, 1.0, 2.0]))
    >>> G.shape, Ld.shape, bool(np.allclose(Qd, np.eye(2))), kind
    ((3, 2, 2), (3, 2, 2), True, 'model')

    A learning filter of the wrong shape is refused:

    >>> from mimoilc.errors import MimoIlcError, ShapeError
    >>> try:
    ...     frequency_data(sp, PreviewFilter(StateSpaceModel.gain(np.ones((3, 2)), 1.0)), None, None)
    ... except ShapeError as exc:
    ...     print(exc, isinstance(exc, MimoIlcError))
    learning filter must be 2 x 2, got (3, 2) True
    """
    w, G, Ts, kind = _grid_and_sp(sp, w, min_points)
    p, q = G.shape[1:]
    G, Ld = _factored_pair(sp, G, L, w, Ts, kind)
    if Ld.shape[1:] != (q, p):
        raise ShapeError(f"learning filter must be {q} x {p}, got {Ld.shape[1:]}")
    Qd = _filter_data(Q, w, Ts, q, "Q")
    if Qd.shape[1:] != (q, q):
        raise ShapeError(f"robustness filter must be {q} x {q}, got {Qd.shape[1:]}")
    return w, G, Ld, Qd, Ts, kind


def _factored_pair(sp, G, L, w, Ts, kind):
    """``(D^-1 SP, L D)`` on the grid for an integrating ``L``; ``(SP, L)`` otherwise.

    A filter that integrates without saying so (a loaded file: poles of ``Lbar`` at ``z = 1``)
    is evaluated at ``w = 0`` by the limit ``w -> 0`` (both factors at ``w = 1e-7``).
    """
    factor = getattr(L, "integrators", None)
    if factor is not None:
        check_same_ts(Ts, L.Ts)
        if factor.n_channels != G.shape[1]:
            raise ShapeError(f"learning filter must be {G.shape[2]} x {G.shape[1]}, got "
                             f"{L.shape}")
        Lt = L.tilde.freqresp(w)
        if kind == "frf":
            return deflate_response(G, w, factor), Lt
        gt = deflate(sp, factor)
        if gt is not None:
            return gt.freqresp(w), Lt
        with np.errstate(divide="ignore", invalid="ignore"):  # L SP unbounded at w = 0
            Gt = G / factor.response(w)[:, :, None]
        Gt[~np.isfinite(Gt)] = np.inf
        return Gt, Lt
    with np.errstate(divide="ignore", invalid="ignore"):
        Ld = _filter_data(L, w, Ts, None, "L")
    at0 = np.flatnonzero((w == 0.0) & ~np.all(np.isfinite(Ld), axis=(1, 2)))
    if at0.size and isinstance(L, PreviewFilter):
        if kind == "frf":
            deflate_response(G, w, IntegratorFactor((1,) * G.shape[1], Ts))  # raises
        eps = np.array([1e-7])
        Ld, G = Ld.copy(), G.copy()
        Ld[at0] = L.freqresp(eps)[0]
        G[at0] = response_on(sp, eps)[1][0]
    return G, Ld


def loop_entries(sp, L, Q, w):
    """The criteria's fast route: ``SP`` and ``L`` entry by entry on one ``e^{jw}``, ``Q`` a gain.

    ``None`` when it does not apply.

    It applies to a model ``SP``, a :class:`~mimoilc.core.filters.PreviewFilter` without
    running sums whose ``Lbar`` is a model, and ``Q`` either ``None`` or a scalar
    :class:`~mimoilc.core.filters.ZeroPhaseFilter` (``Q = q I``), with ``L`` finite on the
    grid; everything else (FRFs, integrating filters, matrix ``Q``) takes
    :func:`frequency_data`. The unit-circle points are computed once and shared by ``SP``,
    ``Lbar``, the preview and ``Q`` (:func:`mimoilc.core.evaluate.response_entries`).

    Parameters
    ----------
    sp, L, Q, w
        As for :func:`frequency_data` (``w=None``: the default grid).

    Returns
    -------
    tuple or None
        ``(w, G, Le, qgain, Ts)``: the grid, ``SP`` and ``L = z^p Lbar`` as entries
        ``(p q, n_freq)`` and ``(q p, n_freq)`` (row ``i n + j`` is entry ``(i, j)``), ``|q|^2``
        on the grid (``None`` for ``Q = I``) and the sampling time [s].

    Raises
    ------
    OptionError, NonFiniteError
        A bad grid (as :func:`frequency_data`).

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc import PreviewFilter, StateSpaceModel
    >>> sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0)      # DC gain 1
    >>> L = PreviewFilter(StateSpaceModel.gain(0.5, 1.0), 1)     # 0.5 z
    >>> w, G, Le, qgain, Ts = loop_entries(sp, L, None, np.array([0.0, 1.0]))
    >>> G.shape, complex(G[0, 0]), complex(Le[0, 0]), qgain is None
    ((1, 2), (1+0j), (0.5+0j), True)
    """
    if not (isinstance(sp, StateSpaceModel) and isinstance(L, PreviewFilter)
            and L.integrators is None and isinstance(L.lbar, StateSpaceModel)
            and (Q is None or isinstance(Q, ZeroPhaseFilter))):
        return None
    p, q = sp.shape
    if L.shape != (q, p) or (Q is not None and Q.n_channels != q):
        return None  # frequency_data raises the shape error
    check_same_ts(sp.Ts, L.Ts)
    if Q is not None:
        check_same_ts(sp.Ts, Q.Ts)
    w = default_grid() if w is None else _check_grid(w)
    z = unit_points(w)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        Le = response_entries(L.lbar, z, unit=True)
        if not np.all(np.isfinite(Le)):
            return None  # poles on the circle (w = 0 of an integrating filter): the limit
        if L.preview:
            Le *= _power(z, L.preview)
    G = response_entries(sp, z, unit=True)
    qgain = None if Q is None else Q.gain_on_circle(z)
    return w, G, Le, qgain, sp.Ts


def _power(z: np.ndarray, k: int) -> np.ndarray:
    """``z^k`` for ``|z| = 1``: repeated products for small ``k`` (a few ulps), else
    ``e^{j k w}`` from the angle."""
    if k <= 8:
        out = z.copy()
        for _ in range(k - 1):
            out *= z
        return out
    return unit_points(k * np.angle(z))
