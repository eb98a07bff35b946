"""Convergence criteria (E3, E6, E7, E8) on models and FRF data.

The fixed points (E4, E5: :mod:`~mimoilc.analysis.fixedpoint`) and the finite-trial verdict
(:mod:`~mimoilc.analysis.finite_trial`) live in their own modules and are re-exported here.

Every function takes the process sensitivity as a model *or* an :class:`~mimoilc.frf.FRF`
(measured data); filters are evaluated on the same grid, and sampling times must agree.
All work is vectorised over frequency (arrays ``(n_freq, p, q)``); singular values come from one
batched SVD. The finite-trial counterpart is :func:`lifted_convergence` (exact for ``N`` samples).

Units: every criterion depends on ``L SP`` only, so it is invariant to a common scale of the
plant (``k SP`` with ``L / k``). Under per-channel units ``SP -> Do SP Di`` (``L -> Di^-1 L
Do^-1``), ``L SP -> Di^-1 L SP Di``: E3, E7 and E8 change unless ``L SP`` commutes with ``Di``
(``phi I``, or diagonal); E6 with diagonal ``L`` and ``Q`` is invariant; the finite-trial
spectral radius is (a similarity), the finite-trial norm is not. For learning filters with
running sums (integrating loops) ``L SP`` is evaluated in factored form (:func:`frequency_data`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from mimoilc._compat import UNSET, renamed
from mimoilc.analysis.finite_trial import (  # re-exported: the finite-trial counterpart
    AUTO_DENSE_ORDER,
    MAX_DENSE_LIFTED_ORDER,
    LiftedConvergence,
    lifted_convergence,
)
from mimoilc.analysis.fixedpoint import FixedPoint, fixed_points, lifted_fixed_point
from mimoilc.analysis.loopdata import frequency_data, loop_entries
from mimoilc.core.filters import ZeroPhaseFilter
from mimoilc.core.linalg import default_grid, loop_sigma_entries, loop_sigma_max, sigma_max
from mimoilc.core.systems import check_same_ts
from mimoilc.core.unit_sum import loop_sigma_models
from mimoilc.errors import NonFiniteError, OptionError, ShapeError

__all__ = [
    "CriterionResult",
    "FixedPoint",
    "LiftedConvergence",
    "default_grid",
    "sigma_max",
    "e3",
    "e6",
    "e7",
    "e8",
    "fixed_points",
    "frequency_data",
    "lifted_convergence",
    "lifted_fixed_point",
    "criterion",
    "refined_curve",
    "format_criterion",
    "AUTO_DENSE_ORDER",
    "MAX_DENSE_LIFTED_ORDER",
]

#: The numpydoc lines the frequency-domain criteria share (``%(sp_L)s``, ``%(Q)s``, ``%(w)s``,
#: all three as ``%(sp_L_Q_w)s``, and ``%(square_result)s`` in a docstring stand for them, see
#: :func:`_shared_parameters`).
_SHARED = {
    "sp_L": """sp : model or FRF, p x q
    Process sensitivity (design model, true plant or measurement).
L : PreviewFilter or model or FRF, q x p
    The learning filter.""",
    "Q": """Q : ZeroPhaseFilter or model or FRF, q x q, optional
    The robustness filter; ``None`` means ``Q = I``.""",
    "w": """w : ndarray, optional
    Grid [rad/sample]; an FRF's own grid by default, else :func:`default_grid`.""",
    "square_result": """Returns
-------
CriterionResult

Raises
------
ShapeError
    ``SP`` is not square.""",
}


_SHARED["sp_L_Q_w"] = "\n".join(_SHARED[k] for k in ("sp_L", "Q", "w"))


def _shared_parameters(fn):
    """Put the shared parameter lines (:data:`_SHARED`) in ``fn``'s docstring, indented like
    the placeholder line they replace (one place to edit, every criterion documented)."""

    def put(m):
        lines = _SHARED[m.group(2)].splitlines()
        return "\n".join(m.group(1) + line if line else "" for line in lines)

    fn.__doc__ = re.sub(r"^([ \t]*)%\((\w+)\)s$", put, fn.__doc__, flags=re.M)
    return fn


def format_criterion(x: float) -> str:
    """A criterion value with the digits that matter near 1 (``0.9999997`` is not ``"1"``).

    Parameters
    ----------
    x : float
        The value (a criterion maximum, a spectral radius, a norm).

    Returns
    -------
    str

    Examples
    --------
    >>> format_criterion(0.99999974)
    '0.99999974'
    >>> format_criterion(0.5)
    '0.5'
    """
    x = float(x)
    if not np.isfinite(x):
        return str(x)
    gap = abs(1.0 - x)
    digits = 4 if gap == 0 or gap >= 1e-2 else min(16, int(np.ceil(-np.log10(gap))) + 3)
    return f"{x:.{digits}g}"


@dataclass(frozen=True, eq=False)
class CriterionResult:
    """A convergence criterion evaluated on a grid.

    Attributes
    ----------
    name : str
        ``"E3"``, ``"E6"``, ``"E7"`` or ``"E8"``.
    w : ndarray, shape (n_freq,)
        Grid [rad/sample].
    values : ndarray, shape (n_freq,)
        The criterion per frequency (a largest singular value).
    Ts : float
        Sampling time [s].
    evaluated_on : str
        ``"model"`` or ``"frf"``.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.analysis.criteria import CriterionResult
    >>> r = CriterionResult("E3", np.array([0.1, 0.2]), np.array([0.5, 0.9]), 1e-3, "model")
    >>> r.max, r.worst_w, r.holds
    (0.9, 0.2, True)

    A value that is not finite (a pole on the unit circle) is refused:

    >>> from mimoilc.errors import MimoIlcError, NonFiniteError
    >>> try:
    ...     CriterionResult("E3", np.array([0.0]), np.array([np.inf]), 1e-3, "model")
    ... except NonFiniteError as exc:
    ...     print(isinstance(exc, MimoIlcError))
    True
    """

    name: str
    w: np.ndarray
    values: np.ndarray
    Ts: float
    evaluated_on: str

    def __post_init__(self) -> None:
        v = np.asarray(self.values, dtype=float)
        if v.size == 0:
            raise OptionError(f"{self.name}: empty frequency grid")
        bad = ~np.isfinite(v)
        if np.any(bad):
            wb = float(np.asarray(self.w, dtype=float)[np.flatnonzero(bad)[0]])
            raise NonFiniteError(
                f"{self.name} is not finite at w = {wb:.6g} rad/sample: a pole of SP or L on the "
                "unit circle there (an integrator?); the criterion has no value at that frequency"
            )

    @property
    def max(self) -> float:
        """``sup_w`` of the criterion on the grid."""
        return float(np.max(self.values))

    @property
    def worst_w(self) -> float:
        """Frequency of the maximum [rad/sample]."""
        return float(self.w[int(np.argmax(self.values))])

    @property
    def worst_hz(self) -> float:
        """Frequency of the maximum [Hz]."""
        return self.worst_w / (2 * np.pi * self.Ts)

    @property
    def margin(self) -> float:
        """``1 - max``: positive when the criterion holds."""
        return 1.0 - self.max

    @property
    def holds(self) -> bool:
        """True when ``max < 1`` (monotonic convergence guaranteed in the long-trial limit)."""
        return self.max < 1.0

    def describe(self) -> str:
        """One line: value, worst frequency and verdict."""
        verdict = "holds" if self.holds else "fails"
        where = (f"{self.w.size} frequencies of the FRF" if self.evaluated_on == "frf"
                 else "model")
        return (f"{self.name} {verdict} on the {where}: max {format_criterion(self.max)} at "
                f"w = {self.worst_w:.4g} rad/sample ({self.worst_hz:.4g} Hz)")


@_shared_parameters
def e3(sp, L, Q=None, w=None) -> CriterionResult:
    """E3: ``sigma_max(Q (I - L SP))`` per frequency (sufficient for monotonic convergence).

    Parameters
    ----------
    %(sp_L_Q_w)s

    Returns
    -------
    CriterionResult

    Examples
    --------
    The exact inverse of ``SP = 0.5 / (z - 0.5)`` (preview 1) meets E3 with ``Q = I``:

    >>> from mimoilc import StateSpaceModel, design_zpetc, e3
    >>> sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3)
    >>> r = e3(sp, design_zpetc(sp).filter)
    >>> r.holds, r.max < 1e-12
    (True, True)
    """
    if (fused := loop_sigma_models(sp, L, Q, w)) is not None:  # SP, Lbar, Q, loop: one pass
        return CriterionResult("E3", *fused, sp.Ts, "model")
    fast = loop_entries(sp, L, Q, w)
    if fast is not None:
        w, G, Le, qgain, Ts = fast
        return CriterionResult("E3", w, loop_sigma_entries(qgain, Le, G, sp.shape), Ts,
                               "model")
    w, G, Ld, Qd, Ts, kind = frequency_data(sp, L, Q, w)
    return CriterionResult("E3", w, loop_sigma_max(Qd, Ld, G), Ts, kind)


def _square_entries(sp, L, Q, w):
    """The fast route's data (:func:`~mimoilc.analysis.loopdata.loop_entries`) as stacked
    ``(n_freq, p, p)`` views, for a square ``SP``; ``None`` otherwise."""
    fast = loop_entries(sp, L, Q, w)
    if fast is None or sp.shape[0] != sp.shape[1]:
        return None
    w, G, Le, qgain, Ts = fast
    p = sp.shape[0]
    return w, G.T.reshape(-1, p, p), Le.T.reshape(-1, p, p), qgain, Ts


def _scaled(values: np.ndarray, qgain) -> np.ndarray:
    return values if qgain is None else values * qgain


def _diagonal_part(G: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray]:
    """``diag(SP)`` per frequency (same shape as ``G``) and the identity, for a square ``SP``."""
    if G.shape[1] != G.shape[2]:
        raise ShapeError(f"{name} needs a square SP")
    eye = np.eye(G.shape[2])
    return np.einsum("fii->fi", G)[:, :, None] * eye, eye


@_shared_parameters
def e6(sp, L, Q=None, w=None) -> CriterionResult:
    """E6: ``sigma_max(Q (I - L diag(SP)))``: convergence when interaction is ignored.

    For diagonal ``L`` and ``Q`` this is ``max_i |Q_i (1 - L_i SP_ii)|``; sufficient only for
    SISO (theory pages: Multi-loop ILC). ``SP`` must be square.

    Parameters
    ----------
    %(sp_L_Q_w)s

    %(square_result)s

    Examples
    --------
    ``SP = [[g, 0.3 g], [0, g]]`` with the multi-loop inverse ``L = diag(g^-1)``: E6 sees no
    error, E3 (here ``I - L SP = [[0, -0.3], [0, 0]]``) the coupling of 0.3:

    >>> from mimoilc import StateSpaceModel, design_multiloop_zpetc, e3, e6
    >>> g = StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3)
    >>> sp = StateSpaceModel.from_blocks([[g, g.scaled(0.3)],
    ...                                   [StateSpaceModel.gain(0.0, 1e-3), g]])
    >>> L = design_multiloop_zpetc(sp).filter
    >>> e6(sp, L).max < 1e-12, round(e3(sp, L).max, 12)
    (True, 0.3)
    """
    fast = _square_entries(sp, L, Q, w)
    if fast is not None:
        w, G, Ld, qgain, Ts = fast
        Gd, eye = _diagonal_part(G, "E6")
        return CriterionResult("E6", w, _scaled(sigma_max(eye - Ld @ Gd), qgain), Ts, "model")
    w, G, Ld, Qd, Ts, kind = frequency_data(sp, L, Q, w)
    Gd, eye = _diagonal_part(G, "E6")
    return CriterionResult("E6", w, sigma_max(Qd @ (eye - Ld @ Gd)), Ts, kind)


@_shared_parameters
def e7(sp, L, Q=None, w=None) -> CriterionResult:
    """E7: ``sigma_max(Q (I - L diag(SP)) - Q L SP_nd)``: the true MIMO condition (= E3).

    Written in the multi-loop form to show the interaction term ``Q L SP_nd`` explicitly.

    Parameters
    ----------
    %(sp_L_Q_w)s

    %(square_result)s

    Examples
    --------
    The same curve as E3, per frequency (a static coupled ``SP``, ``L = 0.5 I``):

    >>> import numpy as np
    >>> from mimoilc import PreviewFilter, StateSpaceModel, e3, e7
    >>> sp = StateSpaceModel.gain([[1.0, 0.2], [0.1, 1.0]], 1.0)
    >>> L = PreviewFilter(StateSpaceModel.gain(0.5 * np.eye(2), 1.0))
    >>> bool(np.allclose(e7(sp, L).values, e3(sp, L).values))
    True
    """
    fast = _square_entries(sp, L, Q, w)
    if fast is not None:  # Q = q I: sigma_max(q X) = q sigma_max(X)
        w, G, Ld, qgain, Ts = fast
        Gd, eye = _diagonal_part(G, "E7")
        X = (eye - Ld @ Gd) - Ld @ (G - Gd)
        return CriterionResult("E7", w, _scaled(sigma_max(X), qgain), Ts, "model")
    w, G, Ld, Qd, Ts, kind = frequency_data(sp, L, Q, w)
    Gd, eye = _diagonal_part(G, "E7")
    X = Qd @ (eye - Ld @ Gd) - Qd @ Ld @ (G - Gd)
    return CriterionResult("E7", w, sigma_max(X), Ts, kind)


@_shared_parameters
def e8(sp, L, Q: ZeroPhaseFilter | None = None, w=None, *, q=UNSET) -> CriterionResult:
    """E8: ``|q(e^{jw})| sigma_max(I - L SP)`` for a scalar robustness filter ``Q = q I``.

    Robust by design: it bounds E3 whatever the structure of ``L``. ``q=`` is the deprecated
    spelling of ``Q``.

    Parameters
    ----------
    %(sp_L)s
    Q : ZeroPhaseFilter, optional
        The scalar robustness filter ``Q = q I``; ``None`` means ``Q = I``.
    %(w)s
    q : ZeroPhaseFilter, optional
        Deprecated name of ``Q``.

    Returns
    -------
    CriterionResult

    Raises
    ------
    ShapeError
        ``Q`` is not a (scalar) :class:`~mimoilc.core.filters.ZeroPhaseFilter`.

    Examples
    --------
    E8 is ``|q|`` times E3 without ``Q``:

    >>> import numpy as np
    >>> from mimoilc import PreviewFilter, StateSpaceModel, ZeroPhaseFilter, e3, e8
    >>> sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3)
    >>> L = PreviewFilter(StateSpaceModel.gain(1.0, 1e-3))
    >>> Q = ZeroPhaseFilter.butterworth(2, 0.5, 1, 1e-3)
    >>> r8, r3 = e8(sp, L, Q), e3(sp, L)
    >>> bool(np.allclose(r8.values, Q.scalar_response(r8.w) * r3.values))
    True
    """
    q = renamed(Q, q, new_name="Q", old_name="q", where="e8")
    if (fused := loop_sigma_models(sp, L, None, w)) is not None:
        (w, base), Ts, kind = fused, sp.Ts, "model"
    elif (fast := loop_entries(sp, L, None, w)) is not None:
        w, G, Le, _, Ts = fast
        base, kind = loop_sigma_entries(None, Le, G, sp.shape), "model"
    else:
        w, G, Ld, _, Ts, kind = frequency_data(sp, L, None, w)
        base = loop_sigma_max(None, Ld, G)
    if q is not None:
        if not isinstance(q, ZeroPhaseFilter):
            raise ShapeError("E8 needs a scalar zero-phase filter Q = q I (ZeroPhaseFilter)")
        check_same_ts(Ts, q.Ts)
        base = q.scalar_response(w) * base
    return CriterionResult("E8", w, base, Ts, kind)


def refined_curve(fn, w, *, n_peaks: int = 8, n_rounds: int = 3, n_points: int = 33):
    """A curve ``fn(w)`` on ``w`` plus points refined around its largest local maxima.

    A maximum between grid points is missed by a plain grid (a lightly damped resonance, a
    criterion that touches 1 between two samples). Each round takes the ``n_peaks`` largest
    local maxima of the curve so far and evaluates ``fn`` on ``n_points`` points spanning the
    two neighbouring intervals of each; three rounds shrink the spacing there by about
    ``(n_points / 2)^3``.

    Parameters
    ----------
    fn : callable
        ``fn(w) -> values``, vectorised over a 1-D grid [rad/sample].
    w : ndarray, shape (n,)
        Starting grid (strictly increasing, ``n >= 2``).
    n_peaks : int
        Local maxima refined per round (the largest ones).
    n_rounds : int
        Refinement rounds.
    n_points : int
        Points per refined pair of intervals (end points included).

    Returns
    -------
    (w, values) : ndarrays
        The merged, sorted grid and the curve on it.

    Examples
    --------
    A peak at 0.123 between the points of a 5-point grid is found to within 1e-3:

    >>> import numpy as np
    >>> from mimoilc.analysis.criteria import refined_curve
    >>> w, v = refined_curve(lambda w: -(w - 0.123) ** 2, np.linspace(0.0, 1.0, 5))
    >>> bool(abs(w[np.argmax(v)] - 0.123) < 1e-3), bool(np.all(np.diff(w) > 0))
    (True, True)
    """
    w = np.asarray(w, dtype=float)
    v = np.asarray(fn(w), dtype=float)
    for _ in range(n_rounds):
        if w.size < 3:
            break
        inner = np.flatnonzero((v[1:-1] >= v[:-2]) & (v[1:-1] >= v[2:])) + 1
        cand = np.r_[inner, 0, w.size - 1]
        cand = cand[np.argsort(v[cand])[::-1][:n_peaks]]
        new = []
        for i in cand:
            a, b = w[max(i - 1, 0)], w[min(i + 1, w.size - 1)]
            if b > a:
                new.append(np.linspace(a, b, n_points)[1:-1])
        if not new:
            break
        wn = np.setdiff1d(np.concatenate(new), w)
        if wn.size == 0:
            break
        vn = np.asarray(fn(np.r_[wn, wn[:1]]), dtype=float)[:-1]  # >= 2 points per call
        w = np.r_[w, wn]
        v = np.r_[v, vn]
        order = np.argsort(w, kind="stable")
        w, v = w[order], v[order]
    return w, v


def criterion(name: str, sp, L, Q=None, w=None, *, refine: bool = True) -> CriterionResult:
    """A named criterion (E3, E6, E7, E8), verified between grid points on models.

    On a model the criterion is evaluated on ``w`` (default :func:`default_grid`) and then on a
    grid refined around its largest maxima (:func:`refined_curve`), so that the reported maximum
    is the curve's, not the grid's. On an FRF only the measured frequencies exist and are used.
    ``mimoilc design`` and ``mimoilc check`` report this, so the two agree on the same law.

    Parameters
    ----------
    name : {"E3", "E6", "E7", "E8"}
    sp, L, Q, w
        As in :func:`e3`.
    refine : bool
        Refine around the maxima (models only).

    Returns
    -------
    CriterionResult
        On the merged grid.

    Examples
    --------
    >>> from mimoilc import PreviewFilter, StateSpaceModel
    >>> g = StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0)
    >>> round(criterion("E3", g, PreviewFilter(StateSpaceModel.gain(1.0, 1.0))).max, 6)
    1.333333
    """
    fns = {"E3": e3, "E6": e6, "E7": e7, "E8": e8}
    key = str(name).upper()
    if key not in fns:
        raise OptionError(f"unknown criterion {name!r}; use E3, E6, E7 or E8")
    fn = fns[key]
    first = fn(sp, L, Q, w)
    if not refine or first.evaluated_on != "model":
        return first
    wr, vr = refined_curve(lambda x: fn(sp, L, Q, x).values, first.w)
    return CriterionResult(first.name, wr, vr, first.Ts, first.evaluated_on)


