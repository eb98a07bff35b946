"""Single-block route of E11 (``Q`` without unit-circle zeros, or with them moved inside).

Solves ``min_X || W_eps z^-p I - X SP1 ||_inf`` (``SP1`` the plant with its leading zero Markov
parameters absorbed, ``W_eps = (b_eps / a_q)^2``) by SB10DD's gamma iteration and returns
``Lbar = W_eps^-1 X`` (see :mod:`mimoilc.hinf.design` for the derivation, the exact delay
absorption and the regularisations). A level counts when SB10DD solves it and the controller
meets it on the screening grid (:class:`mimoilc.hinf.verify.LevelScreen`); a level solved but
missed is solved once more in real Schur coordinates before it counts as failed.
"""

from __future__ import annotations

import warnings

import numpy as np

from mimoilc.analysis.norms import linf_norm
from mimoilc.core.filters import ZeroPhaseFilter
from mimoilc.core.systems import StateSpaceModel
from mimoilc.errors import DesignError
from mimoilc.hinf.limits import circle_zero_note
from mimoilc.hinf.plant import (
    SB10DD_INFO,
    generalised_plant,
    markov_delay,
    measurement_rho,
    poly_fr,
    regularised_weight,
    schur_realisation,
    solve_sb10dd,
    weight_model,
)
from mimoilc.hinf.result import (
    HinfAccuracyWarning,
    HinfDesign,
    HinfRegularisation,
    make_design,
    verify_design,
)
from mimoilc.hinf.verify import LevelScreen

# Internals of mimoilc.hinf.design_hinf (its single-block route); importable, not part of the API.
__all__: list[str] = []


def design_single_block(sp: StateSpaceModel, preview: int, Q: ZeroPhaseFilter,
                        weight_eps: float, tol: float, rho: float | None, max_iter: int,
                        reduce: bool) -> HinfDesign:
    """Single-block route ``min_X || W_eps z^-p I - X SP ||``, ``Lbar = W_eps^-1 X`` (module
    docstring). Inputs are validated by :func:`mimoilc.hinf.design_hinf`; ``weight_eps`` is used
    only if ``q_c`` has unit-circle zeros.
    """
    p_out, q_in = sp.shape
    # exact delay absorption (singular D21)
    d_abs, sp1 = markov_delay(sp, preview)
    p_eff = preview - d_abs
    ref_scale = linf_norm(sp, n_grid=512, n_peaks=2, xtol=1e-6).norm or 1.0
    rho = measurement_rho(sp1, p_out, q_in, rho, ref_scale)

    b_mp, b_eps, a_q, n_moved = regularised_weight(Q, weight_eps)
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

    is_identity = bool(b_eps.size == a_q.size == 1 and b_eps[0] == a_q[0])  # Q = I
    # gamma iteration. X = 0 achieves ||W||_inf, so any gamma above it is feasible.
    w_chk = np.linspace(0.0, np.pi, 4097)
    g_T1 = float(np.max(np.abs(poly_fr(b_eps, w_chk) / poly_fr(a_q, w_chk)) ** 2))
    hi = 1.02 * g_T1
    n_iter = 0
    K = None
    for _ in range(8):
        n_iter += 1
        res = solve_sb10dd(A, B, C, D, m1, ncon, nmeas, hi)
        if isinstance(res, tuple):
            K = res
            break
        if res in SB10DD_INFO:
            raise DesignError(f"SB10DD: {SB10DD_INFO[res]} (info={res})")
        hi *= 2.0
    if K is None:
        why = circle_zero_note(sp1, b_eps, a_q, is_identity)
        raise DesignError(f"SB10DD found no admissible controller up to gamma = {hi:g}"
                          + (f": {why}" if why else ""))
    # a level counts only if the controller meets it on a screening grid (LevelScreen)
    meets = LevelScreen(sp1, (poly_fr(b_eps, w_chk[::16]) / poly_fr(a_q, w_chk[::16])) ** 2,
                        w_chk[::16], p_eff, rho)
    lo = 1e-8 * hi
    n_iter += 1
    res = solve_sb10dd(A, B, C, D, m1, ncon, nmeas, lo)
    if meets(res, lo):
        K, hi, lo = res, lo, 0.0
    else:
        schur = None  # the plant in real Schur coordinates, made when first needed
        while hi / lo - 1.0 > tol and n_iter < max_iter:
            mid = np.sqrt(lo * hi)
            n_iter += 1
            res = solve_sb10dd(A, B, C, D, m1, ncon, nmeas, mid)
            ok = meets(res, mid)
            if not ok and isinstance(res, tuple) and n_iter < max_iter:
                # SB10DD solved the level but its controller misses it on the screen: near the
                # optimum the controller formula is ill-conditioned and its rounding decides.
                # The same level once more in orthogonally transformed coordinates (the same
                # transfer matrix, other rounding) before the level counts as failed.
                schur = schur_realisation(A, B, C) if schur is None else schur
                n_iter += 1
                res = solve_sb10dd(*schur, D, m1, ncon, nmeas, mid)
                ok = meets(res, mid)
            if ok:
                K, hi = res, mid
            else:
                lo = mid

    X = StateSpaceModel(*K, sp.Ts)
    # solved closed loop [W_eps z^-p I - X SP, -rho X]: verified, equals gamma up to tol
    def solved_fr(ww):
        we = (poly_fr(b_eps, ww) / poly_fr(a_q, ww)) ** 2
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
        why = circle_zero_note(sp1, b_eps, a_q, is_identity)  # a zero on the circle: say so
        warnings.warn(  # stacklevel: the caller of design_hinf (-> _design_routes -> here)
            f"SB10DD could not certify levels below {hi:.4g} (gamma / ||W|| = {hi / g_T1:.2g}); "
            f"the filter achieves {solved.norm:.7g}" + (f"; {why}" if why else ""),
            HinfAccuracyWarning, stacklevel=4)
    true_n = verify_design(lbar, preview, sp.freqresp, Q, extra_poles)
    return make_design(
        lbar, preview, gamma=float(hi), achieved=true_n, weighted_norm=solved.norm,
        method="sb10dd", regularisation=reg, unstable_zeros=sp.unstable_zeros(),
        gamma_bounds=(float(lo), float(hi)), n_iterations=n_iter,
        info=dict(n_states_plant=A.shape[0], n_states_lbar=lbar.n_states,
                  weight_norm=g_T1, worst_w_solved=solved.worst_w,
                  lbar_peak_gain=linf_norm(lbar, n_grid=256, n_peaks=2, xtol=1e-6).norm,
                  solver_limited=bool(solved.norm < lo * (1.0 - 1e-6))),
    )
