"""Convergence criteria (E3, E6, E7, E8) and fixed points (E4, E5), on models and FRF data.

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

from dataclasses import dataclass

import numpy as np

from mimoilc._compat import UNSET, renamed
from mimoilc._validate import require_memory
from mimoilc.analysis.lifted import lifted_operator
from mimoilc.core.filters import PreviewFilter, ZeroPhaseFilter
from mimoilc.core.frf import FRF, as_frf, is_frd, response_on
from mimoilc.core.integrators import IntegratorFactor, deflate, deflate_response
from mimoilc.core.linalg import default_grid, sigma_max
from mimoilc.core.systems import check_same_ts
from mimoilc.errors import NonFiniteError, OptionError, ResourceError, ShapeError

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
    "lifted_convergence",
    "lifted_fixed_point",
    "criterion",
    "refined_curve",
    "format_criterion",
]


#: Largest ``N q`` of a dense finite-trial check (:func:`lifted_convergence`): beyond it the
#: ``O((N q)^3)`` eigenvalue problem takes more than a few minutes.
MAX_DENSE_LIFTED_ORDER = 4000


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


def e3(sp, L, Q=None, w=None) -> CriterionResult:
    """E3: ``sigma_max(Q (I - L SP))`` per frequency (sufficient for monotonic convergence).

    Parameters
    ----------
    sp : model or FRF, p x q
        Process sensitivity (design model, true plant or measurement).
    L : PreviewFilter or model or FRF, q x p
    Q : ZeroPhaseFilter or model or FRF, q x q, optional (``None`` = identity)
    w : ndarray, optional
        Grid [rad/sample]; an FRF's own grid by default, else :func:`default_grid`.

    Examples
    --------
    The exact inverse of ``SP = 0.5 / (z - 0.5)`` (preview 1) meets E3 with ``Q = I``:

    >>> from mimoilc import StateSpaceModel, design_zpetc, e3
    >>> sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3)
    >>> r = e3(sp, design_zpetc(sp).filter)
    >>> r.holds, r.max < 1e-12
    (True, True)
    """
    w, G, Ld, Qd, Ts, kind = frequency_data(sp, L, Q, w)
    q = G.shape[2]
    return CriterionResult("E3", w, sigma_max(Qd @ (np.eye(q) - Ld @ G)), Ts, kind)


def e6(sp, L, Q=None, w=None) -> CriterionResult:
    """E6: ``sigma_max(Q (I - L diag(SP)))``: convergence when interaction is ignored.

    For diagonal ``L`` and ``Q`` this is ``max_i |Q_i (1 - L_i SP_ii)|``; sufficient only for
    SISO (theory pages: Multi-loop ILC). ``SP`` must be square.

    Parameters
    ----------
    sp : model or FRF, p x q
        Process sensitivity (design model, true plant or measurement).
    L : PreviewFilter or model or FRF, q x p
    Q : ZeroPhaseFilter or model or FRF, q x q, optional (``None`` = identity)
    w : ndarray, optional
        Grid [rad/sample]; an FRF's own grid by default, else :func:`default_grid`.

    Returns
    -------
    CriterionResult
    """
    w, G, Ld, Qd, Ts, kind = frequency_data(sp, L, Q, w)
    if G.shape[1] != G.shape[2]:
        raise ShapeError("E6 needs a square SP")
    q = G.shape[2]
    Gd = np.einsum("fii->fi", G)[:, :, None] * np.eye(q)
    return CriterionResult("E6", w, sigma_max(Qd @ (np.eye(q) - Ld @ Gd)), Ts, kind)


def e7(sp, L, Q=None, w=None) -> CriterionResult:
    """E7: ``sigma_max(Q (I - L diag(SP)) - Q L SP_nd)``: the true MIMO condition (= E3).

    Written in the multi-loop form to show the interaction term ``Q L SP_nd`` explicitly.

    Parameters
    ----------
    sp : model or FRF, p x q
        Process sensitivity (design model, true plant or measurement).
    L : PreviewFilter or model or FRF, q x p
    Q : ZeroPhaseFilter or model or FRF, q x q, optional (``None`` = identity)
    w : ndarray, optional
        Grid [rad/sample]; an FRF's own grid by default, else :func:`default_grid`.

    Returns
    -------
    CriterionResult
    """
    w, G, Ld, Qd, Ts, kind = frequency_data(sp, L, Q, w)
    if G.shape[1] != G.shape[2]:
        raise ShapeError("E7 needs a square SP")
    q = G.shape[2]
    Gd = np.einsum("fii->fi", G)[:, :, None] * np.eye(q)
    X = Qd @ (np.eye(q) - Ld @ Gd) - Qd @ Ld @ (G - Gd)
    return CriterionResult("E7", w, sigma_max(X), Ts, kind)


def e8(sp, L, Q: ZeroPhaseFilter | None = None, w=None, *, q=UNSET) -> CriterionResult:
    """E8: ``|q(e^{jw})| sigma_max(I - L SP)`` for a scalar robustness filter ``Q = q I``.

    Robust by design: it bounds E3 whatever the structure of ``L``. ``q=`` is the deprecated
    spelling of ``Q``.

    Parameters
    ----------
    sp : model or FRF, p x q
        Process sensitivity (design model, true plant or measurement).
    L : PreviewFilter or model or FRF, q x p
    Q : ZeroPhaseFilter, optional
        The scalar robustness filter ``Q = q I``; ``None`` means ``Q = I``.
    w : ndarray, optional
        Grid [rad/sample]; an FRF's own grid by default, else :func:`default_grid`.
    q : ZeroPhaseFilter, optional
        Deprecated name of ``Q``.

    Returns
    -------
    CriterionResult
    """
    q = renamed(Q, q, new_name="Q", old_name="q", where="e8")
    w, G, Ld, _, Ts, kind = frequency_data(sp, L, None, w)
    qn = G.shape[2]
    base = sigma_max(np.eye(qn) - Ld @ G)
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


@dataclass(frozen=True, eq=False)
class FixedPoint:
    """Fixed points of the ILC loop in the frequency domain (E4, E5).

    Attributes
    ----------
    w : ndarray, shape (n_freq,)
    f_map : ndarray, shape (n_freq, q, p)
        ``(I - Q (I - L SP))^-1 Q L S``: ``f_inf = f_map r`` (E4).
    e_map : ndarray, shape (n_freq, p, p)
        ``(I - SP (I - Q (I - L SP))^-1 Q L) S``: ``e_inf = e_map r`` (E5).
    Ts : float
    """

    w: np.ndarray
    f_map: np.ndarray
    e_map: np.ndarray
    Ts: float

    def error_gain(self) -> np.ndarray:
        """``sigma_max(e_map)`` per frequency: the worst-case asymptotic error per unit reference."""
        return sigma_max(self.e_map)


def fixed_points(sp, L, Q=None, s=None, w=None) -> FixedPoint:
    """E4 and E5 on a grid, for a design that satisfies E3.

    Parameters
    ----------
    sp : model or FRF, p x q
    L, Q : filters (see :func:`e3`)
    s : model or FRF, p x p, optional
        Sensitivity; ``None`` means ``S = I`` (maps ``S r`` instead of ``r``).
    w : ndarray, optional
    """
    w, G, Ld, Qd, Ts, kind = frequency_data(sp, L, Q, w, min_points=1)
    p, q = G.shape[1:]
    Sd = _filter_data(s, w, Ts, p, "S")
    M = np.eye(q) - Qd @ (np.eye(q) - Ld @ G)
    factor = getattr(L, "integrators", None)
    if factor is not None:  # factored: G = D^-1 SP, Ld = L D; L S = Ld (D^-1 S)
        dw = factor.response(w)[:, :, None]
        st = None if s is None or kind == "frf" else deflate(s, factor)
        with np.errstate(divide="ignore", invalid="ignore"):
            St = st.freqresp(w) if st is not None else Sd / dw
            F = np.linalg.solve(M, Qd @ Ld @ St)
            Einf = Sd - (dw * G) @ F
        return FixedPoint(w, F, Einf, Ts)
    F = np.linalg.solve(M, Qd @ Ld @ Sd)
    Einf = (np.eye(p) - G @ np.linalg.solve(M, Qd @ Ld)) @ Sd
    return FixedPoint(w, F, Einf, Ts)


@dataclass(frozen=True, eq=False)
class LiftedConvergence:
    """Convergence facts for trials of ``N`` samples, each true or absent.

    Attributes
    ----------
    n_samples : int
    norm : float
        ``||Q_N (I - L_N SP_N)||_2``: exact (``method == "dense"``) or the Lanczos estimate, which
        is a certified lower bound (``method == "operator"``). Below 1 means monotonic
        convergence of ``||f_j||_2`` (and of the error's distance to its limit) for this ``N``.
    spectral_radius : float or None
        Exact (dense) or the Arnoldi estimate (operator; not a certificate, ``None`` if ARPACK
        did not converge). ``< 1`` iff the trial-to-trial iteration converges at all.
    method : {"dense", "operator"}
        Dense lifted matrices, or the ``O(N)`` operator (:mod:`mimoilc.analysis.trialmap`).
    norm_bound : float or None
        Upper bound on the norm: the norm itself (dense), a deterministic bound (symbol peak
        plus the exact finite-rank edge correction) or a probabilistic Lanczos bound.
    bound : {"exact", "deterministic", "probabilistic", "none"}
    failure_probability : float
        Probability that the probabilistic bound is wrong (0 otherwise).
    """

    n_samples: int
    norm: float
    spectral_radius: float | None
    method: str = "dense"
    norm_bound: float | None = None
    bound: str = "exact"
    failure_probability: float = 0.0

    @property
    def monotonic(self) -> bool | None:
        """True if the norm is shown below 1, False if shown at or above 1, else ``None``."""
        if self.method == "dense":
            return self.norm < 1.0
        if self.norm_bound is not None and self.norm_bound < 1.0:
            return True
        return False if self.norm >= 1.0 else None

    @property
    def converges(self) -> bool | None:
        """True if the spectral radius is shown below 1 (dense: exact; operator: through the
        norm bound), False if shown at or above 1 (dense only), else ``None`` (not certified)."""
        if self.method == "dense":
            return self.spectral_radius < 1.0
        if self.norm_bound is not None and self.norm_bound < 1.0:
            return True
        return None

    def describe(self) -> str:
        """One line: norm (and bound), spectral radius, verdict."""
        head = f"N = {self.n_samples}: ||Q_N (I - L_N SP_N)||_2 "
        if self.method == "dense":
            head += f"= {self.norm:.7g}, spectral radius {self.spectral_radius:.7g} (dense)"
        else:
            bound = ("no upper bound" if self.norm_bound is None else
                     f"<= {self.norm_bound:.7g} ({self.bound}"
                     + (f", failure probability {self.failure_probability:.0e})"
                        if self.bound == "probabilistic" else ")"))
            rho = ("not computed" if self.spectral_radius is None
                   else f"about {self.spectral_radius:.7g} (Arnoldi estimate)")
            head += f">= {self.norm:.7g}, {bound}; spectral radius {rho}"
        verdict = {True: "converges", False: "diverges", None: "convergence not certified"}[
            self.converges]
        if self.monotonic:
            verdict += ", monotonically"
        elif self.monotonic is False and self.converges:
            verdict += ", not monotonically"
        return f"{head} -> {verdict}"


#: ``N q`` up to which ``method="auto"`` uses the dense lifted matrices (exact, seconds).
AUTO_DENSE_ORDER = 1000


def lifted_convergence(sp, L: PreviewFilter, Q: ZeroPhaseFilter | None,
                       n_samples: int, method: str = "auto") -> LiftedConvergence:
    """Finite-``N`` check of E2: norm and spectral radius of ``Q_N (I - L_N SP_N)`` (theory
    pages: Finite trials).

    ``method="dense"`` forms the lifted matrices: exact, ``O((N q)^3)`` time and
    ``O((N q)^2)`` memory, refused (:class:`ResourceError`, with the estimate) above
    :data:`MAX_DENSE_LIFTED_ORDER` or the memory limit. ``method="operator"`` never forms them
    (:func:`mimoilc.analysis.trialmap.operator_verdict`, ``O(N)`` memory): Lanczos estimates plus
    an upper bound on the norm, which is what a verdict rests on. ``"auto"`` (default) is dense
    for ``N q <=`` :data:`AUTO_DENSE_ORDER`, else the operator, falling back to dense when the
    operator's bound does not decide and the dense problem is allowed.

    Parameters
    ----------
    sp : model, p x q
        Process sensitivity of the check (a model: the trial map needs its time response).
    L : PreviewFilter, q x p
    Q : ZeroPhaseFilter, q x q, or None
        ``None`` means ``Q = I``.
    n_samples : int
        Trial length ``N`` [samples].
    method : {"auto", "dense", "operator"}
        How the trial map is evaluated (see above).

    Returns
    -------
    LiftedConvergence

    Examples
    --------
    >>> from mimoilc import StateSpaceModel, PreviewFilter, ZeroPhaseFilter
    >>> sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3)
    >>> L = PreviewFilter(StateSpaceModel.gain(1.0, 1e-3), 1)
    >>> Q = ZeroPhaseFilter.butterworth(2, 1.0, 1, 1e-3)
    >>> lifted_convergence(sp, L, Q, 100).converges
    True

    With ``Q = I`` and a preview the last sample never learns (eigenvalue exactly 1):

    >>> float(lifted_convergence(sp, L, None, 100).spectral_radius)
    1.0
    """
    from mimoilc._validate import integer

    n_samples = integer(n_samples, "trial length", minimum=1)
    if method not in ("auto", "dense", "operator"):
        raise OptionError(f"method must be 'auto', 'dense' or 'operator', got {method!r}")
    q = (L.shape[0] if hasattr(L, "shape") else 1)
    n = n_samples * q
    need = 6.0 * 8 * n * n
    what = (f"the finite-trial check (N = {n_samples}, a {n} x {n} trial map, its SVD and "
            "eigenvalues)")
    try:
        require_memory(need, what)
        dense_ok = n <= MAX_DENSE_LIFTED_ORDER
    except ResourceError:
        dense_ok = False
    if method == "operator" or (method == "auto" and n > AUTO_DENSE_ORDER
                                and n_samples > L.preview):
        from mimoilc.analysis.trialmap import operator_verdict

        lc = LiftedConvergence(int(n_samples), method="operator", **operator_verdict(
            sp, L, Q, n_samples))
        if method == "operator" or lc.monotonic or not dense_ok:
            return lc
    require_memory(need, what)
    if n > MAX_DENSE_LIFTED_ORDER:
        raise ResourceError(
            f"the finite-trial check of N = {n_samples} samples is a dense {n} x {n} eigenvalue "
            f"problem (O(n^3), about {2.5e1 * n ** 3 / 1e10 / 60:.3g} min at 10 GFLOP/s); the "
            f"limit is n = N q <= {MAX_DENSE_LIFTED_ORDER}: use a shorter --trial-length"
        )
    M = lifted_operator(sp, L, Q, n_samples)
    norm = float(np.linalg.norm(M, 2))
    return LiftedConvergence(int(n_samples), norm, float(np.max(np.abs(np.linalg.eigvals(M)))),
                             "dense", norm, "exact", 0.0)


def lifted_fixed_point(problem, L: PreviewFilter, Q: ZeroPhaseFilter | None):
    """Exact fixed point of E2 for the problem's finite trial (lifted E4, E5).

    ``f_inf = (I - Q_N (I - L_N SP_N))^-1 Q_N L_N S r`` and ``e_inf = S r - SP_N f_inf`` with the
    lifted (block Toeplitz) operators of :mod:`mimoilc.lifted`; meaningful when the lifted map's
    spectral radius is below 1 (:func:`lifted_convergence`). Cost ``O((N q)^3)``.

    Parameters
    ----------
    problem : mimoilc.trials.IlcProblem
    L, Q : filters

    Returns
    -------
    (f_inf, e_inf) : ndarrays shaped (N, q) and (N, p)
    """
    from mimoilc.analysis.lifted import lifted_model, lifted_preview, lifted_zero_phase

    sp = problem.sp
    N = problem.n_samples
    p, q = sp.shape
    e0 = problem.initial_error()
    SPn = lifted_model(sp, N)
    Ln = lifted_preview(L, N)
    Qn = np.eye(N * q) if Q is None else lifted_zero_phase(Q, N)
    M = np.eye(N * q) - Qn @ (np.eye(N * q) - Ln @ SPn)
    f = np.linalg.solve(M, Qn @ (Ln @ e0.ravel()))
    e = e0.ravel() - SPn @ f
    return f.reshape(N, q), e.reshape(N, p)
