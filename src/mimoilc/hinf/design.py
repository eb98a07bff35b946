"""H-infinity optimal learning filter with finite preview (E11), solved in state space.

This module chooses the route and holds the single-block (``X = W Lbar``) route; the two-block
route is :mod:`mimoilc.hinf.two_block`, the generalised plants :mod:`mimoilc.hinf.plant`, the
result types :mod:`mimoilc.hinf.result` and the convex fallback :mod:`mimoilc.hinf.convex`.

Implements E11 (theory pages: H-infinity): for a robustness filter ``Q = q I`` designed first,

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
feasible only when SB10DD returns a controller, the closed loop is Schur stable (here,
because ``P22 = 0`` and every plant block is stable, that is ``Lbar`` stable) *and* the
controller meets the level on 257 points (:class:`mimoilc.hinf.verify.LevelScreen`). A level
that SB10DD solves but whose controller misses the screen is solved once more with the plant in
real Schur coordinates (:func:`mimoilc.hinf.plant.schur_realisation`, the same transfer
matrix) before it counts as failed: near the optimum the controller formula is ill-conditioned and the
coordinates' rounding decides (Example 7, preview 3: 0.8369 with one BLAS kernel, 0.8227 with
the retry, as at every other scale of the plant). ``control.hinfsyn`` is not used: it ignores
the sampling time.

Exact reformulation of the singular problem (strictly proper ``SP``, ``D21 = 0``)
---------------------------------------------------------------------------------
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
------------------------------------------------------------------------------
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

SB10DD's admissibility tests are unreliable at small levels (it may reject levels above levels
it accepts, and return "admissible" controllers that miss the level). A level therefore counts
only if SB10DD returns a controller, the closed loop is Schur stable *and* the stacked norm of
the filter that will be returned (minimal realisation, evaluated by the Schur route, which is
accurate to ~1e-12 relative; SB10DD's controller in the plant's coordinates loses ~1e-5) on a
256-point screening grid enriched near the poles of ``SP``, of the weight and of the filter is
``<= g``. The verified norm of the central controller grows with the level, so the levels
``||W|| 10^-k`` (``k < n_scan``) are tried from the smallest upwards until an accepted level is
worse than the best one, then ``n_refine`` rounds try the neighbours of the kept level. The
kept level follows a stated rule (``mimoilc.hinf.two_block.choose``): the smallest screening
norm, where norms below ``1e-8 ||W||`` count as equal (they are within ~100x of the evaluation
error of ``I - Lbar SP``) and norms within 5 % are ties, broken by the largest level (the best
conditioned Riccati equations); so the choice does not move with rounding (a plant perturbed
at 1e-12 relative, other units: the same level, ``tests/hinf/test_hinf_scan_robust.py``). The
kept filter is re-verified on a dense grid with refinement (Schur route again; the stacked
norm, the true E11 cost and ``Lbar``'s peak gain from one evaluation of ``Lbar`` per grid
and refinement round, :mod:`mimoilc.hinf.verify`). If no level is
certified, levels above ``||W||`` (``Lbar = 0`` is feasible there) and two other exact
realisations of the same generalised plant (diagonally balanced, minimal) are scanned; if that
fails too, the fallback uses the substitution route (``weight_eps = 1e-2``, then ``1e-1``)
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
SB10DD's Riccati equations become ill-conditioned when ``gamma`` is far below ``||W||_inf``
(a low cut-off ``Q`` with NMP zeros near ``z = -1``) or ``|SP|`` spans many decades. The
iteration then stops at the smallest level it can certify (``gamma``; ``weighted_norm`` what
the filter achieves; :class:`HinfAccuracyWarning`). A SISO ``SP`` is then solved again for
``M SP``, ``M`` its inverse minimum-phase factor (exact; :mod:`mimoilc.hinf.precondition`).

References
----------
B. de Roover, O. H. Bosgra, "Synthesis of robust multivariable iterative learning controllers
with application to a wafer stage motion system", Int. J. Control 73(10) (2000) 968-979.
M. Green, D. J. N. Limebeer, Linear Robust Control, Prentice Hall, 1995.
SLICOT SB10DD documentation (slycot.sb10dd).

Units and integrating loops
---------------------------
The design runs on ``SP / 2^e`` (powers of two, exact; :mod:`mimoilc.core.scaling`) and returns
``L 2^-e``: a common scale of the plant changes nothing but the scale of ``L`` (SB10DD's
tolerances are absolute, which made ``1e9 SP`` give another filter before). A preview shorter
than the delay of ``SP`` is refused (the optimum would be ``Lbar = 0``). With integral action
in the loop ``SP = D G~`` (:mod:`mimoilc.core.integrators`), ``SP(1) = 0`` forces
``||Q (z^-p I - Lbar SP)|| >= |Q(1)| = 1`` for every stable ``Lbar``: E11 as posed cannot learn.
It is reformulated as E11 for ``G~`` and ``L = z^p Lbar~ D^-1`` (the running sums appended),
so ``Q (I - L SP) = Q (I - L~ G~)``: ``achieved_norm`` is E3 of the returned ``L`` on ``SP``.
``info["reformulation"]`` says so.

Per-channel units ``SP -> Do SP Di``: E11 is unchanged by output units ``Do`` (absorbed by
``Lbar``); input units change its cost to ``||Di^-1 Q (z^-p I - Lbar SP) Di||``, so the optimum
and ``achieved_norm`` may change (README, "Units and scaling").
"""

from __future__ import annotations

import dataclasses
import warnings
from typing import Any

from mimoilc import _validate
from mimoilc._compat import UNSET, renamed
from mimoilc.core.filters import PreviewFilter, ZeroPhaseFilter
from mimoilc.core.integrators import split_integrators
from mimoilc.core.scaling import normalise, rescale_filter
from mimoilc.core.systems import StateSpaceModel, as_model
from mimoilc.errors import DesignError, OptionError
from mimoilc.hinf.convex import design_hinf_convex
from mimoilc.hinf.limits import blas_one_thread, require_hinf_size
from mimoilc.hinf.plant import (
    regularised_weight,
    require_preview,
)
from mimoilc.hinf.precondition import retry_preconditioned
from mimoilc.hinf.result import (
    HinfAccuracyWarning,
    HinfDesign,
    HinfRegularisation,
    robustness_filter,
)
from mimoilc.hinf.single_block import design_single_block
from mimoilc.hinf.two_block import TwoBlockProblem, design_two_block

__all__ = [
    "HinfAccuracyWarning",
    "HinfRegularisation",
    "HinfDesign",
    "design_hinf",
    "regularised_weight",
]


def _fallback(sp: StateSpaceModel, preview: int, Q: ZeroPhaseFilter, exc: Exception, *,
              tol: float, rho: float | None, max_iter: int, reduce: bool) -> HinfDesign:
    """Routes tried, in order, when SB10DD certifies no level of the two-block problem.

    1. The substitution route ``Lbar = W_eps^-1 X`` (``weight_eps = 1e-2``, then ``1e-1``),
       single block, accepted if stable and ``achieved_norm <= gamma (1 + 1e-6)``.
    2. The convex route (:func:`mimoilc.hinf.convex.design_hinf_convex`, 40 FIR taps, 400
       frequencies, true ``Q``), whose ``gamma`` is replaced by its dense-grid verified norm.

    The regularisation note and ``info["route"]`` say which route produced the filter.
    """
    why = f"two-block route failed ({exc})"
    for eps in (1e-2, 1e-1):
        try:
            d = design_single_block(sp, preview, Q, eps, tol, rho, max_iter, reduce)
        except DesignError:
            continue
        if d.stable and d.achieved_norm <= d.gamma * (1 + 1e-6):
            reg = dataclasses.replace(d.regularisation,
                                      note=f"{why}; fallback: {d.regularisation.note}")
            return dataclasses.replace(d, regularisation=reg,
                                       info={**d.info, "route": "substitution (fallback)"})
    d = design_hinf_convex(sp, preview, Q, n_taps=40, n_freq=400)
    reg = dataclasses.replace(d.regularisation, note=f"{why}; fallback: {d.regularisation.note}"
                              "; gamma is the dense-grid verified norm")
    g = max(d.achieved_norm, d.weighted_norm)
    return dataclasses.replace(d, regularisation=reg, gamma=g, gamma_bounds=(d.gamma, g),
                               info={**d.info, "route": "convex (fallback)"})


# --------------------------------------------------------------------------- design
def design_hinf(
    sp: Any,
    preview: int,
    Q: ZeroPhaseFilter | None = None,
    *,
    tol: float = 1e-6,
    weight_eps: float | None = None,
    rho: float | None = None,
    max_iter: int = 200,
    reduce: bool = True,
    gain_weight: float = 1.0,
    n_scan: int = 9,
    n_refine: int = 3,
    q: Any = UNSET,
) -> HinfDesign:
    """H-infinity optimal learning filter with preview (E11) by SB10DD in state space.

    Parameters
    ----------
    sp : StateSpaceModel or anything :func:`mimoilc.core.systems.as_model` accepts
        Process sensitivity ``SP`` (p x q), discrete-time and stable.
    preview : int
        Preview ``p >= 0`` [samples]; ``L = z^p Lbar``.
    Q : ZeroPhaseFilter, optional
        Robustness filter ``Q = q_c(z) q_c(1/z) I_q``; ``None`` means ``Q = I`` (``W = I``).
    tol : float
        Relative tolerance on levels. Single-block route: the gamma bisection stops when
        ``gamma_feasible / gamma_infeasible - 1 <= tol``. Two-block route (no bisection): a
        level ``g`` is accepted when the verified stacked norm is ``<= g (1 + tol)``.
    weight_eps : float, optional
        Only for weights with unit-circle zeros (Butterworth). ``None`` (default): the two-block
        route (module docstring). A value in ``(0, 1)``: the older substitution route
        ``Lbar = W_eps^-1 X`` with the zeros moved to radius ``1 - weight_eps`` (exact closed
        form for one NMP zero, but ``Lbar`` grows like ``weight_eps^-(2n)`` near ``w = pi``).
    rho : float, optional
        Measurement regularisation for a problem that stays singular after absorbing delays;
        default ``1e-4 * ||SP||_inf`` when needed, ignored otherwise. ``0`` refuses to regularise.
    max_iter : int
        Maximum number of SB10DD calls (per route; the two-block scan stops trying levels when
        the budget is spent, the default 200 is never reached by its default scan).
    reduce : bool
        Replace ``Lbar`` by a minimal realisation (SLICOT TB01PD); the verified norms are
        always those of the returned filter.
    gain_weight : float
        ``c > 0`` of the two-block route: the second block ``c gamma V L SP`` bounds
        ``|V L SP| <= 1 / c``.
    n_scan, n_refine : int
        Two-block route: decades scanned below ``||W||_inf`` (from the smallest level upwards)
        and local refinement rounds around the kept level (module docstring).
    q : ZeroPhaseFilter, optional
        Deprecated spelling of ``Q``.

    Returns
    -------
    HinfDesign
        ``method = "sb10dd"`` (``"convex"`` if the convex fallback produced the filter);
        ``info["route"]`` names the route when ``q_c`` has unit-circle zeros.

    Raises
    ------
    ContinuousTimeError, SamplingTimeError, NonFiniteError
        Bad model or time base; ``Ts`` of ``Q`` different from that of ``SP``.
    UnstableSystemError
        ``SP`` unstable.
    OptionError
        Negative or non-integer preview; bad tolerances, ``weight_eps`` outside ``(0, 1)``.
    ShapeError
        ``Q`` of the wrong size.
    NotSquareError
        A tall ``SP`` (``p > q``) with ``rho = 0``.
    DesignError
        SB10DD cannot solve the problem (e.g. ``SP`` has a zero on the unit circle), or a
        singular problem with ``rho = 0``.

    Notes
    -----
    Route choice. If ``q_c`` has no zeros on the unit circle (``Q = I``, first-order or other
    bi-stable weights), the exact single-block problem ``min_X || W z^-p I - X SP ||`` over
    stable ``X`` is solved by gamma bisection and ``Lbar = W^-1 X``. If it has such zeros (a
    Butterworth ``Q``) and ``weight_eps`` is ``None`` (the default), the two-block problem
    ``[W (z^-p I - Lbar SP); c g V L SP]`` is solved by a verified level scan on SB10DD, with
    ``gamma`` the verified norm of the solved closed loop and ``achieved_norm <= gamma``; if no
    level is certified, the substitution route (``weight_eps = 1e-2``, then ``1e-1``) and
    finally the convex route are used, as ``info["route"]`` and the regularisation note say.
    With ``weight_eps`` given, the substitution route with ``W_eps`` is used directly
    (``achieved_norm <= gamma``, module docstring).

    References
    ----------
    E11 (theory pages: H-infinity) (and E3 for ``achieved_norm``).

    Examples
    --------
    >>> from mimoilc import StateSpaceModel, design_hinf
    >>> sp = StateSpaceModel([[0.0]], [[1.0]], [[-1.5]], [[1.0]], 1e-3)  # zero at z = 1.5
    >>> d = design_hinf(sp, 2)
    >>> round(d.gamma, 4), d.stable      # closed form |a|^-p = 1.5^-2
    (0.4444, True)
    """
    Q = renamed(Q, q, new_name="Q", old_name="q", where="design_hinf")
    sp = as_model(sp)
    _validate.require_stable(sp, "SP")
    preview = _validate.preview(preview)
    p_out, q_in = sp.shape
    Q = robustness_filter(Q, q_in, sp.Ts)
    require_hinf_size(sp, preview, Q)  # bounded work, before any
    tol = _validate.positive(tol, "tol")
    max_iter = _validate.integer(max_iter, "max_iter", minimum=1)
    if weight_eps is not None:
        weight_eps = _validate.positive(weight_eps, "weight_eps")
        if weight_eps >= 1:
            raise OptionError(f"weight_eps must be < 1, got {weight_eps!r}")
    # unit-free: design on a power-of-two normalised SP; integrating loops: E11 on G~ = D^-1 SP
    nrm = normalise(sp)
    gt, factor = split_integrators(nrm.normalised)
    require_preview(gt, preview)
    # small dense problems (tens of states): one BLAS thread is faster than many, and many
    # oversubscribe a loaded machine (8.3 s instead of 1.7 s measured on 2 cores)
    with blas_one_thread():
        d = _design_routes(gt, preview, Q, tol=tol, weight_eps=weight_eps, rho=rho,
                           max_iter=max_iter, reduce=reduce, gain_weight=gain_weight,
                           n_scan=n_scan, n_refine=n_refine)
    if factor.is_trivial and nrm.exponent == 0 and nrm.mantissa == 1.0:
        return d
    info = dict(d.info)
    info["scale"] = nrm.scale
    if not factor.is_trivial:
        info["integrators"] = factor.as_dict()
        info["reformulation"] = ("E11 solved for G~ = D^-1 SP (SP(1) = 0 would force a cost >= "
                                 "|Q(1)|); L = z^p Lbar~ D^-1 carries the running sums")
    return dataclasses.replace(
        d, filter=rescale_filter(PreviewFilter.with_integrators(d.filter, factor),
                                 nrm.exponent, nrm.mantissa), info=info)


def _design_routes(sp, preview, Q, *, tol, weight_eps, rho, max_iter, reduce, gain_weight,
                   n_scan, n_refine) -> HinfDesign:
    """Route choice (module docstring) for a validated, normalised ``SP``."""
    b_mp0, _, a_q0, n_circle = regularised_weight(Q, 1e-2, with_eps=False)
    if n_circle and weight_eps is None:
        problem = TwoBlockProblem(
            sp=sp, preview=preview, Q=Q, b_mp=b_mp0, a_q=a_q0, n_circle=n_circle,
            gain_weight=_validate.positive(gain_weight, "gain_weight"), rho=rho,
            reduce=bool(reduce), n_scan=_validate.integer(n_scan, "n_scan", minimum=1),
            n_refine=_validate.integer(n_refine, "n_refine", minimum=0), tol=tol,
            max_iter=max_iter)
        try:
            return design_two_block(problem)
        except DesignError as exc:
            if "no admissible" not in str(exc):
                raise
            return _fallback(sp, preview, Q, exc, tol=tol, rho=rho, max_iter=max_iter,
                             reduce=reduce)
    def solve(m):
        return design_single_block(m, preview, Q, 1e-2 if weight_eps is None else weight_eps,
                                   tol, rho, max_iter, reduce)

    with warnings.catch_warnings(record=True) as caught:  # re-issued unless the retry wins
        warnings.simplefilter("always")
        d = solve(sp)
    if d.info.get("solver_limited") and sp.shape == (1, 1):  # SISO: hinf.precondition
        d, better = retry_preconditioned(sp, preview, Q, d, solve)
        caught = [] if better else caught
    for c in caught:
        warnings.warn(c.message, c.category, stacklevel=3)
    return d
