"""Convex cross-check of the H-infinity learning filter (E11) on a frequency grid, also from FRF data.

A second, independent route to E11: parametrise the causal part of the
learning filter linearly in a fixed stable basis,

    Lbar(z) = sum_k phi_k(z) Theta_k,     Theta_k in R^(q x p),

with ``phi_0 = 1``, ``phi_k = z^-k`` (FIR taps, ``k < n_taps``) and optionally the states of a
cascade of first/second-order sections with given stable poles (a fixed-pole basis in the spirit
of Laguerre/Kautz functions: it spans every strictly proper filter with those poles). Then::

    min_Theta  max_{w_i in grid} sigma_max( |W(e^jw_i)| (e^-jw_i p I - Lbar(e^jw_i) SP(e^jw_i)) )

is convex (the weight is a scalar, so only ``|W| = Q`` matters and no spectral factor is needed).
``sigma_max(E) <= t`` is written per frequency as the LMI ``[[t I, E], [E^H, t I]] >= 0`` (MIMO)
or the second-order cone ``|E| <= t`` (SISO) and solved by cvxpy with Clarabel. Because only
``SP(e^jw_i)`` enters, the same code designs from measured FRF data without a parametric model.

The optimum ``t`` is a grid value; the filter is re-verified on a dense grid (model input) or on
the FRF's own grid (data input, the only frequencies where ``SP`` is known).

References
----------
S. Boyd, C. Barratt, Linear Controller Design: Limits of Performance, Prentice Hall, 1991
(convex design with fixed basis). E11 (theory pages: H-infinity); E3 for ``achieved_norm``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mimoilc import _validate
from mimoilc._compat import UNSET, renamed
from mimoilc.analysis.norms import NormResult, linf_norm
from mimoilc.core.filters import ZeroPhaseFilter
from mimoilc.core.frf import FRF, as_frf, is_frd
from mimoilc.core.linalg import sigma_max
from mimoilc.core.systems import as_model, check_same_ts
from mimoilc.errors import DesignError, NonFiniteError, OptionError, ShapeError
from mimoilc.hinf.conic import (
    basis_generator,
    basis_response,
    lbar_model,
    solve_clarabel,
    solve_cvxpy,
)
from mimoilc.hinf.plant import regularised_weight, require_preview
from mimoilc.hinf.result import (
    HinfDesign,
    HinfRegularisation,
    error_response,
    make_design,
    robustness_filter,
    verify_design,
)

__all__ = ["basis_generator", "design_hinf_convex"]


def _require_n_freq(n: int) -> None:
    """Bounded work: refuse more design frequencies than the conic program can take."""
    _validate.require_size(n, _validate.MAX_CONVEX_FREQUENCIES,
                           "hinf-convex: frequencies of the convex program (one constraint "
                           "block each)", "thin the FRF (every k-th frequency) or give a "
                           "coarser grid")


def design_hinf_convex(
    sp_or_frf: Any,
    preview: int,
    Q: ZeroPhaseFilter | None = None,
    *,
    n_taps: int = 40,
    poles: Any = None,
    w: Any = None,
    n_freq: int = 400,
    weight_eps: float | None = None,
    backend: str = "clarabel",
    solver_options: dict | None = None,
    weight_floor: float = 1e-12,
    gain_weight: float | None = 1.0,
    noise_gain_limit: float = 10.0,
    l_gain_limit: float = 1e3,
    q: Any = UNSET,
) -> HinfDesign:
    """E11 by convex optimisation over a fixed FIR / fixed-pole basis on a frequency grid.

    Parameters
    ----------
    sp_or_frf : StateSpaceModel (or anything ``as_model`` accepts) or FRF
        Process sensitivity ``SP`` (p x q): a stable model, or measured frequency response data.
    preview : int
        Preview ``p >= 0`` [samples]; ``L = z^p Lbar``.
    Q : ZeroPhaseFilter, optional
        ``Q = q_c(z) q_c(1/z) I``; ``None`` means ``Q = I``.
    n_taps : int
        FIR taps of ``Lbar`` including the direct term.
    poles : array_like, optional
        Extra fixed stable basis poles (see :func:`basis_generator`).
    w : array_like, optional
        Design grid [rad/sample] in ``[0, pi]``. Default: the FRF's grid, or for a model
        ``n_freq`` points uniform in ``[0, pi]``.
    n_freq : int
        Size of the default grid for a model.
    weight_eps : float, optional
        Use ``|W_eps|`` (unit-circle zeros of ``q_c`` moved to radius ``1 - weight_eps``, as
        :func:`mimoilc.hinf.design_hinf` does) instead of ``Q``, to solve exactly the same
        problem as the state-space route. Default: the true ``|W| = Q``.
    backend : {"clarabel", "cvxpy"}
        ``"clarabel"`` (default) assembles the conic program in vectorised numpy and calls
        Clarabel directly; ``"cvxpy"`` states the same program in cvxpy (solver Clarabel). Both
        solve the identical problem; cvxpy's per-constraint compilation makes the MIMO LMI
        form about two orders of magnitude slower, hence the default.
    solver_options : dict, optional
        Clarabel settings (attribute names of ``clarabel.DefaultSettings``) or keyword
        arguments of ``cvxpy.Problem.solve``.

    weight_floor : float
        Grid frequencies with ``|W| < weight_floor * max |W|`` are left out of the program
        (they can bind only where ``L SP`` is huge; the gain block below and the verification
        cover them). Their number is ``info["n_dropped"]``; when the remaining grid no longer
        reaches the edge of Q's passband (``|Q| >= 1/2``, to within 5 %) the design is refused
        (also when the FRF itself ends below it: Q would learn where nothing is measured).
    gain_weight : float or None
        ``c`` of the gain block, as in the two-block state-space route: for a ``Q`` whose
        ``q_c`` has zeros on the unit circle (Butterworth) the program also requires ``c |V(w)| sigma_max(Lbar SP) <= t`` on the *whole* grid
        (dropped points included; not with ``weight_eps``, whose regularised problem is
        attained), ``V(z) = W(-z)`` the weight mirrored about ``pi/2`` (a
        high-pass), so ``|L SP|`` stays below about ``gamma / c`` above the cut-off instead of
        growing without bound where ``Q ~ 0``. ``gamma`` then includes this block (as in the
        two-block route, ``achieved_norm <= gamma``). ``None`` leaves ``L SP`` unbounded there.
    noise_gain_limit : float
        ``info["noise_gain_max"] = sup_w sigma_max(Q L)`` (the feedforward per unit of measured
        error, i.e. of measurement noise, over ``[0, pi]``) is compared with
        ``noise_gain_limit`` times the gain an exact inverse needs where Q learns
        (``max 1 / sigma_min(SP)`` over the grid points with ``|Q| >= 1/2``); above it a
        warning is added to ``info["warnings"]``.
    l_gain_limit : float
        Likewise for ``sup sigma_max(L)`` itself (without Q), against ``l_gain_limit`` times
        that inverse gain: a filter whose gain explodes where Q does not learn is flagged.
    q : ZeroPhaseFilter, optional
        Deprecated spelling of ``Q``.

    Returns
    -------
    HinfDesign
        ``method = "convex"``; ``gamma`` is the grid optimum, ``achieved_norm`` and
        ``weighted_norm`` are re-verified on a dense grid (model) or the FRF grid (data).
        ``info`` also holds ``n_dropped``, ``noise_gain_max``/``noise_gain_worst_w``,
        ``l_gain_max``/``l_gain_worst_w`` (``sup sigma_max(L)``), ``inverse_gain``,
        ``warnings`` and ``finite_trial_checked`` (always False: finite-trial convergence is
        not checked here; for FRF data there is no model to check it on).

    Raises
    ------
    ContinuousTimeError, SamplingTimeError, NonFiniteError, UnstableSystemError, ShapeError
        As :func:`mimoilc.hinf.design_hinf`; also for a grid outside ``[0, pi]`` or an FRF
        evaluated off its own grid.
    DesignError
        The solver fails.

    Examples
    --------
    The convex route reaches the closed-form optimum ``|a|^-p = 1.5^-2`` of a zero at
    ``z = 1.5`` with preview 2 (as :func:`mimoilc.design_hinf` does):

    >>> from mimoilc import StateSpaceModel
    >>> sp = StateSpaceModel([[0.0]], [[1.0]], [[-1.5]], [[1.0]], 1e-3)
    >>> d = design_hinf_convex(sp, 2)
    >>> d.method, round(d.gamma, 4), round(d.achieved_norm, 4), d.stable
    ('convex', 0.4444, 0.4444, True)
    """
    Q = renamed(Q, q, new_name="Q", old_name="q", where="design_hinf_convex")
    preview = _validate.preview(preview)
    if is_frd(sp_or_frf):  # control.FrequencyResponseData: rad/s -> rad/sample with its dt
        sp_or_frf = as_frf(sp_or_frf)
    if isinstance(sp_or_frf, FRF):
        frf = sp_or_frf
        model = None
        Ts = frf.Ts
        grid = frf.w if w is None else np.asarray(w, dtype=float)
        sp_fr = frf.freqresp(grid)
        p_out, q_in = frf.shape
    else:
        model = as_model(sp_or_frf)
        _validate.require_stable(model, "SP")
        require_preview(model, preview)
        Ts = model.Ts
        if w is None:
            _require_n_freq(_validate.integer(n_freq, "n_freq", minimum=2))
        grid = (np.linspace(0.0, np.pi, int(n_freq)) if w is None
                else np.asarray(w, dtype=float))
        p_out, q_in = model.shape
        sp_fr = None
    grid = np.atleast_1d(grid)
    if grid.ndim != 1 or grid.size == 0:
        raise ShapeError("design grid must be a non-empty 1-D array")
    _require_n_freq(grid.size)
    if not np.all(np.isfinite(grid)):
        raise NonFiniteError("design grid contains NaN or inf")
    if grid.min() < 0 or grid.max() > np.pi * (1 + 1e-12):
        raise ShapeError("design grid must lie in [0, pi] rad/sample")
    if sp_fr is None:
        sp_fr = model.freqresp(grid)
    q = robustness_filter(Q, q_in, Ts)
    if weight_eps is not None:
        b_mp, b_eps, a_q, n_moved = regularised_weight(q, float(weight_eps))
    else:
        b_eps, a_q, n_moved = np.asarray(q.b), np.asarray(q.a), 0

    def weight_mag(ww):
        ez = np.exp(-1j * ww)
        return np.abs(np.polyval(b_eps[::-1], ez) / np.polyval(a_q[::-1], ez)) ** 2

    A_b, B_b = basis_generator(n_taps, poles)
    wq_all = weight_mag(grid)
    # frequencies where |W| < weight_floor * max |W| are left out of the program: there the
    # constraint |W| sigma(e^-jwp I - L SP) <= t can only bind if sigma(I - L SP) exceeds
    # t / (weight_floor max |W|), i.e. if L SP is huge; the dense verification afterwards
    # covers them (reported in info["n_dropped"])
    keep = wq_all >= float(weight_floor) * float(np.max(wq_all))
    grid_d = grid[keep]
    dense = np.linspace(0.0, np.pi, 4097)
    qd = q.scalar_response(dense)
    w_pass = float(dense[qd >= 0.5].max()) if np.any(qd >= 0.5) else 0.0
    # the grid left must reach Q's passband edge (to 5 %: measurements rarely reach Nyquist)
    if grid_d.size < 2 or grid_d.max() < 0.95 * w_pass:
        raise DesignError(
            f"the design grid ({grid.size} points, {int(np.sum(~keep))} dropped where |W| < "
            f"{weight_floor:g} max|W|) ends at {grid_d.max() / (2 * np.pi * Ts):.4g} Hz, below "
            f"the edge of Q's passband ({w_pass / (2 * np.pi * Ts):.4g} Hz, |Q| >= 1/2): the "
            "band where Q learns is not covered; measure/grid up to there or lower Q's cut-off")
    phi = basis_response(A_b, B_b, grid_d)                   # (F, nb1)
    scale = np.max(np.abs(phi), axis=0)
    phi_s = phi / scale
    nb1 = phi.shape[1]
    wq = wq_all[keep]                                         # (F,)
    F = grid_d.size
    # exact output scaling SP -> D_o SP (inverse peak row norms on the grid): E11 for
    # Lbar' D_o SP is E11 for Lbar = Lbar' D_o, so the program is better conditioned, same optimum
    rn = np.sqrt(np.sum(np.abs(sp_fr[keep]) ** 2, axis=2)).max(axis=0)
    do = 1.0 / np.where(rn > 0, rn, 1.0)
    spd = sp_fr[keep] * do[None, :, None]
    # objective normalisation: t = t_scale tau with t_scale the largest weight on the grid
    t_scale = float(np.max(wq))
    wqn = wq / t_scale
    # E_k = wq_k (e^-jwp I - sum_b phi_kb Theta_b SP_k); row r of E_k depends on Theta[:, r, :]
    # G[k, (b, i), c] = phi_kb SP_k[i, c]
    G = (phi_s[:, :, None, None] * spd[:, None, :, :]).reshape(F, nb1 * p_out, q_in)
    G = wqn[:, None, None] * G
    target = wqn[:, None] * np.exp(-1j * grid_d * preview)[:, None]  # diagonal of wq e^-jwp I
    npar = nb1 * p_out
    # as in the state-space routes: the gain block only for weights with unit-circle zeros
    # (Butterworth q_c), where E11 alone leaves L SP unbounded above the cut-off
    zq = np.roots(np.asarray(q.b, dtype=float)) if np.size(q.b) > 1 else np.zeros(0)
    use_gain = (gain_weight is not None and weight_eps is None
                and bool(np.any(np.abs(np.abs(zq) - 1.0) < 1e-4)))
    if use_gain:
        # gain block c |V| sigma(Lbar SP) <= t on the whole grid (V(z) = W(-z)), in the same
        # normalised form: rows with target 0 and weight c |V| / t_scale
        # (rows where |V| < weight_floor max |V| are left out, like the first block's)
        vq_all = weight_mag(np.pi - grid)
        kv = vq_all >= float(weight_floor) * float(np.max(vq_all))
        vq = float(gain_weight) * vq_all[kv] / t_scale
        phi_all = basis_response(A_b, B_b, grid[kv]) / scale
        spd_all = sp_fr[kv] * do[None, :, None]
        Gv = (phi_all[:, :, None, None] * spd_all[:, None, :, :]).reshape(-1, npar, q_in)
        G = np.concatenate([G, vq[:, None, None] * Gv])
        target = np.concatenate([target, np.zeros((vq.size, 1), dtype=complex)])
    if backend == "cvxpy":
        theta_v, gamma, status, n_it, stime = solve_cvxpy(G, target, q_in, npar,
                                                           solver_options)
    elif backend == "clarabel":
        theta_v, gamma, status, n_it, stime = solve_clarabel(G, target, q_in, npar,
                                                              solver_options)
    else:
        raise OptionError(f"backend must be 'clarabel' or 'cvxpy', got {backend!r}")
    gamma *= t_scale
    th = theta_v.reshape(q_in, nb1, p_out) / scale[None, :, None] * do[None, None, :]
    th = np.transpose(th, (1, 0, 2))                          # (nb1, q, p)
    lbar = lbar_model(th, A_b, B_b, q_in, p_out, Ts)

    if model is not None:
        extra = np.concatenate([model.poles(), np.roots(a_q) if a_q.size > 1 else []])
        true_n = verify_design(lbar, preview, model.freqresp, q, extra)

        def wfr(ww):
            return error_response(lbar.freqresp(ww), model.freqresp(ww), ww, preview,
                                  weight_mag(ww).astype(complex))
        wtd_n = linf_norm(wfr, poles=np.concatenate([lbar.poles(), extra]))
        uz = model.unstable_zeros()
        where = "dense grid"
    else:
        check_same_ts(Ts, q.Ts)
        lb_fr = lbar.freqresp(grid)
        E_true = error_response(lb_fr, sp_fr, grid, preview, q.scalar_response(grid) + 0j)
        E_w = error_response(lb_fr, sp_fr, grid, preview, wq_all + 0j)
        s1, s2 = sigma_max(E_true), sigma_max(E_w)
        true_n = NormResult(float(s1.max()), float(grid[np.argmax(s1)]), grid.size)
        wtd_n = NormResult(float(s2.max()), float(grid[np.argmax(s2)]), grid.size)
        uz = np.zeros(0, dtype=complex)
        where = "FRF grid only"
    n_poles = A_b.shape[0] - (int(n_taps) - 1)
    reg = HinfRegularisation(
        0, preview, float(weight_eps) if n_moved else 0.0, n_moved, 0.0,
        f"convex: {int(n_taps)} FIR taps + {n_poles} fixed-pole states per channel, "
        f"{F}-point grid; verified on {where}"
        + (f"; |W_eps| with {n_moved} zero(s) at radius 1 - {weight_eps:g}" if n_moved else ""))
    return make_design(
        lbar, preview, gamma=gamma, achieved=true_n, weighted_norm=wtd_n.norm, method="convex",
        regularisation=reg, unstable_zeros=uz, gamma_bounds=(gamma, gamma), n_iterations=n_it,
        info=dict(n_freq=F, n_dropped=int(np.sum(~keep)), n_basis=nb1, status=status,
                  verified_on=where, solve_time=stime, backend=backend,
                  gain_block=bool(use_gain), finite_trial_checked=False,
                  **_noise_gain(lbar, q, grid, sp_fr, Ts, noise_gain_limit, l_gain_limit)),
    )


def _noise_gain(lbar, q, grid, sp_fr, Ts, limit, l_limit) -> dict:
    """``sup sigma(Q L)`` and ``sup sigma(L)`` on a dense grid, against an exact inverse's gain."""
    wd = np.union1d(np.linspace(0.0, np.pi, 2049), grid)
    Lf = lbar.freqresp(wd)                        # |L| = |Lbar| on the circle (z^p is all-pass)
    sl = sigma_max(Lf)
    sq = q.scalar_response(wd) * sl
    qg = q.scalar_response(grid)
    smin = np.linalg.svd(sp_fr, compute_uv=False)[:, -1]
    band = qg >= 0.5
    inv = float(np.max(1.0 / np.maximum(smin[band], 1e-300))) if np.any(band) else float("nan")
    warnings = []
    if np.isfinite(inv) and sq.max() > limit * inv:
        k = int(np.argmax(sq))
        warnings.append(
            f"feedforward per unit of measurement noise sup sigma_max(Q L) = {sq.max():.3g} at "
            f"{wd[k] / (2 * np.pi * Ts):.4g} Hz is {sq.max() / inv:.3g} times what an exact "
            f"inverse needs where Q learns ({inv:.3g}): noise on the error will drive the "
            "actuator hard; lower Q's cut-off or raise gain_weight")
    if np.isfinite(inv) and sl.max() > l_limit * inv:
        k = int(np.argmax(sl))
        warnings.append(
            f"sup sigma_max(L) = {sl.max():.3g} at {wd[k] / (2 * np.pi * Ts):.4g} Hz is "
            f"{sl.max() / inv:.3g} times what an exact inverse needs where Q learns: Q hides "
            "it in the long-trial criterion, but finite trials (edge transients of the "
            "zero-phase Q) and noise at that frequency meet it; check finite trials on a model")
    if not lbar.is_stable():
        warnings.append("Lbar is unstable")
    return dict(noise_gain_max=float(sq.max()), noise_gain_worst_w=float(wd[np.argmax(sq)]),
                l_gain_max=float(sl.max()), l_gain_worst_w=float(wd[np.argmax(sl)]),
                inverse_gain=inv, warnings=warnings)
