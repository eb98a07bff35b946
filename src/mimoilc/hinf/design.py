"""H-infinity optimal learning filter with finite preview (E11), solved in state space.

Implements THEORY section 5: for a robustness filter ``Q = q I`` designed first,

    (E11)  Lbar = argmin_{Lbar in RH-inf} || Q (z^-p I - Lbar SP) ||_inf,    L = z^p Lbar,

as the discrete-time model-matching problem ``min || T1 - T2 K T3 ||_inf`` with
``T1 = W z^-p I``, ``T2 = W I``, ``T3 = SP`` and ``K = Lbar``. The zero-phase
``Q = q_c(z) q_c(1/z) I`` is replaced by the causal weight ``W = q_c^2 I``, which has the same
magnitude on the unit circle (``|W| = |q_c|^2 = Q``), so the cost is unchanged; ``Q = I`` gives
``W = I``. ``p = 0`` is the standard H-infinity ILC synthesis (De Roover and Bosgra, 2000).

The problem is solved in the equivalent ``X`` form (``X = W Lbar``; ``T2 = I``, so SB10DD's
assumption A3 holds for every weight and ``D12 = -I`` is perfectly conditioned)::

    min_{X in RH-inf} || W z^-p I - X SP ||_inf,        Lbar = W^-1 X,

which is one-to-one with E11 whenever ``W`` is bi-stable (stable, minimum phase, biproper).
Only ``|W|`` matters, so ``q_c`` is first replaced by its minimum-phase equivalent (zeros
outside the circle mirrored, leading delays dropped: same magnitude, exactly).

Generalised plant (``w``: exogenous input, ``u = X y``)::

           +---------------------------------------------+
    w ---->| z = W z^-p_eff w - u                        |----> z   (q)
    (q)    | y = SP1 w  (+ rho v, see regularisation)    |----> y   (p)
    u ---->|                                             |
    (q)    +---------------------------------------------+
             ^                                       |
             +-------------- X <---------------------+

Solution: gamma iteration (geometric bisection) with SLICOT SB10DD (discrete-time H-infinity,
Riccati equations; Green and Limebeer, section 8) through slycot. A level ``gamma`` counts as
feasible only when SB10DD returns a controller *and* the closed loop is Schur stable (here,
because ``P22 = 0`` and every plant block is stable, that is ``Lbar`` stable). ``control.hinfsyn``
is not used: it ignores the sampling time.

Exact reformulation of the singular problem (strictly proper ``SP``, ``D21 = 0``)
-------------------------------------------------------------------------------
If the first ``d`` Markov parameters of ``SP`` vanish, ``SP = z^-d SP1`` with the proper
``SP1 = (A, B, C A^d, C A^(d-1) B)``. On the unit circle ``|z^-d| = 1`` and a scalar delay
commutes with ``Lbar``, so

    || W (z^-p I - Lbar z^-d SP1) ||_inf = || W (z^-(p-d) I - Lbar SP1) ||_inf

and the *same* ``Lbar`` solves the problem with ``SP1`` and preview ``p - d``. This is done for
``d_abs = min(d, p)`` delays; it is exact and removes the singularity whenever ``d <= p`` and
``C A^(d-1) B`` has full row rank. Otherwise (``p < d``, rank-deficient first Markov parameter,
or ``p > q`` outputs) ``D21`` stays rank deficient and the stated regularisation
``y = SP1 w + rho v`` with an extra exogenous input ``v`` is used: it adds the column
``-rho W Lbar`` to the closed loop, so the regularised cost bounds the true one from above and
tends to it as ``rho -> 0``.

Weights with zeros on the unit circle (Butterworth): two-block route (default)
----------------------------------------------------------------------------
A low-pass Butterworth ``q_c`` has all its zeros at ``z = -1``: ``W^-1`` is unstable, the
``X = W Lbar`` substitution is not one-to-one and the infimum of E11 is not attained (it needs
``Lbar`` unbounded near ``w = pi``, where ``Q = 0``). For the printer model the infimum is about
``4e-16`` (``|W(a)| |a|^-p`` at the NMP zeros ``a = -1.44``), i.e. only a bound on the learning
gain makes the problem meaningful. The default is therefore the regular two-block problem
(``K = Lbar`` directly, exact ``W = q_mp^2``, no substitution)::

    gamma = min { g : || [ W (z^-p I - Lbar SP) ; c g V L SP ] ||_inf <= g },   V(z) = W(-z),

``V`` the weight mirrored about ``w = pi/2`` (a high-pass with ``V(1) = 0``, ``|V(-1)| = 1``).
``T2 = [W; c g V]`` has full column rank on the whole circle (SB10DD A3 holds although ``W``
has zeros at ``-1``); the gain block bounds ``|V L SP| <= 1 / c`` (``|L SP| <~ 1 / c`` above the
cut-off) and vanishes at low frequency. Because the first block is a sub-block,
``achieved_norm <= gamma`` always; the gain block is what separates them. Feasibility is
monotone in ``g`` (the block is relative to the level), so a scan over levels is meaningful.

Before that, ``SP`` is replaced by ``D_o SP`` with ``D_o`` the diagonal of inverse peak row
norms (exact: ``Q (z^-p I - Lbar' D_o SP)`` is E11 for ``Lbar = Lbar' D_o``; ``L SP`` and the
cost are unchanged).

SB10DD's admissibility tests are unreliable at levels ``1e-5 ||W||`` (it rejects levels above
levels it accepts, and returns "admissible" controllers that miss the level). A level therefore
counts only if SB10DD returns a controller, the closed loop is Schur stable *and* the stacked
norm verified on a (256-point, pole-enriched) screening grid is ``<= g``. The levels
``||W|| 10^-k`` (``k < n_scan``) are scanned downwards (stopping after two rejections below an
accepted level), then refined around the best one; the best candidates are re-verified on a
dense grid with refinement and the first whose dense norm is ``<= g`` is kept. If no level is
certified, levels above ``||W||`` (``Lbar = 0`` is feasible there) and two other exact
realisations of the same generalised plant (diagonally balanced, minimal) are scanned; if that
fails too, :func:`_fallback` uses the substitution route (``weight_eps = 1e-2``, then ``1e-1``)
and finally the convex route, and says so in ``regularisation.note`` and ``info["route"]``.
``W = q_mp^2`` is realised as ``q_mp`` cascaded with itself: the roots of ``q_mp``'s own
polynomials are accurate, those of ``b^2`` (double) or of ``Q = q^2`` (4-fold) lose half or
three quarters of the digits, which made SB10DD fail on Example 7 with a low cut-off. The reported ``gamma`` is that filter's verified stacked norm (a certified level of the
problem above), ``gamma_bounds[0]`` the largest level SB10DD rejected below it (not a
certificate: the rejection may be numerical), ``info["solver_limited"]`` flags a wide bracket.

The older substitution route (``weight_eps`` given): every unit-circle zero of ``q_c`` is moved
to ``(1 - weight_eps) z_0`` in ``W_eps`` (gain matched at the peak, ``|W / W_eps| <= 1``), and
``Lbar = W_eps^-1 X``. It has the closed form ``gamma_eps = |W_eps(a)| |a|^-p`` for one NMP zero
and ``achieved_norm <= gamma_eps``, but the gain of ``Lbar`` near ``w = pi`` grows like
``weight_eps^-(2 n)`` (``1e16`` for ``n = 4``, ``eps = 1e-2``): catastrophic rounding on badly
scaled plants such as the printer (reported 3.5e-4, achieved 1.9e-2 before this change).

Numerical range
---------------
SB10DD's Riccati equations become ill-conditioned when ``gamma`` is many orders of magnitude
below ``||W||_inf`` (for instance a low cut-off ``Q`` with NMP zeros near ``z = -1``). The
iteration then stops at the smallest level SB10DD can certify; the filter usually achieves
less than that. Both numbers are reported (``gamma`` and ``weighted_norm``), and a
:class:`HinfAccuracyWarning` is issued when the verified norm lies below the bracket.

References
----------
B. de Roover, O. H. Bosgra, "Synthesis of robust multivariable iterative learning controllers
with application to a wafer stage motion system", Int. J. Control 73(10) (2000) 968-979.
M. Green, D. J. N. Limebeer, Linear Robust Control, Prentice Hall, 1995.
SLICOT SB10DD documentation (slycot.sb10dd).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mimoilc.analysis.norms import NormResult, linf_norm
from mimoilc.core.filters import PreviewFilter, ZeroPhaseFilter
from mimoilc.core.systems import StateSpaceModel, as_model, check_same_ts
from mimoilc.errors import (
    DesignError,
    NonFiniteError,
    NotSquareError,
    ShapeError,
    UnstableSystemError,
)
from mimoilc.hinf.plant import (
    _INFO,
    _full_row_rank,
    _markov_delay,
    _mirror,
    _plant_variants,
    _sb10dd,
    generalised_plant,
    output_scaling,
    regularised_weight,
    weight_model,
)

__all__ = [
    "HinfAccuracyWarning",
    "HinfRegularisation",
    "HinfDesign",
    "design_hinf",
    "regularised_weight",
]


class HinfAccuracyWarning(UserWarning):
    """The gamma iteration could not certify levels that the computed filter achieves."""


# --------------------------------------------------------------------------- results
@dataclass(frozen=True)
class HinfRegularisation:
    """What was done to make E11 regular, and why.

    Attributes
    ----------
    delays_absorbed : int
        ``d_abs``: leading zero Markov parameters of ``SP`` absorbed (exact, ``SP = z^-d SP1``).
    effective_preview : int
        Preview of the problem handed to the solver, ``p - d_abs``.
    weight_eps : float
        Radial shift of the unit-circle zeros of ``q_c`` (0 if none were moved).
    weight_zeros_moved : int
        Number of zeros of ``q_c`` moved off the unit circle.
    rho : float
        Measurement regularisation ``y = SP1 w + rho v`` (0 if not needed).
    gain_weight : float
        ``c`` of the two-block route (unit-circle zeros in ``q_c``): the second block is
        ``c gamma V L SP`` with the mirrored weight ``V(z) = W(-z)`` (0 if not used).
    output_scaling : tuple of float
        Diagonal ``D_o`` of the exact output scaling ``SP -> D_o SP`` (empty if not used).
    note : str
        Plain-language summary.
    """

    delays_absorbed: int = 0
    effective_preview: int = 0
    weight_eps: float = 0.0
    weight_zeros_moved: int = 0
    rho: float = 0.0
    note: str = ""
    gain_weight: float = 0.0
    output_scaling: tuple = ()

    @property
    def exact(self) -> bool:
        """True if the solved problem equals E11 exactly (no weight shift, ``rho`` or gain block)."""
        return self.weight_zeros_moved == 0 and self.rho == 0.0 and self.gain_weight == 0.0

    def as_dict(self) -> dict:
        """Plain dict (for JSON)."""
        return dict(delays_absorbed=self.delays_absorbed,
                    effective_preview=self.effective_preview, weight_eps=self.weight_eps,
                    weight_zeros_moved=self.weight_zeros_moved, rho=self.rho, note=self.note,
                    gain_weight=self.gain_weight,
                    output_scaling=[float(x) for x in self.output_scaling], exact=self.exact)


@dataclass(frozen=True, eq=False)
class HinfDesign:
    """An H-infinity learning filter (E11) and what it achieves.

    Attributes
    ----------
    filter : PreviewFilter
        ``L = z^preview Lbar`` with ``Lbar`` causal and stable, shape ``(q, p)``.
    gamma : float
        Optimal level of the problem actually solved (regularised weight ``W_eps``, ``rho``):
        the smallest feasible gamma of the iteration (state space), or the optimal value of the
        gridded convex program (convex route).
    achieved_norm : float
        ``sup_w sigma_max(Q(e^jw) (I - L(e^jw) SP(e^jw)))`` with the true zero-phase ``Q``
        (E3 on the design model), verified on a dense grid with local refinement.
    achieved_worst_w : float
        Frequency [rad/sample] of ``achieved_norm``.
    weighted_norm : float
        Verified norm of the solved (regularised) closed loop,
        ``sup_w sigma_max([W_eps (e^-jwp I - Lbar SP), -rho W_eps Lbar])``; equals ``gamma`` up to
        the iteration tolerance.
    preview : int
        ``p`` [samples].
    method : str
        ``"sb10dd"`` or ``"convex"``.
    regularisation : HinfRegularisation
    stable : bool
        ``Lbar`` has all poles strictly inside the unit circle.
    unstable_zeros : ndarray of complex
        Transmission zeros of ``SP`` on or outside the unit circle (empty for FRF data).
    gamma_bounds : tuple of float
        ``(infeasible, feasible)`` levels bracketing the optimum (state space), or
        ``(gamma, gamma)`` for the convex route.
    n_iterations : int
        SB10DD calls (state space) or solver iterations (convex).
    info : dict
        Method-specific extras (e.g. basis size, grid size, solver status).
    """

    filter: PreviewFilter
    gamma: float
    achieved_norm: float
    achieved_worst_w: float
    weighted_norm: float
    preview: int
    method: str
    regularisation: HinfRegularisation
    stable: bool
    unstable_zeros: np.ndarray
    gamma_bounds: tuple[float, float]
    n_iterations: int
    info: dict = field(default_factory=dict)

    @property
    def lbar(self) -> StateSpaceModel:
        """The causal part ``Lbar``."""
        return self.filter.lbar

    @property
    def converges(self) -> bool:
        """E3 on the design model: ``achieved_norm < 1``."""
        return self.achieved_norm < 1.0


# --------------------------------------------------------------------------- helpers
def _check_preview(preview: Any) -> int:
    try:
        ok = int(preview) == preview and preview >= 0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ShapeError(f"preview must be an integer >= 0 samples, got {preview!r}")
    return int(preview)


def _check_q(q: ZeroPhaseFilter | None, n_channels: int, Ts: float) -> ZeroPhaseFilter:
    if q is None:
        return ZeroPhaseFilter.identity(n_channels, Ts)
    if not isinstance(q, ZeroPhaseFilter):
        raise ShapeError(f"q must be a ZeroPhaseFilter or None, got {type(q).__name__}")
    check_same_ts(Ts, q.Ts)
    if q.n_channels != n_channels:
        raise ShapeError(
            f"Q is {q.n_channels}x{q.n_channels} but SP has {n_channels} inputs (Q acts on f)"
        )
    return q


def check_positive(x: Any, name: str) -> float:
    """``float(x)`` if finite and > 0, else :class:`NonFiniteError` / :class:`ShapeError`."""
    x = float(x)
    if not np.isfinite(x):
        raise NonFiniteError(f"{name} must be finite, got {x!r}")
    if x <= 0:
        raise ShapeError(f"{name} must be > 0, got {x!r}")
    return x


def validate_sp(sp: Any) -> StateSpaceModel:
    """``as_model(sp)``, refusing unstable process sensitivities (E11 needs ``SP`` stable)."""
    sp = as_model(sp)
    if not sp.is_stable():
        raise UnstableSystemError(
            f"SP must be stable (spectral radius {sp.spectral_radius():.6g}); the closed loop "
            "of P and C is unstable"
        )
    return sp


def _poly_fr(c: np.ndarray, w: np.ndarray) -> np.ndarray:
    return np.polyval(np.asarray(c)[::-1], np.exp(-1j * w))


def error_response(lbar_fr: np.ndarray, sp_fr: np.ndarray, w: np.ndarray, preview: int,
                   weight: np.ndarray) -> np.ndarray:
    """``weight (e^-jwp I - Lbar SP)`` on a grid (E11 integrand), shape ``(n_freq, q, q)``.

    Parameters
    ----------
    lbar_fr : ndarray, shape (n_freq, q, p)
    sp_fr : ndarray, shape (n_freq, p, q)
    w : ndarray, shape (n_freq,)
        [rad/sample]
    preview : int
    weight : ndarray, shape (n_freq,)
        Scalar weight per frequency (``Q``, ``W`` or ``W_eps``), real or complex.
    """
    q = sp_fr.shape[2]
    E = np.exp(-1j * w * preview)[:, None, None] * np.eye(q) - lbar_fr @ sp_fr
    return weight[:, None, None] * E


def verify_design(lbar: StateSpaceModel, preview: int, sp_response, q: ZeroPhaseFilter,
                  poles: np.ndarray, w: np.ndarray | None = None) -> NormResult:
    """Verified ``sup_w sigma_max(Q (I - L SP))`` (E3 on the model) of ``L = z^p Lbar``.

    Parameters
    ----------
    lbar : StateSpaceModel
    preview : int
    sp_response : callable
        ``w -> SP(e^jw)``, shape ``(n_freq, p, q)``.
    q : ZeroPhaseFilter
        The true zero-phase ``Q`` (``|q_c|^2``, no regularisation).
    poles : ndarray
        Extra poles to enrich the verification grid around.
    w : ndarray, optional
        Grid to use instead of the default (e.g. an FRF's own grid).
    """
    def fr(ww):
        return error_response(lbar.freqresp(ww), sp_response(ww), ww, preview,
                              q.scalar_response(ww).astype(complex))

    allp = np.concatenate([lbar.poles(), np.atleast_1d(poles)])
    return linf_norm(fr, w, poles=allp, n_grid=1024, n_peaks=6)


def _design_two_block(sp, preview, q, b_mp, a_q, n_circle, gain_weight, rho, reduce,
                      n_scan, n_refine):
    """E11 with unit-circle zeros in ``q_c``: two-block problem, verified level scan (docstring)."""
    p_out, q_in = sp.shape
    Ts = sp.Ts
    w_s = np.linspace(0.0, np.pi, 512)
    do = output_scaling(sp, w_s)
    sps = StateSpaceModel(sp.A, sp.B, do[:, None] * sp.C, do[:, None] * sp.D, Ts)
    d_abs, sp1 = _markov_delay(sps, preview)
    p_eff = preview - d_abs
    rho = _measurement_rho(sp1, p_out, q_in, rho, 1.0)
    W = weight_model(b_mp, a_q, q_in, Ts)
    V = weight_model(_mirror(b_mp), _mirror(a_q), q_in, Ts)
    from mimoilc.core.linalg import enriched_grid as default_grid
    from mimoilc.core.linalg import sigma_max
    extra_poles = np.concatenate([sp.poles(), np.roots(a_q) if a_q.size > 1 else []])
    # screening grid for the scan (uniform + log near 0 + pole-enriched); the kept filter is
    # re-verified on a dense grid with local refinement in _finish_two_block
    wv = default_grid(256, extra_poles)
    Wf = (_poly_fr(b_mp, wv) / _poly_fr(a_q, wv)) ** 2
    Vf = (_poly_fr(_mirror(b_mp), wv) / _poly_fr(_mirror(a_q), wv)) ** 2
    S1 = sp1.freqresp(wv)
    zp = np.exp(-1j * wv * p_eff)[:, None, None] * np.eye(q_in)

    def stacked(lb_fr, g):
        LS = lb_fr @ S1
        F = Wf[:, None, None] * (zp - LS)
        G = (gain_weight * g) * Vf[:, None, None] * LS
        M = (_stack_rho(F, G, lb_fr, Wf, rho, g, gain_weight, Vf) if rho
             else np.concatenate([F, G], axis=1))
        return float(np.max(sigma_max(M)))

    plants, lazy, m1 = _plant_variants(sp1, p_eff, W, V, rho)
    zrows = slice(q_in, 2 * q_in)  # rows of the gain block z2 (scale c g)
    n_calls = 0
    tried: dict[tuple, Any] = {}

    def attempt(g, variant):
        nonlocal n_calls
        key = (variant, float(g))
        if key in tried:
            return tried[key]
        if variant not in plants:
            plants[variant] = lazy[variant]()
        A, B, C, D = plants[variant]
        C = C.copy()
        D = D.copy()
        C[zrows] *= gain_weight * g
        D[zrows] *= gain_weight * g
        n_calls += 1
        res = _sb10dd(A, B, C, D, m1, q_in, p_out, g)
        if isinstance(res, tuple):
            K = StateSpaceModel(*res, Ts)
            try:
                s = stacked(K.freqresp(wv), g)
            except (NonFiniteError, np.linalg.LinAlgError):
                s = np.inf
            out = (K, s) if s <= g * (1 + 1e-6) else None
        else:
            if res in (1, 2, 3, 4):
                raise DesignError(f"SB10DD: {_INFO[res]} (info={res})")
            out = None
        tried[key] = out
        return out

    g_top = 1.02 * float(np.max(np.abs(Wf)))
    cands = []  # (verified screening level s, g, variant, K)

    def scan(levels, variant, early_stop=True):
        misses = 0
        for g in levels:
            r = attempt(g, variant)
            if r is not None:
                cands.append((r[1], g, variant, r[0]))
                misses = 0
            else:
                misses += 1
                # levels far below the smallest accepted one are rarely certified by SB10DD
                if early_stop and cands and misses >= 2:
                    break

    scan(g_top * np.logspace(0.0, -float(n_scan - 1), n_scan), "plain")
    routes = ["plain"]
    if not cands:
        # nothing certified: levels above ||W|| (Lbar = 0 is feasible there, and SB10DD's
        # central controller is often much better than the level), then other realisations
        scan(g_top * np.array([np.sqrt(10.0), 10.0]), "plain", early_stop=False)
        for variant in ("balanced", "minimal"):
            if cands:
                break
            routes.append(variant)
            scan(g_top * np.r_[np.logspace(0.0, -float(n_scan - 1), n_scan),
                               np.sqrt(10.0), 10.0], variant)
    if not cands:
        raise DesignError(f"SB10DD found no admissible controller between "
                          f"{g_top * 10.0 ** -(n_scan - 1):.3g} and {10 * g_top:.3g} "
                          f"(realisations: {', '.join(routes)})")
    # local refinement around the best level (the oracle is not monotone at small gamma)
    best = min(cands, key=lambda c: c[0])
    step = 10.0
    for _ in range(n_refine):
        step = np.sqrt(step)
        g0, variant = best[1], best[2]
        for g in (g0 / step, g0 * step):
            r = attempt(g, variant)
            if r is not None:
                cands.append((r[1], g, variant, r[0]))
        best = min(cands, key=lambda c: c[0])
    cands.sort(key=lambda c: c[0])
    rejected = [k[1] for k, r in tried.items() if r is None and k[1] < best[1]]
    lo = max(rejected) if rejected else 0.0
    lbars = []
    for _s_c, g_c, variant, K in cands[:3]:  # best first; the caller verifies densely
        lb = StateSpaceModel(K.A, K.B * do[None, :], K.C, K.D * do[None, :], Ts)  # Lbar' D_o
        if reduce:
            lb = lb.minimal()
        lbars.append((lb, g_c, variant))
    return dict(lbars=lbars, do=do, d_abs=d_abs, p_eff=p_eff, rho=rho, W=W, V=V,
                n_calls=n_calls, lo=lo, extra_poles=extra_poles,
                n_states_plant=sp1.n_states + q_in * p_eff + W.n_states + V.n_states)


def _stack_rho(F, G, lb_fr, Wf, rho, g, gain_weight, Vf):
    """``[[F, -rho W Lbar], [G, rho c g V Lbar]]`` (measurement regularisation column)."""
    top = np.concatenate([F, -rho * Wf[:, None, None] * lb_fr], axis=2)
    bot = np.concatenate([G, rho * gain_weight * g * Vf[:, None, None] * lb_fr], axis=2)
    return np.concatenate([top, bot], axis=1)


def _measurement_rho(sp1, p_out, q_in, rho, ref_scale):
    """The measurement regularisation ``rho`` (0 if ``D21`` has full row rank)."""
    if _full_row_rank(sp1.D, ref_scale):
        return 0.0
    if rho is None:
        rho = 1e-4 * ref_scale
    rho = float(rho)
    if not np.isfinite(rho) or rho < 0:
        raise NonFiniteError("rho must be finite and >= 0")
    if rho == 0:
        if p_out > q_in:
            raise NotSquareError("a tall SP (p > q) makes E11 singular; pass rho > 0")
        raise DesignError(
            "SP1(inf) is rank deficient after absorbing delays (preview shorter than the "
            "delay of SP); pass rho > 0 or a longer preview"
        )
    return rho


def _finish_two_block(sp, preview, q, b_mp, a_q, n_circle, gain_weight, rho, reduce,
                      n_scan, n_refine) -> HinfDesign:
    r = _design_two_block(sp, preview, q, b_mp, a_q, n_circle, gain_weight, rho, reduce,
                          n_scan, n_refine)
    do = r["do"]
    q_in = sp.shape[1]
    rho = r["rho"]

    def make_fr(lbar, c2):
        """Solved and true E11 responses of ``lbar``, sharing ``Lbar SP`` per grid."""
        cache: dict[bytes, tuple] = {}

        def parts(ww):
            key = ww.tobytes()
            if key not in cache:
                cache.clear()
                lb = lbar.freqresp(ww)
                cache[key] = (lb, lb @ sp.freqresp(ww))
            return cache[key]

        def solved_fr(ww):
            lb, LS = parts(ww)
            wf = (_poly_fr(b_mp, ww) / _poly_fr(a_q, ww)) ** 2
            vf = (_poly_fr(_mirror(b_mp), ww) / _poly_fr(_mirror(a_q), ww)) ** 2
            F = wf[:, None, None] * (np.exp(-1j * ww * preview)[:, None, None] * np.eye(q_in)
                                     - LS)
            G = (c2 * vf)[:, None, None] * LS  # Lbar' SP' = Lbar SP: scaling-invariant
            M = np.concatenate([F, G], axis=1)
            if rho:
                lbs = lb / do[None, None, :]   # Lbar' = Lbar D_o^-1
                M = np.concatenate([M, np.concatenate(
                    [-rho * wf[:, None, None] * lbs, rho * (c2 * vf)[:, None, None] * lbs],
                    axis=1)], axis=2)
            return M

        def true_fr(ww):
            _, LS = parts(ww)
            E = np.exp(-1j * ww * preview)[:, None, None] * np.eye(q_in) - LS
            return q.scalar_response(ww).astype(complex)[:, None, None] * E

        return solved_fr, true_fr

    chosen = None
    for lbar, g_lvl, variant in r["lbars"]:
        solved_fr, true_fr = make_fr(lbar, gain_weight * g_lvl)
        allp = np.concatenate([lbar.poles(), r["extra_poles"]])
        solved = linf_norm(solved_fr, poles=allp, n_grid=1024, n_peaks=6)
        if chosen is None or solved.norm < chosen[1].norm:
            chosen = (lbar, solved, g_lvl, variant, true_fr, allp)
        if solved.norm <= g_lvl * (1 + 1e-6):  # certified: level solved.norm is feasible
            chosen = (lbar, solved, g_lvl, variant, true_fr, allp)
            break
    lbar, solved, g_lvl, variant, true_fr, allp = chosen
    certified = bool(solved.norm <= g_lvl * (1 + 1e-6))
    true_n = linf_norm(true_fr, poles=allp, n_grid=1024, n_peaks=6)
    notes = []
    if r["d_abs"]:
        notes.append(f"absorbed {r['d_abs']} delay(s) exactly: SP = z^-{r['d_abs']} SP1, "
                     f"solved with preview {r['p_eff']}")
    notes.append(f"exact output scaling SP -> D_o SP, Lbar = Lbar' D_o; q_c has {n_circle} "
                 f"unit-circle zero(s): two-block problem [W (z^-p I - Lbar SP); "
                 f"c gamma V L SP], V(z) = W(-z), c = {gain_weight:g}; gamma is the verified "
                 "norm of the solved closed loop")
    if variant != "plain":
        notes.append(f"SB10DD solved the {variant} realisation of the generalised plant")
    if rho:
        notes.append(f"singular D21 regularised with measurement term rho = {rho:.3g}")
    reg = HinfRegularisation(r["d_abs"], r["p_eff"], 0.0, 0, rho, "; ".join(notes),
                             gain_weight=gain_weight, output_scaling=tuple(float(x) for x in do))
    gamma = float(solved.norm)
    return HinfDesign(
        filter=PreviewFilter(lbar, preview),
        gamma=gamma,
        achieved_norm=true_n.norm,
        achieved_worst_w=true_n.worst_w,
        weighted_norm=gamma,
        preview=preview,
        method="sb10dd",
        regularisation=reg,
        stable=lbar.is_stable(),
        unstable_zeros=sp.unstable_zeros(),
        gamma_bounds=(float(r["lo"]), gamma),
        n_iterations=r["n_calls"],
        info=dict(route="two-block", realisation=variant, certified=certified,
                  n_states_plant=r["n_states_plant"],
                  n_states_lbar=lbar.n_states, weight_norm=1.0, sb10dd_level=float(g_lvl),
                  worst_w_solved=solved.worst_w, unit_circle_zeros=n_circle,
                  lbar_peak_gain=linf_norm(lbar, n_grid=256, n_peaks=2, xtol=1e-6).norm,
                  solver_limited=bool(r["lo"] > 0 and g_lvl / r["lo"] > 1.5)),
    )


def _fallback(sp, preview, q, exc, **kw) -> HinfDesign:
    """Routes tried, in order, when SB10DD certifies no level of the two-block problem.

    1. The substitution route ``Lbar = W_eps^-1 X`` (``weight_eps = 1e-2``, then ``1e-1``),
       single block, accepted if stable and ``achieved_norm <= gamma (1 + 1e-6)``.
    2. The convex route (:func:`mimoilc.hinf_convex.design_hinf_convex`, 40 FIR taps, 400
       frequencies, true ``Q``), whose ``gamma`` is replaced by its dense-grid verified norm.

    The regularisation note and ``info["route"]`` say which route produced the filter.
    """
    import dataclasses

    why = f"two-block route failed ({exc})"
    for eps in (1e-2, 1e-1):
        try:
            d = design_hinf(sp, preview, q, weight_eps=eps, **kw)
        except DesignError:
            continue
        if d.stable and d.achieved_norm <= d.gamma * (1 + 1e-6):
            reg = dataclasses.replace(d.regularisation,
                                      note=f"{why}; fallback: {d.regularisation.note}")
            return dataclasses.replace(d, regularisation=reg,
                                       info={**d.info, "route": "substitution (fallback)"})
    from mimoilc.hinf.convex import design_hinf_convex

    d = design_hinf_convex(sp, preview, q, n_taps=40, n_freq=400)
    reg = dataclasses.replace(d.regularisation, note=f"{why}; fallback: {d.regularisation.note}"
                              "; gamma is the dense-grid verified norm")
    g = max(d.achieved_norm, d.weighted_norm)
    return dataclasses.replace(d, regularisation=reg, gamma=g, gamma_bounds=(d.gamma, g),
                               info={**d.info, "route": "convex (fallback)"})


# --------------------------------------------------------------------------- design
def design_hinf(
    sp: Any,
    preview: int,
    q: ZeroPhaseFilter | None = None,
    *,
    tol: float = 1e-6,
    weight_eps: float | None = None,
    rho: float | None = None,
    max_iter: int = 200,
    reduce: bool = True,
    gain_weight: float = 1.0,
    n_scan: int = 9,
    n_refine: int = 3,
) -> HinfDesign:
    """H-infinity optimal learning filter with preview (E11) by gamma iteration on SB10DD.

    Parameters
    ----------
    sp : StateSpaceModel or anything :func:`mimoilc.systems.as_model` accepts
        Process sensitivity ``SP`` (p x q), discrete-time and stable.
    preview : int
        Preview ``p >= 0`` [samples]; ``L = z^p Lbar``.
    q : ZeroPhaseFilter, optional
        Robustness filter ``Q = q_c(z) q_c(1/z) I_q``; ``None`` means ``Q = I`` (``W = I``).
    tol : float
        Relative tolerance of the gamma iteration: it stops when
        ``gamma_feasible / gamma_infeasible - 1 <= tol``.
    weight_eps : float, optional
        Only for weights with unit-circle zeros (Butterworth). ``None`` (default): the two-block
        route (module docstring). A value in ``(0, 1)``: the older substitution route
        ``Lbar = W_eps^-1 X`` with the zeros moved to radius ``1 - weight_eps`` (exact closed
        form for one NMP zero, but ``Lbar`` grows like ``weight_eps^-(2n)`` near ``w = pi``).
    gain_weight : float
        ``c > 0`` of the two-block route: the second block ``c gamma V L SP`` bounds
        ``|V L SP| <= 1 / c``.
    n_scan, n_refine : int
        Two-block route: decades scanned below ``||W||_inf`` and local refinement rounds.
    rho : float, optional
        Measurement regularisation for a problem that stays singular after absorbing delays;
        default ``1e-4 * ||SP||_inf`` when needed, ignored otherwise. ``0`` refuses to regularise.
    max_iter : int
        Maximum number of SB10DD calls.
    reduce : bool
        Replace ``Lbar`` by a minimal realisation (SLICOT TB01PD); the verified norms are
        always those of the returned filter.

    Returns
    -------
    HinfDesign
        ``method = "sb10dd"``.

    Raises
    ------
    ContinuousTimeError, SamplingTimeError, NonFiniteError
        Bad model or time base; ``Ts`` of ``q`` different from that of ``SP``.
    UnstableSystemError
        ``SP`` unstable.
    ShapeError
        Negative or non-integer preview; ``Q`` of the wrong size; bad tolerances.
    NotSquareError
        A tall ``SP`` (``p > q``) with ``rho = 0``.
    DesignError
        SB10DD cannot solve the problem (e.g. ``SP`` has a zero on the unit circle), or a
        singular problem with ``rho = 0``.

    Notes
    -----
    The problem is solved in the ``X = W_eps Lbar`` form, ``min_X || W_eps z^-p I - X SP ||``
    over stable ``X`` (``T2 = I``), then ``Lbar = W_eps^-1 X``. Without unit-circle zeros in
    ``q_c``, ``W_eps = W`` and the design is exact; with them (Butterworth) ``gamma`` is the
    optimum for ``W_eps`` and ``achieved_norm <= gamma`` (module docstring).

    References
    ----------
    THEORY.md section 5, E11 (and E3 for ``achieved_norm``).
    """
    sp = validate_sp(sp)
    preview = _check_preview(preview)
    p_out, q_in = sp.shape
    q = _check_q(q, q_in, sp.Ts)
    tol = check_positive(tol, "tol")
    if weight_eps is not None:
        weight_eps = check_positive(weight_eps, "weight_eps")
        if weight_eps >= 1:
            raise ShapeError("weight_eps must be < 1")
    b_mp0, _, a_q0, n_circle = regularised_weight(q, 1e-2)
    if n_circle and weight_eps is None:
        gw = check_positive(gain_weight, "gain_weight")
        try:
            return _finish_two_block(sp, preview, q, b_mp0, a_q0, n_circle, gw, rho, reduce,
                                     int(n_scan), int(n_refine))
        except DesignError as exc:
            if "no admissible" not in str(exc):
                raise
            return _fallback(sp, preview, q, exc, tol=tol, rho=rho, max_iter=max_iter,
                             reduce=reduce)
    if weight_eps is None:
        weight_eps = 1e-2  # unused: no unit-circle zeros

    # exact delay absorption (singular D21)
    d_abs, sp1 = _markov_delay(sp, preview)
    p_eff = preview - d_abs
    ref_scale = linf_norm(sp, n_grid=512, n_peaks=2, xtol=1e-6).norm or 1.0
    rho = _measurement_rho(sp1, p_out, q_in, rho, ref_scale)

    b_mp, b_eps, a_q, n_moved = regularised_weight(q, weight_eps)
    W = weight_model(b_eps, a_q, q_in, sp.Ts)  # W_eps (= W if no unit-circle zeros)
    notes = []
    if d_abs:
        notes.append(f"absorbed {d_abs} delay(s) exactly: SP = z^-{d_abs} SP1, "
                     f"solved with preview {p_eff}")
    if n_moved:
        notes.append(f"Lbar = W_eps^-1 X with {n_moved} unit-circle zero(s) of q_c moved to "
                     f"radius 1 - {weight_eps:g} in W_eps")
    if rho:
        notes.append(f"singular D21 regularised with measurement term rho = {rho:.3g}")
    reg = HinfRegularisation(d_abs, p_eff, weight_eps if n_moved else 0.0, n_moved, rho,
                             "; ".join(notes) or "none (regular problem)")

    A, B, C, D, m1 = generalised_plant(sp1, p_eff, W, rho)
    ncon, nmeas = q_in, p_out

    # gamma iteration. X = 0 achieves ||W||_inf, so any gamma above it is feasible.
    w_chk = np.linspace(0.0, np.pi, 4097)
    g_T1 = float(np.max(np.abs(_poly_fr(b_eps, w_chk) / _poly_fr(a_q, w_chk)) ** 2))
    hi = 1.02 * g_T1
    n_iter = 0
    K = None
    for _ in range(8):
        n_iter += 1
        res = _sb10dd(A, B, C, D, m1, ncon, nmeas, hi)
        if isinstance(res, tuple):
            K = res
            break
        if res in _INFO:
            raise DesignError(f"SB10DD: {_INFO[res]} (info={res})")
        hi *= 2.0
    if K is None:
        raise DesignError(f"SB10DD found no admissible controller up to gamma = {hi:g}")
    lo = 1e-8 * hi
    n_iter += 1
    res = _sb10dd(A, B, C, D, m1, ncon, nmeas, lo)
    if isinstance(res, tuple):
        K, hi, lo = res, lo, 0.0
    else:
        while hi / lo - 1.0 > tol and n_iter < max_iter:
            mid = np.sqrt(lo * hi)
            n_iter += 1
            res = _sb10dd(A, B, C, D, m1, ncon, nmeas, mid)
            if isinstance(res, tuple):
                K, hi = res, mid
            else:
                lo = mid

    X = StateSpaceModel(*K, sp.Ts)
    # solved closed loop [W_eps z^-p I - X SP, -rho X]: verified, equals gamma up to tol
    def solved_fr(ww):
        we = (_poly_fr(b_eps, ww) / _poly_fr(a_q, ww)) ** 2
        E = we[:, None, None] * np.exp(-1j * ww * preview)[:, None, None] * np.eye(q_in) \
            - X.freqresp(ww) @ sp.freqresp(ww)
        if rho:
            E = np.concatenate([E, -rho * X.freqresp(ww)], axis=2)
        return E

    extra_poles = np.concatenate([sp.poles(), np.roots(a_q) if a_q.size > 1 else []])
    solved = linf_norm(solved_fr, poles=np.concatenate([X.poles(), extra_poles]),
                       n_grid=1024, n_peaks=6)
    if b_eps.size > 1 or a_q.size > 1:
        lbar = weight_model(a_q, b_eps, q_in, sp.Ts) @ X  # W_eps^-1 X, W_eps^-1 = (a/b_eps)^2
    else:
        lbar = X.scaled(1.0 / (b_eps[0] / a_q[0]) ** 2)
    if reduce:
        lbar = lbar.minimal()
    if solved.norm < lo * (1.0 - 1e-6):
        warnings.warn(
            f"SB10DD could not certify levels below {hi:.4g} (gamma / ||W|| = {hi / g_T1:.2g}); "
            f"the filter achieves {solved.norm:.4g}", HinfAccuracyWarning, stacklevel=2)
    true_n = verify_design(lbar, preview, sp.freqresp, q, extra_poles)
    return HinfDesign(
        filter=PreviewFilter(lbar, preview),
        gamma=float(hi),
        achieved_norm=true_n.norm,
        achieved_worst_w=true_n.worst_w,
        weighted_norm=solved.norm,
        preview=preview,
        method="sb10dd",
        regularisation=reg,
        stable=lbar.is_stable(),
        unstable_zeros=sp.unstable_zeros(),
        gamma_bounds=(float(lo), float(hi)),
        n_iterations=n_iter,
        info=dict(n_states_plant=A.shape[0], n_states_lbar=lbar.n_states,
                  weight_norm=g_T1, worst_w_solved=solved.worst_w,
                  lbar_peak_gain=linf_norm(lbar, n_grid=256, n_peaks=2, xtol=1e-6).norm,
                  solver_limited=bool(solved.norm < lo * (1.0 - 1e-6))),
    )
