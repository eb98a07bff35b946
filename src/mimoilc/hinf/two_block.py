"""Two-block route of E11 for weights with zeros on the unit circle (Butterworth ``q_c``).

Solves (see :mod:`mimoilc.hinf.design` for the derivation)::

    gamma = min { g : || [ W (z^-p I - Lbar SP) ; c g V L SP ] ||_inf <= g },   V(z) = W(-z),

on the exactly output-scaled ``D_o SP`` by a verified scan of SB10DD levels
(:func:`scan_levels`), then re-verifies the best candidates densely and builds the design
(:func:`design_two_block`; the verification's norms share their evaluations,
:mod:`mimoilc.hinf.verify`). The problem is one frozen :class:`TwoBlockProblem`; the scan hands
its result over as a frozen :class:`TwoBlockScan`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mimoilc.core.filters import ZeroPhaseFilter
from mimoilc.core.linalg import enriched_grid, sigma_max, sigma_max_two_columns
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
from mimoilc.hinf.verify import accurate_response, linf_norms, schur_data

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
    lbars : list of (StateSpaceModel, float, str, StateSpaceModel, tuple or None, tuple or None)
        Up to three candidates ``(Lbar, level, realisation, Lbar', schur, screened)``: the kept
        one (:func:`choose`) first, then the next-best screening norms; ``Lbar'`` is the filter
        of the output-scaled problem (``Lbar = Lbar' D_o``, the same ``A`` and ``C``),
        ``schur`` the Schur form of ``Lbar'`` the screening computed and ``screened`` its
        ``(w, Lbar'(e^jw))`` on the screening points (both ``None`` if it screened another
        realisation, ``reduce=False``).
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


#: Screening norms within this relative distance of the smallest one are ties, and the largest
#: of the tied levels is kept (its Riccati equations are the best conditioned). A change of the
#: plant by 1e-12 relative moves the screening norms of SB10DD's controllers by up to ~1e-3
#: relative (ill-conditioned Riccati equations at small levels), their evaluation error is
#: ~1e-4 relative: the band is well above both, so the kept level does not depend on them.
SCREEN_TIE = 0.05


def _screen_response(lb: StateSpaceModel, w: np.ndarray, reduced: bool):
    """``Lbar`` on the screening grid ``w`` plus points near its own lightly damped poles.

    A triangular solve per point on the complex Schur form of the *minimal* realisation
    (TB01PD, well scaled; ``reduced``: ``lb`` is minimal already). SB10DD's controller lives in
    the generalised plant's coordinates (entries up to ~1e6 on the printer): its Schur and modal
    forms lose ~1e-5 of the response, more than the stacked norm being compared (~1e-8 of
    responses of size 1); the minimal realisation's entries are of order 10 and its response
    agrees with dense solves to ~1e-12 relative (``tests/hinf/test_hinf_fast_paths.py``). The
    points near the poles (:func:`mimoilc.core.linalg.enriched_grid`'s rule) catch the peaks of
    controllers at small levels, which fall between the points of a fixed grid.

    Returns
    -------
    w_all : ndarray, shape (n,)
        ``w`` followed by the added points [rad/sample].
    response : ndarray of complex, shape (n, q, p)
    schur : tuple or None
        ``(T, Zb, CZ)`` of the evaluated (minimal) realisation
        (:func:`mimoilc.hinf.verify.schur_data`); ``None`` without states.
    """
    m = lb if (reduced or lb.n_states == 0) else lb.minimal()
    if m.n_states == 0:
        return w, np.broadcast_to(m.D.astype(complex), (w.size,) + m.shape).copy(), None
    schur = schur_data(m)
    extra = enriched_grid(0, np.diag(schur[0]))[200:]  # drop the 200 log points near 0 (in w)
    extra = extra[~np.isin(extra, w)]
    w_all = np.r_[w, extra]
    return w_all, accurate_response(m, w_all, schur), schur


#: Stacked norms below this fraction of ``||W||_inf`` count as equal: they are within ~100x of
#: the evaluation error of ``I - Lbar SP`` (~1e-10 with responses of size 1 on the printer),
#: so their order says nothing about the filters.
SCREEN_FLOOR = 1e-8


#: Uniform points of the scan's screening grid on ``[0, pi]`` (plus the log points near 0 and
#: those near the poles of ``SP``, the weight and each controller).
SCREEN_GRID = 256

#: Uniform points of the verification grid: ``4 (SCREEN_GRID - 1) + 1``, so that it contains
#: the screening's uniform points exactly (``linspace`` steps differing by a factor 4, a power
#: of 2) and the kept filter's values there are reused (:func:`_reuse_response`).
VERIFY_GRID = 4 * (SCREEN_GRID - 1) + 1


def choose(cands: list, floor: float = 0.0) -> tuple:
    """The kept candidate ``(s, g, variant, lbar)`` of the scan.

    The smallest screening norm ``s`` wins, where norms below ``floor`` count as ``floor``
    (:data:`SCREEN_FLOOR`) and norms within :data:`SCREEN_TIE` relative of the winner are ties;
    ties are broken by the largest level ``g`` (its Riccati equations are the best conditioned).
    """
    ref = max(min(c[0] for c in cands), floor)
    return max((c for c in cands if c[0] <= ref * (1.0 + SCREEN_TIE)), key=lambda c: c[1])


def scan_levels(pr: TwoBlockProblem) -> TwoBlockScan:
    """E11 with unit-circle zeros in ``q_c``: two-block problem, verified level scan.

    The levels ``g_top 10^-k`` (``k < n_scan``) are tried from the smallest upwards (the
    verified norm of SB10DD's central controller grows with the level: the smallest accepted
    level is usually the best) until an accepted level is worse than the kept one by more than
    :data:`SCREEN_TIE` (norms below :data:`SCREEN_FLOOR` count as equal); then ``n_refine``
    rounds try ``g0 / step`` around the kept level ``g0`` (``step = 10^(1/2^r)``; not at the
    floor), and ``g0 * step`` when the lower one is rejected, not better or not tried.
    A level counts when SB10DD returns a Schur-stable closed loop whose stacked norm on
    the screening grid (of the filter that will be returned, :func:`_screen_response`) is
    ``<= g (1 + tol)``; :func:`choose` keeps one. A level whose controller misses the screen,
    or that SB10DD refuses above a level it solved (feasibility is monotone in the level), is
    tried once more in real Schur coordinates (:func:`mimoilc.hinf.plant.schur_realisation`)
    before it counts as failed: SB10DD's rounding decided it, not the level.
    """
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
    wv = enriched_grid(SCREEN_GRID, extra_poles)
    Wf = (poly_fr(b_mp, wv) / poly_fr(a_q, wv)) ** 2
    Vf = (poly_fr(mirror(b_mp), wv) / poly_fr(mirror(a_q), wv)) ** 2
    base = (Wf, Vf, sp1.freqresp(wv))

    def stacked(w_all, lb_fr, g):
        n0 = wv.size
        we = w_all[n0:]  # the points near the controller's poles
        Wx, Vx, Sx = base
        if we.size:
            Wx = np.r_[Wx, (poly_fr(b_mp, we) / poly_fr(a_q, we)) ** 2]
            Vx = np.r_[Vx, (poly_fr(mirror(b_mp), we) / poly_fr(mirror(a_q), we)) ** 2]
            Sx = np.concatenate([Sx, sp1.freqresp(we)])
        zp = np.exp(-1j * w_all * p_eff)[:, None, None] * np.eye(q_in)
        LS = lb_fr @ Sx
        F = Wx[:, None, None] * (zp - LS)
        G = (gain_weight * g) * Vx[:, None, None] * LS
        M = (_stack_rho(F, G, lb_fr, Wx, rho, g, gain_weight, Vx) if rho
             else np.concatenate([F, G], axis=1))
        return float(np.max(sigma_max_two_columns(M) if M.shape[2] == 2 else sigma_max(M)))

    plants, lazy, m1 = plant_variants(sp1, p_eff, W, V, rho)
    zrows = slice(q_in, 2 * q_in)  # rows of the gain block z2 (scale c g)
    n_calls = 0
    tried: dict[tuple, Any] = {}
    missed: set[tuple] = set()  # levels SB10DD solved whose controller missed the screen
    lowest_solved = np.inf  # the lowest level SB10DD solved: every level above is feasible
    p22: dict[str, tuple] = {}  # variant -> (P22 = 0 structurally, spectral radius of A)

    def attempt(g, variant):
        """``(s, lbar, lbar', schur, screened)`` (``lbar = lbar' D_o``; ``schur`` and
        ``screened``, ``(w, lbar'(e^jw))``, as in :class:`TwoBlockScan`) if level ``g`` counts,
        else ``None``."""
        nonlocal n_calls, lowest_solved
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
        out = None
        if isinstance(res, tuple):
            lowest_solved = min(lowest_solved, float(g))
            K = StateSpaceModel(*res, Ts)  # Lbar' of the scaled problem
            try:
                if pr.reduce:  # before D_o: the reduction does not depend on output units
                    K = K.minimal()
                w_all, k_fr, k_schur = _screen_response(K, wv, pr.reduce)
                s = stacked(w_all, k_fr, g)
            except (NonFiniteError, np.linalg.LinAlgError, ValueError):
                s = np.inf
            if s <= g * (1 + pr.tol):
                out = (s, StateSpaceModel(K.A, K.B * do[None, :], K.C, K.D * do[None, :],
                                          Ts),  # Lbar = Lbar' D_o; Lbar' and its Schur form
                       K, k_schur if pr.reduce else None,
                       (w_all, k_fr) if pr.reduce else None)
            else:
                missed.add(key)
        elif res in (1, 2, 3, 4):
            raise DesignError(f"SB10DD: {SB10DD_INFO[res]} (info={res})")
        tried[key] = out
        return out

    g_top = 1.02 * float(np.max(np.abs(Wf)))
    floor = SCREEN_FLOOR * g_top / 1.02
    cands = []  # (screening norm s, g, variant, lbar, lbar', its Schur form, screened)

    def add(g, variant):
        new = (variant, float(g)) not in tried
        r = attempt(g, variant)
        if r is None and new and variant != "schur" and (
                (variant, float(g)) in missed or float(g) > lowest_solved):
            # rounding, not the level, decided (scan_levels docstring): once more in Schur form
            variant, new = "schur", ("schur", float(g)) not in tried
            r = attempt(g, variant)
        if r is not None and new:
            cands.append((r[0], g, variant, *r[1:]))
        return r

    def scan(levels, variant):
        for g in np.sort(levels):  # smallest first
            r = add(g, variant)
            if r is not None and r[0] > max(choose(cands, floor)[0], floor) * (1.0 + SCREEN_TIE):
                break  # accepted but worse: the levels above are worse still

    scan(g_top * np.logspace(0.0, -float(n_scan - 1), n_scan), "plain")
    routes = ["plain"]
    if not cands:
        # nothing certified: levels above ||W|| (Lbar = 0 is feasible there, and SB10DD's
        # central controller is often much better than the level), then other realisations
        scan(g_top * np.array([np.sqrt(10.0), 10.0]), "plain")
        for variant in ("balanced", "minimal", "schur"):
            if cands:
                break
            routes.append(variant)
            scan(g_top * np.r_[np.logspace(0.0, -float(n_scan - 1), n_scan),
                               np.sqrt(10.0), 10.0], variant)
    if not cands:
        raise DesignError(f"SB10DD found no admissible controller between "
                          f"{g_top * 10.0 ** -(n_scan - 1):.3g} and {10 * g_top:.3g} "
                          f"(realisations: {', '.join(routes)})")
    # local refinement around the kept level (the oracle is not monotone at small gamma)
    step = 10.0
    for _ in range(n_refine):
        step = np.sqrt(step)
        best = choose(cands, floor)
        # at the floor, a lower level can only tie (and lose the tie): try the upper one only
        r = None if best[0] <= floor else add(best[1] / step, best[2])
        if r is None or choose(cands, floor) is best:
            add(best[1] * step, best[2])
    best = choose(cands, floor)
    rest = sorted((c for c in cands if c is not best), key=lambda c: c[0])
    rejected = [k[1] for k, r in tried.items() if r is None and k[1] < best[1]]
    lo = max(rejected) if rejected else 0.0
    lbars = [(c[3], c[1], c[2], c[4], c[5], c[6]) for c in [best] + rest[:2]]
    return TwoBlockScan(lbars=lbars, do=do, d_abs=d_abs, p_eff=p_eff, rho=rho,
                        n_calls=n_calls, lo=lo, extra_poles=extra_poles,
                        n_states_plant=sp1.n_states + q_in * p_eff + W.n_states + V.n_states)


#: Width [rad/sample] to which the verification refines the peaks of ``gamma`` and
#: ``achieved_norm``. At a peak of curvature ``k`` (relative) a bracket ``h`` wide misses at
#: most ``k h^2 / 8`` of the value: with the lightest damping ``d`` of a pole near the circle,
#: ``k <~ 1 / d^2``, so ``1e-7`` costs below ``1e-10`` relative for ``d >= 1e-2`` (the printer:
#: ``d = 0.011``; the reported values moved by 1e-14 against ``1e-10``) and below ``1e-4`` for
#: ``d >= 1e-5``; it takes 8 refinement rounds instead of 13.
VERIFY_XTOL = 1e-7


def _reuse_response(k: StateSpaceModel, w: np.ndarray, schur, screened) -> np.ndarray:
    """``k(e^jw)`` by :func:`mimoilc.hinf.verify.accurate_response` on ``schur``, taken from
    ``screened = (w_s, k(e^jw_s))`` (the same function's values from the same Schur form)
    where ``w`` has a point of ``w_s`` (exactly equal), computed elsewhere."""
    if screened is None or w.size == 0:
        return accurate_response(k, w, schur)
    ws, ks = screened
    order = np.argsort(ws, kind="stable")
    wso = ws[order]
    i = np.minimum(np.searchsorted(wso, w), wso.size - 1)
    hit = wso[i] == w
    if not np.any(hit):
        return accurate_response(k, w, schur)
    out = np.empty((w.size,) + ks.shape[1:], dtype=complex)
    out[hit] = ks[order[i[hit]]]
    miss = ~hit
    if np.any(miss):
        out[miss] = accurate_response(k, w[miss], schur)
    return out


def _verify(pr: TwoBlockProblem, r: TwoBlockScan, cand: tuple) -> tuple:
    """Verified norms of one candidate: ``(solved, true, peak)`` as :class:`NormResult`, and
    the poles of ``Lbar``.

    ``solved``: the stacked norm of the solved closed loop at the candidate's level (n_grid
    :data:`VERIFY_GRID`, 6 peaks refined to :data:`VERIFY_XTOL`); ``true``: E11's cost with the true zero-phase
    ``Q`` (the same); ``peak``: the peak gain of ``Lbar`` (2 peaks, 1e-6 rad/sample). One grid,
    enriched near the poles of ``Lbar``, ``SP`` and the weight, and one evaluation of
    ``Lbar`` per grid and refinement round for all three (:func:`mimoilc.hinf.verify.linf_norms`,
    which gives each norm as ``linf_norm`` does alone). ``Lbar = Lbar' D_o`` is evaluated as
    ``Lbar'`` (whose Schur form the screening computed) times ``D_o``, by the Schur route; at
    the points the screening evaluated (its uniform points, the log points near 0 and those
    near the poles, which the verification grid shares) its values are taken, the same arithmetic on the same Schur
    form (:func:`_reuse_response`).
    """
    lbar, g_lvl, _variant, k_scaled, k_schur, screened = cand
    sp, preview, b_mp, a_q, do, rho = pr.sp, pr.preview, pr.b_mp, pr.a_q, r.do, r.rho
    q_in = sp.shape[1]
    c2 = pr.gain_weight * g_lvl

    # W = (b / a)^2 and V = W(-z) as poly_fr evaluates them, e^-jw formed once per call
    cb, ca, cbm, cam = (np.asarray(c)[::-1] for c in (b_mp, a_q, mirror(b_mp), mirror(a_q)))

    def evaluate(ww):
        lbs = _reuse_response(k_scaled, ww, k_schur, screened)  # Lbar'
        lb = lbs * do[None, None, :]
        LS = lb @ sp.freqresp(ww)
        e = np.exp(-1j * ww)
        wf = (np.polyval(cb, e) / np.polyval(ca, e)) ** 2
        vf = (np.polyval(cbm, e) / np.polyval(cam, e)) ** 2
        E = np.exp(-1j * ww * preview)[:, None, None] * np.eye(q_in) - LS
        G = (c2 * vf)[:, None, None] * LS  # Lbar' SP' = Lbar SP: scaling-invariant
        M = np.concatenate([wf[:, None, None] * E, G], axis=1)
        if rho:
            M = np.concatenate([M, np.concatenate(
                [-rho * wf[:, None, None] * lbs, rho * (c2 * vf)[:, None, None] * lbs],
                axis=1)], axis=2)
        s_solved = sigma_max_two_columns(M) if M.shape[2] == 2 else sigma_max(M)
        # Q = q I with the real q >= 0: sigma_max(Q E) = q sigma_max(E)
        s_true = pr.Q.scalar_response(ww) * sigma_max(E)
        return np.stack([s_solved, s_true, sigma_max(lb)])

    # the poles of Lbar (those of Lbar'): the screening's Schur diagonal when it has one
    poles = lbar.poles() if k_schur is None else np.diag(k_schur[0])
    allp = np.concatenate([poles, r.extra_poles])
    solved, true, peak = linf_norms(evaluate, enriched_grid(VERIFY_GRID, allp),
                                    [(6, VERIFY_XTOL), (6, VERIFY_XTOL), (2, 1e-6)])
    return solved, true, peak, poles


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
    for cand in r.lbars:
        lbar, g_lvl, variant = cand[:3]
        solved, true_n, peak, poles = _verify(pr, r, cand)
        if chosen is None or solved.norm < chosen[1].norm:
            chosen = (lbar, solved, g_lvl, variant, true_n, peak, poles)
        if solved.norm <= g_lvl * (1 + tol):  # certified: level solved.norm is feasible
            chosen = (lbar, solved, g_lvl, variant, true_n, peak, poles)
            break
    lbar, solved, g_lvl, variant, true_n, peak, poles = chosen
    certified = bool(solved.norm <= g_lvl * (1 + tol))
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
        gamma_bounds=(float(r.lo), gamma), n_iterations=r.n_calls, poles=poles,
        info=dict(route="two-block", realisation=variant, certified=certified,
                  n_states_plant=r.n_states_plant,
                  n_states_lbar=lbar.n_states, weight_norm=1.0, sb10dd_level=float(g_lvl),
                  worst_w_solved=solved.worst_w, unit_circle_zeros=pr.n_circle,
                  lbar_peak_gain=peak.norm,
                  solver_limited=bool(r.lo > 0 and g_lvl / r.lo > 1.5)),
    )
