"""Two-block route of E11 for weights with zeros on the unit circle (Butterworth ``q_c``).

Solves (see :mod:`mimoilc.hinf.design` for the derivation)::

    gamma = min { g : || [ W (z^-p I - Lbar SP) ; c g V L SP ] ||_inf <= g },   V(z) = W(-z),

on the exactly output-scaled ``D_o SP`` by a verified scan of SB10DD levels
(:func:`scan_levels`), then re-verifies the best candidates densely and builds the design
(:func:`design_two_block`). The problem is one frozen :class:`TwoBlockProblem`; the scan hands
its result over as a frozen :class:`TwoBlockScan`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mimoilc.analysis.norms import linf_norm
from mimoilc.core.filters import ZeroPhaseFilter
from mimoilc.core.linalg import enriched_grid, sigma_max
from mimoilc.core.systems import StateSpaceModel
from mimoilc.errors import DesignError, NonFiniteError
from mimoilc.hinf.plant import (
    SB10DD_INFO,
    markov_delay,
    measurement_rho,
    mirror,
    output_scaling,
    p22_vanishes,
    plant_variants,
    poly_fr,
    solve_sb10dd,
    spectral_radius,
    weight_model,
)
from mimoilc.hinf.result import HinfDesign, HinfRegularisation, make_design

# Internals of mimoilc.hinf.design_hinf (its two-block route); importable, not part of the API.
__all__: list[str] = []


@dataclass(frozen=True)
class TwoBlockProblem:
    """The validated inputs of the two-block route.

    Attributes
    ----------
    sp : StateSpaceModel
        Stable process sensitivity ``SP`` (p x q).
    preview : int
        ``p`` [samples].
    Q : ZeroPhaseFilter
        True zero-phase robustness filter (for ``achieved_norm``).
    b_mp, a_q : ndarray
        Numerator (minimum phase) and denominator of ``q_mp``, ascending powers of ``z^-1``;
        ``W = (b_mp / a_q)^2``.
    n_circle : int
        Unit-circle zeros of ``q_c``.
    gain_weight : float
        ``c`` of the gain block ``c g V L SP``.
    rho : float or None
        Measurement regularisation as given by the caller (``None``: default when needed).
    reduce : bool
        Minimal realisation of ``Lbar``.
    n_scan, n_refine : int
        Decades scanned below ``||W||_inf`` and local refinement rounds.
    tol : float
        Relative tolerance of accepting a level: a level ``g`` counts when the verified
        stacked norm is ``<= g (1 + tol)``.
    max_iter : int
        Budget of SB10DD calls of the scan (levels beyond it are not tried).
    """

    sp: StateSpaceModel
    preview: int
    Q: ZeroPhaseFilter
    b_mp: np.ndarray
    a_q: np.ndarray
    n_circle: int
    gain_weight: float
    rho: float | None
    reduce: bool
    n_scan: int
    n_refine: int
    tol: float = 1e-6
    max_iter: int = 200


@dataclass(frozen=True)
class TwoBlockScan:
    """What the level scan found.

    Attributes
    ----------
    lbars : list of (StateSpaceModel, float, str)
        Up to three candidates ``(Lbar, level, realisation)``, best screening norm first.
    do : ndarray, shape (p,)
        Output scaling ``D_o``.
    d_abs, p_eff : int
        Delays absorbed exactly and the preview handed to SB10DD.
    rho : float
        Measurement regularisation used (0 if none).
    n_calls : int
        SB10DD calls.
    lo : float
        Largest rejected level below the best accepted one (0 if none).
    extra_poles : ndarray
        Poles of ``SP`` and of the weight, for grid enrichment.
    n_states_plant : int
        States of the generalised plant.
    """

    lbars: list
    do: np.ndarray
    d_abs: int
    p_eff: int
    rho: float
    n_calls: int
    lo: float
    extra_poles: np.ndarray
    n_states_plant: int


def _stack_rho(F, G, lb_fr, Wf, rho, g, gain_weight, Vf):
    """``[[F, -rho W Lbar], [G, rho c g V Lbar]]`` (measurement regularisation column)."""
    top = np.concatenate([F, -rho * Wf[:, None, None] * lb_fr], axis=2)
    bot = np.concatenate([G, rho * gain_weight * g * Vf[:, None, None] * lb_fr], axis=2)
    return np.concatenate([top, bot], axis=1)


def _sigma_max_two_columns(M: np.ndarray) -> np.ndarray:
    """Largest singular value of each ``(m, 2)`` matrix of a stack, shape ``(n,)``.

    ``sigma_max^2`` is the largest eigenvalue of the 2x2 Gram matrix ``[[a, b], [b*, d]]``,
    ``(a + d) / 2 + hypot((a - d) / 2, |b|)`` (a sum of non-negative terms: no cancellation
    for the largest root; ``hypot`` does not square the squares); a batched SVD of the 4x2
    stacks costs ten times more.
    """
    c0, c1 = M[:, :, 0], M[:, :, 1]
    a = np.sum(c0.real ** 2 + c0.imag ** 2, axis=1)
    d = np.sum(c1.real ** 2 + c1.imag ** 2, axis=1)
    b = np.abs(np.sum(np.conj(c0) * c1, axis=1))
    return np.sqrt(0.5 * (a + d) + np.hypot(0.5 * (a - d), b))


def scan_levels(pr: TwoBlockProblem) -> TwoBlockScan:
    """E11 with unit-circle zeros in ``q_c``: two-block problem, verified level scan."""
    sp, preview, b_mp, a_q = pr.sp, pr.preview, pr.b_mp, pr.a_q
    gain_weight, n_scan, n_refine = pr.gain_weight, pr.n_scan, pr.n_refine
    p_out, q_in = sp.shape
    Ts = sp.Ts
    w_s = np.linspace(0.0, np.pi, 512)
    do = output_scaling(sp, w_s)
    sps = StateSpaceModel(sp.A, sp.B, do[:, None] * sp.C, do[:, None] * sp.D, Ts)
    d_abs, sp1 = markov_delay(sps, preview)
    p_eff = preview - d_abs
    rho = measurement_rho(sp1, p_out, q_in, pr.rho, 1.0)
    W = weight_model(b_mp, a_q, q_in, Ts)
    V = weight_model(mirror(b_mp), mirror(a_q), q_in, Ts)
    extra_poles = np.concatenate([sp.poles(), np.roots(a_q) if a_q.size > 1 else []])
    # screening grid for the scan (uniform + log near 0 + pole-enriched); the kept filter is
    # re-verified on a dense grid with local refinement in design_two_block
    wv = enriched_grid(256, extra_poles)
    Wf = (poly_fr(b_mp, wv) / poly_fr(a_q, wv)) ** 2
    Vf = (poly_fr(mirror(b_mp), wv) / poly_fr(mirror(a_q), wv)) ** 2
    S1 = sp1.freqresp(wv)
    zp = np.exp(-1j * wv * p_eff)[:, None, None] * np.eye(q_in)

    def stacked(lb_fr, g):
        LS = lb_fr @ S1
        F = Wf[:, None, None] * (zp - LS)
        G = (gain_weight * g) * Vf[:, None, None] * LS
        M = (_stack_rho(F, G, lb_fr, Wf, rho, g, gain_weight, Vf) if rho
             else np.concatenate([F, G], axis=1))
        return float(np.max(_sigma_max_two_columns(M) if M.shape[2] == 2 else sigma_max(M)))

    plants, lazy, m1 = plant_variants(sp1, p_eff, W, V, rho)
    zrows = slice(q_in, 2 * q_in)  # rows of the gain block z2 (scale c g)
    n_calls = 0
    tried: dict[tuple, Any] = {}
    p22: dict[str, tuple] = {}  # variant -> (P22 = 0 structurally, spectral radius of A)

    def attempt(g, variant):
        nonlocal n_calls
        key = (variant, float(g))
        if key in tried:
            return tried[key]
        if n_calls >= pr.max_iter:
            return None  # budget spent: the level is not tried (and not counted as rejected)
        if variant not in plants:
            plants[variant] = lazy[variant]()
        A, B, C, D = plants[variant]
        if variant not in p22:  # A, the y rows and the u columns do not depend on the level
            p22[variant] = (p22_vanishes(A, B[:, m1:], C[zrows.stop:], D[zrows.stop:, m1:]),
                            spectral_radius(A))
        C = C.copy()
        D = D.copy()
        C[zrows] *= gain_weight * g
        D[zrows] *= gain_weight * g
        n_calls += 1
        res = solve_sb10dd(A, B, C, D, m1, q_in, p_out, g, *p22[variant])
        if isinstance(res, tuple):
            K = StateSpaceModel(*res, Ts)
            try:
                s = stacked(K.freqresp(wv), g)
            except (NonFiniteError, np.linalg.LinAlgError):
                s = np.inf
            out = (K, s) if s <= g * (1 + pr.tol) else None
        else:
            if res in (1, 2, 3, 4):
                raise DesignError(f"SB10DD: {SB10DD_INFO[res]} (info={res})")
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
        if pr.reduce:
            lb = lb.minimal()
        lbars.append((lb, g_c, variant))
    return TwoBlockScan(lbars=lbars, do=do, d_abs=d_abs, p_eff=p_eff, rho=rho,
                        n_calls=n_calls, lo=lo, extra_poles=extra_poles,
                        n_states_plant=sp1.n_states + q_in * p_eff + W.n_states + V.n_states)


def _responses(pr: TwoBlockProblem, r: TwoBlockScan, lbar: StateSpaceModel, c2: float):
    """Solved and true E11 responses of ``lbar``, sharing ``Lbar SP`` per grid."""
    sp, preview, b_mp, a_q, do, rho = pr.sp, pr.preview, pr.b_mp, pr.a_q, r.do, r.rho
    q_in = sp.shape[1]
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
        wf = (poly_fr(b_mp, ww) / poly_fr(a_q, ww)) ** 2
        vf = (poly_fr(mirror(b_mp), ww) / poly_fr(mirror(a_q), ww)) ** 2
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
        return pr.Q.scalar_response(ww).astype(complex)[:, None, None] * E

    return solved_fr, true_fr


def design_two_block(pr: TwoBlockProblem) -> HinfDesign:
    """Scan, verify the best candidates densely, keep the first certified one: the design.

    Raises
    ------
    DesignError
        SB10DD certifies no level (message contains "no admissible"), or reports a structural
        failure (zero on the unit circle, rank-deficient ``D12``/``D21``).
    """
    r = scan_levels(pr)
    gain_weight, tol = pr.gain_weight, pr.tol
    chosen = None
    for lbar, g_lvl, variant in r.lbars:
        solved_fr, true_fr = _responses(pr, r, lbar, gain_weight * g_lvl)
        allp = np.concatenate([lbar.poles(), r.extra_poles])
        solved = linf_norm(solved_fr, poles=allp, n_grid=1024, n_peaks=6)
        if chosen is None or solved.norm < chosen[1].norm:
            chosen = (lbar, solved, g_lvl, variant, true_fr, allp)
        if solved.norm <= g_lvl * (1 + tol):  # certified: level solved.norm is feasible
            chosen = (lbar, solved, g_lvl, variant, true_fr, allp)
            break
    lbar, solved, g_lvl, variant, true_fr, allp = chosen
    certified = bool(solved.norm <= g_lvl * (1 + tol))
    true_n = linf_norm(true_fr, poles=allp, n_grid=1024, n_peaks=6)
    notes = []
    if r.d_abs:
        notes.append(f"absorbed {r.d_abs} delay(s) exactly: SP = z^-{r.d_abs} SP1, "
                     f"solved with preview {r.p_eff}")
    notes.append(f"exact output scaling SP -> D_o SP, Lbar = Lbar' D_o; q_c has {pr.n_circle} "
                 f"unit-circle zero(s): two-block problem [W (z^-p I - Lbar SP); "
                 f"c gamma V L SP], V(z) = W(-z), c = {gain_weight:g}; gamma is the verified "
                 "norm of the solved closed loop")
    if variant != "plain":
        notes.append(f"SB10DD solved the {variant} realisation of the generalised plant")
    if r.rho:
        notes.append(f"singular D21 regularised with measurement term rho = {r.rho:.3g}")
    reg = HinfRegularisation(r.d_abs, r.p_eff, 0.0, 0, r.rho, "; ".join(notes),
                             gain_weight=gain_weight,
                             output_scaling=tuple(float(x) for x in r.do))
    gamma = float(solved.norm)
    return make_design(
        lbar, pr.preview, gamma=gamma, achieved=true_n, weighted_norm=gamma, method="sb10dd",
        regularisation=reg, unstable_zeros=pr.sp.unstable_zeros(),
        gamma_bounds=(float(r.lo), gamma), n_iterations=r.n_calls,
        info=dict(route="two-block", realisation=variant, certified=certified,
                  n_states_plant=r.n_states_plant,
                  n_states_lbar=lbar.n_states, weight_norm=1.0, sb10dd_level=float(g_lvl),
                  worst_w_solved=solved.worst_w, unit_circle_zeros=pr.n_circle,
                  lbar_peak_gain=linf_norm(lbar, n_grid=256, n_peaks=2, xtol=1e-6).norm,
                  solver_limited=bool(r.lo > 0 and g_lvl / r.lo > 1.5)),
    )
