"""Heuristic MIMO learning filter: ZPETC on the Smith form of a right MFD (E10; theory pages: MIMO ZPETC).

Reference: the source's MIMO ZPETC (a multivariable extension of M. Tomizuka, "Zero phase error
tracking algorithm for digital control", J. Dyn. Sys., Meas., Control 109 (1987) 65-68).

Routes. Without zeros on, outside or near the unit circle (``|z| >= 1 - ss_margin``) the filter
is the exact inverse ``L = G^-1 = z^p Lbar`` (``L_S S = I`` below), unique for the least preview
``p``, so the default ``route="auto"`` computes it in state space
(:func:`mimoilc.inversion.ss_inverse.state_space_inverse`: preview from the zeros at infinity,
delayed left inverse, balanced minimal ``Lbar``, checked ``L G = I`` on the unit circle), and
falls back to the Smith form below when that check fails (``notes`` says so). With zeros on or
outside the unit circle (``|z| >= 1 - unstable_tol``) and the default common zero phase, the
filter ``L = phi_r G^-1`` does not depend on ``U, V`` either, and ``"auto"`` computes it in
state space too (:func:`mimoilc.inversion.ss_zpetc.state_space_zpetc`: the unstable poles of
``z^-p G^-1`` split off and cancelled exactly by the FIR ``z^-m f(z)``, checked ``L G = phi_r I``).
Both state-space routes invert the zeros at ``z = 1`` of integrating loops by running sums, as
the Smith route does. The Smith route serves the rest (and ``route="smith"``):
``zero_phase="per-factor"``, repeated unstable zeros, zeros in ``[1 - ss_margin, 1 -
unstable_tol)``, a failed check. When the Smith route cannot start (its MFD misses
``mfd_tol``) after the common-zero-phase check failed only on accuracy, ``"auto"`` keeps that
state-space ``L`` if it meets :data:`LOOSE_LG_TOL`, and ``notes`` says so with the number.

Steps of the Smith route, for a stable, square ``G = SP^`` (``p x p``): (1) irreducible right
MFD ``G = N_R D_R^-1`` (:func:`mimoilc.mfd.right_mfd`); (2) Smith form ``U N_R V = S =
diag(eps_i)``, exactly, on the float coefficients of ``N_R`` (:func:`mimoilc.smith.smith_form`);
(3) per invariant factor ``eps_i = z^{d_i} eps_is eps_iu`` and ``L_Si = eps_iu(1/z) / (beta_i
z^{d_i} eps_is)``, ``beta_i = eps_iu(1)^2``; (4) ``(E10) L = D_R V L_S U``, so ``L G = D_R V
(L_S S) V^-1 D_R^-1``.

``L`` is assembled *exactly*: with ``A(z) = z^K eps_rs(z)`` the common denominator (the
``eps_is`` are nested because the ``eps_i`` divide each other), ``L = P(z) / A(z)`` where the
polynomial matrix ``P = D_R V diag(c_i) U`` is multiplied out in rational arithmetic and rounded
once. Hence the size of the coefficients of ``U, V`` (hundreds or thousands of bits) never meets
floating-point cancellation, and for a minimum-phase plant ``L = D_R N_R^-1`` to rounding.
``L = z^preview Lbar`` with ``Lbar = [P(z) z^-N] [z^{deg eps_rs} / eps_rs(z)]``: a causal FIR
part (shift register) in series with a cascade of first/second-order sections built from the
roots of ``eps_rs``; its poles are those roots and ``0``, so ``Lbar`` is stable by
construction, and this is checked.

Zero-phase factor (``zero_phase``). Default ``"common"``: every channel gets the zero-phase
factor of the *last* invariant factor, ``L_Si = phi_r / eps_i`` with
``phi_r = eps_ru(1/z) eps_ru(z) / beta_r`` (stable, because ``eps_iu | eps_ru``), so

    L = phi_r D_R V S^-1 U = phi_r D_R N_R^-1 = phi_r G^-1,    L G = phi_r I,

which is zero phase *as a matrix* and independent of the choice of ``U, V``. Its error
``sigma_max(I - L G) = |1 - phi_r|`` is the least any zero-phase factorisation of the invariant
factors allows (the spectral radius of ``T diag(1 - phi_i) T^-1`` is ``max_i |1 - phi_i|``;
:meth:`MimoZpetcDesign.zero_phase_bound`). It is assembled as ``L = D_R M rev(eps_ru) /
(beta_r z^K eps_rs)`` with ``M = V diag(eps_r / eps_i) U = eps_r N_R^-1`` computed exactly, so the
large coefficients of ``U, V`` cancel exactly and only the denominator comes from rounded roots.
``"per-factor"`` is the literal per-invariant-factor ZPETC: ``I - L G = T diag(1 - phi_i)
T^-1``, ``T = D_R V``, whose conditioning multiplies the droop (about ``1e13`` on the printer's
SP^, whose ``eps_2`` holds all fourteen zeros).

Choice of ``U, V`` (only for ``zero_phase="per-factor"``: ``L G`` depends on it away from
``w = 0`` when ``G`` has unstable zeros). Default ``uv="least-degree"``: the Smith form's
least-degree pivoting and :func:`mimoilc.smith.reduce_uv`, on a canonical MFD (monic ``D_R`` for
equal controllability indices), so the result does not depend on the realisation: ``L`` is
assembled exactly (large coefficients cost degree, not accuracy) and the degrees of ``U, V`` set
the McMillan degree and preview of ``L``. ``uv="conditioned"`` (for study) uses the remaining
freedom (``V[:, J] += V[:, :i0] B``, ``V[:, :i0] += V[:, J] C`` by alternating weighted least
squares) to lower ``sum_w ||X||_F^2 ||Y||_F^2`` with ``X = T[:, J]``, ``Y = T^-1[J, :]``, since
``sigma_max(I - L G) <= |1 - phi| ||X|| ||Y||``; on Example 7 it moved ``sigma_max(I - L G)`` by a
few per cent and raised the preview from 5 to 12 or more.

Units. The design runs on a normalised ``G~`` (common scale divided out; zeros at ``z = 1`` of
integrating loops inverted exactly, ``L = L~ D^-1``; :mod:`mimoilc.core.scaling`,
:mod:`mimoilc.core.integrators`), so ``k G`` gives ``L / k``. With the default common zero-phase
factor, ``L G = phi_r I`` for any channel units ``Do G Di`` as well (E3/E7/E8 invariant);
``zero_phase="per-factor"`` gives ``L G = T diag(phi_i) T^-1``, whose ``sigma_max(I - L G)``
depends on the channel units. Zeros on the unit circle other than ``z = 1`` are compensated
(zero phase: nothing is learnt at their frequency); a zero at ``z = 1`` that is not in one
loop's row of ``G`` is refused.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from mimoilc import _validate
from mimoilc.core.filters import PreviewFilter
from mimoilc.core.integrators import split_integrators
from mimoilc.core.scaling import normalise, rescale_filter, scaled_model
from mimoilc.core.threads import one_blas_thread
from mimoilc.errors import DesignError, OptionError
from mimoilc.inversion.factorise import (
    InvariantFactorSplit,
    SmithDesign,
    _check_normal_rank,
    _refuse_unaligned_zero_at_one,
    _to_model,
    eps_r_inverse,
    factorise,
    nested_splits,
    rev,
    scaled,
    smith_fields,
    zero_phase_factor,
)
from mimoilc.inversion.polymatrix import ExactPolyMatrix
from mimoilc.inversion.realise import realise_filter
from mimoilc.inversion.smith import _condition_uv, _real_lstsq  # noqa: F401  (test_uv_conditioning)
from mimoilc.inversion.ss_inverse import state_space_inverse
from mimoilc.inversion.ss_zpetc import state_space_zpetc, zero_phase_values

__all__ = ["MimoZpetcDesign", "InvariantFactorSplit", "design_mimo_zpetc", "LOOSE_LG_TOL"]

#: ``max sigma(L G - phi_r I) / max phi_r`` that ``"auto"`` accepts (in ``notes``) from the
#: state-space route when its check fails and the Smith route cannot start (a SISO loop with an
#: integrator and gain over 10^11 of range); E3 moves by at most this times ``|q|``.
LOOSE_LG_TOL = 1e-4


@dataclass(frozen=True, eq=False, repr=False)
class MimoZpetcDesign(SmithDesign):
    """A MIMO ZPETC learning filter (E10) and what it achieved.

    The fields shared with ZMETC, ``lg``, ``lg_error`` and ``zero_report`` come from
    :class:`mimoilc.inversion.factorise.SmithDesign`.

    Attributes
    ----------
    filter : PreviewFilter
        ``L = z^preview Lbar``, shape ``(q, p)``.
    preview : int
        Preview [samples].
    stable : bool
        ``Lbar`` has all poles strictly inside the unit circle (always true; checked), apart
        from the running sums ``D^-1`` of integrating loops (``filter.integrators``): zeros of
        ``G`` at ``z = 1`` are inverted exactly, ``L = L~ D^-1`` (:mod:`mimoilc.core.integrators`).
    unstable_zeros : ndarray of complex
        Unstable transmission zeros (roots of the ``eps_iu``).
    zeros_from_smith, zeros_ab08nd : ndarray of complex
        Finite zeros from the invariant factors; Rosenbrock-pencil zeros (SLICOT AB08ND).
    invariant_factors : list of ndarray
        ``eps_i`` as float coefficient arrays (ascending powers of ``z``).
    splits : tuple of InvariantFactorSplit
        Step-3 factorisation of each ``eps_i``.
    smith_residual : float
        ``max|U N V - S| / (max|U| max|N| max|V|)``, factors rounded (exact in rationals).
    smith_exact : bool
        ``U N_R V == S`` exactly.
    uv_coefficient_bits : int
        Largest numerator/denominator bit length in ``U, V`` (the input needs ~60-80 bits).
    uv_choice : str
        ``"least-degree"`` or ``"conditioned"`` (see the module docstring).
    mfd, smith : RightMFD, SmithForm
        The right MFD and the exact Smith form used (with the final ``U, V``).
    model : StateSpaceModel
        The (minimal) design model ``G``; ``G~ = D^-1 G`` for an integrating loop.
    realisation : str
        How ``Lbar`` was realised (:func:`mimoilc.inversion.realise.realise_filter`).
    lg_error_max : float
        ``max_w sigma_max(I - L G)`` on a 1024-point grid of ``[0, pi]``.
    zero_phase : {"common", "per-factor"}
        The zero-phase factorisation used (``design_mimo_zpetc``'s default: ``"common"``).
    route : {"smith", "state-space"}
        How ``L`` was computed (module docstring). On the state-space route there is no MFD or
        Smith form: ``mfd``, ``smith`` are ``None``, ``invariant_factors``, ``splits`` and
        ``zeros_from_smith`` empty, ``smith_residual`` NaN, ``smith_exact`` false.
    notes : tuple of str
        Why the route was taken (e.g. a failed state-space check and the fallback).
    zero_phase_beta : float
        ``beta_r`` of ``phi_r`` on the state-space route with unstable zeros (NaN otherwise; the
        Smith route keeps it in ``splits``).

    Examples
    --------
    With ``zero_phase="common"`` the bound of :meth:`zero_phase_bound` is attained:

    >>> import numpy as np
    >>> from mimoilc import StateSpaceModel
    >>> def tf(zeros, poles, k):
    ...     return StateSpaceModel.from_zpk(zeros, poles, k, 1e-3)
    >>> G = StateSpaceModel.from_blocks([[tf([2.0], [0.5, 0.3], 1.0), tf([], [0.6], 0.3)],
    ...                                  [tf([], [0.4], 0.2), tf([], [0.7], 1.0)]])
    >>> d = design_mimo_zpetc(G)
    >>> w = np.linspace(0, np.pi, 9)
    >>> d.preview, bool(np.allclose(d.lg_error(w), d.zero_phase_bound(w)))
    (2, True)
    """

    method_name = "mimo-zpetc"

    uv_coefficient_bits: int = 0
    uv_choice: str = "least-degree"
    lg_error_max: float = float("nan")
    zero_phase: str = "common"
    route: str = "smith"
    notes: tuple = ()
    zero_phase_beta: float = float("nan")

    @property
    def compensation(self) -> str:
        """How the unstable zeros are compensated (for :meth:`zero_report`)."""
        if self.route == "state-space" and self.unstable_zeros.size:
            return ("zero phase (E10, common): L G = phi_r I, phi_r = |f(z)|^2 / beta with f "
                    "the unstable zeros' polynomial (state-space route)")
        if self.route == "state-space":
            return "none: no zero on or outside the unit circle, L = G^-1 (state-space route)"
        return f"zero phase (E10, {self.zero_phase}): L G = D_R V (L_S S) V^-1 D_R^-1"

    def zero_phase_bound(self, w: Any) -> np.ndarray:
        """``|1 - phi_r(e^{jw})|`` with ``phi_r = |eps_ru(e^{jw})|^2 / beta_r`` the zero-phase factor
        of the last invariant factor, shape ``(n_freq,)``.

        A lower bound of ``sigma_max(I - L G)`` for every E10 filter built from zero-phase factors
        of the invariant factors (the spectral radius of ``T diag(1 - phi_i) T^-1`` is
        ``max_i |1 - phi_i|``), attained exactly by ``zero_phase="common"`` (``L G = phi_r I``).
        """
        w = np.atleast_1d(np.asarray(w, dtype=float))
        z = np.exp(1j * w)
        if self.route == "state-space":  # phi_r from the compensated zeros (none: phi_r = 1)
            return np.abs(1.0 - zero_phase_values(self.unstable_zeros, self.zero_phase_beta, z))
        return np.abs(1.0 - zero_phase_factor(nested_splits(self.splits)[-1], z))

    def designed_lg_error(self, w: Any) -> np.ndarray:
        """``sigma_max(I - L G)`` predicted from the factors, ``D_R V (L_S S - I) V^-1 D_R^-1``,
        evaluated without the state-space realisation, shape ``(n_freq,)``."""
        w = np.atleast_1d(np.asarray(w, dtype=float))
        z = np.exp(1j * w)
        if self.zero_phase == "common" or self.route == "state-space":
            return self.zero_phase_bound(w)
        T = (self.mfd.D @ self.smith.V.to_float()).evaluate(z)
        phi = np.stack([zero_phase_factor(s, z) for s in nested_splits(self.splits)], axis=1)
        E = T @ ((phi - 1.0)[:, :, None] * np.linalg.inv(T))
        return np.linalg.norm(E, ord=2, axis=(1, 2))


# ------------------------------------------------------------------------------- design
def design_mimo_zpetc(
    model: Any,
    *,
    mfd_method: str = "auto",
    mfd_tol: float = 1e-6,
    zero_phase: str = "common",
    uv: str = "least-degree",
    uv_degree: int = 1,
    uv_weight: str = "error",
    uv_passes: int = 3,
    unstable_tol: float = 1e-9,
    r_infinity: float = 1e8,
    coef_tol: float = 1e-13,
    minimal: bool = True,
    dps: int = 50,
    route: str = "auto",
    ss_margin: float = 1e-6,
) -> MimoZpetcDesign:
    """MIMO ZPETC learning filter ``L = D_R V L_S U`` (E10) for a stable square system.

    Parameters
    ----------
    model : StateSpaceModel or anything :func:`mimoilc.systems.as_model` accepts
        The design model ``G = SP^`` (``p x p``, stable, proper, discrete time).
    mfd_method : {"auto", "toeplitz", "tb03ad"}
        Route for the right MFD (:func:`mimoilc.mfd.right_mfd`); ``"auto"``: TB03AD, falling back
        to (and comparing with) the block-Toeplitz route if it misses ``mfd_tol``.
    mfd_tol : float
        Largest accepted ``max_w ||N D^-1 - G|| / max_w ||G||`` (:meth:`RightMFD.check`).
    zero_phase : {"common", "per-factor"}
        ``L G = phi_r I`` (default, module docstring) or the per-invariant-factor ZPETC.
    uv : {"least-degree", "conditioned"}
        Choice of the unimodular ``U, V`` (module docstring). Only matters with unstable zeros.
    uv_degree : int
        Polynomial degree of the least-squares correction for ``uv="conditioned"``.
    uv_weight : {"error", "flat"}
        Frequency weight of that least-squares problem: ``min(|1 - phi|, 1)^2`` or ``1``.
    uv_passes : int
        Alternating B/C passes for ``uv="conditioned"``.
    unstable_tol : float
        Zeros with ``|z| >= 1 - unstable_tol`` count as unstable (on-circle zeros included).
    r_infinity : float
        Roots of an invariant factor with ``|z| > r_infinity`` are taken as zeros at infinity
        created by rounding-level leading coefficients (reported, not inverted). So are the
        largest roots in excess of the number of finite zeros found by AB08ND (a k-fold zero at
        infinity perturbed by a rounding-level leading coefficient becomes k roots of modulus
        about ``eps^(-1/k)``; the product of their factors ``1 - z/r`` is 1 to rounding).
    coef_tol : float
        Coefficients of ``N_R`` below ``coef_tol`` times the largest one of their column are set
        to zero before the exact Smith form (they are rounding noise of structural zeros).
    minimal : bool
        Reduce the realisation of ``Lbar`` with TB01PD (rank tolerances ``1e-10``, ``1e-12``,
        default, in that order); a reduction is kept only if it agrees with the full realisation
        to ``1e-10`` relative on a 257-point grid of the unit circle.
    dps : int
        Decimal digits for the root isolation of the invariant factors.
    route : {"auto", "state-space", "smith"}
        ``"auto"``: the state-space inverse when no zero has ``|z| >= 1 - ss_margin``, the
        state-space ``L = phi_r G^-1`` when the zeros with ``|z| >= 1 - ss_margin`` all have
        ``|z| >= 1 - unstable_tol`` (none repeated) and ``zero_phase`` is ``"common"`` (zeros
        at ``z = 1`` of integrating loops inverted first), each falling back to the Smith route
        if its check fails (said in ``notes``); else the Smith route.
        ``"state-space"`` raises :class:`DesignError` where ``"auto"`` would fall back. The MFD,
        Smith-form and ``uv`` options apply to the Smith route only.
    ss_margin : float
        Zeros with ``|z| >= 1 - ss_margin`` (on, outside or near the unit circle) send the design to
        the Smith route, where ``unstable_tol`` decides which of them are compensated.

    Returns
    -------
    MimoZpetcDesign

    Raises
    ------
    ContinuousTimeError
        Continuous-time input.
    ImproperSystemError
        Improper transfer matrix.
    NotSquareError
        ``p != q``: E10 needs ``N_R`` square (a non-square plant has no Smith-form inverse).
    UnstableSystemError
        Unstable ``G``: the filter is designed for the process sensitivity of a stabilised loop.
    DesignError
        Normal-rank-deficient ``G``, or a failed internal check (MFD, Smith form, stability).

    Examples
    --------
    A minimum-phase 2 x 2 plant: the filter is ``G^-1`` (with one sample of preview), so
    ``I - L G`` vanishes to rounding.

    >>> from mimoilc import StateSpaceModel, design_mimo_zpetc
    >>> def tf(zeros, poles, k):
    ...     return StateSpaceModel.from_zpk(zeros, poles, k, 1e-3)
    >>> G = StateSpaceModel.from_blocks([[tf([0.2], [0.5, 0.3], 1.0), tf([], [0.6], 0.3)],
    ...                                  [tf([], [0.4], 0.2), tf([], [0.7], 1.0)]])
    >>> d = design_mimo_zpetc(G)
    >>> d.preview, d.stable, d.lg_error_max < 1e-9
    (1, True, True)
    """
    if zero_phase not in ("common", "per-factor"):
        raise OptionError(f"zero_phase must be 'common' or 'per-factor', got {zero_phase!r}")
    if uv not in ("conditioned", "least-degree"):
        raise OptionError(f"uv must be 'least-degree' or 'conditioned', got {uv!r}")
    if route not in ("auto", "state-space", "smith"):
        raise OptionError(f"route must be 'auto', 'state-space' or 'smith', got {route!r}")
    model = _to_model(model)  # improper transfer functions refused first
    _validate.require_exact_states(model, "MIMO ZPETC (E10)")  # bounded work, before any
    notes, loose = (), None
    if route != "smith":
        with one_blas_thread():  # small dense algebra: threads only oversubscribe
            ss, why, loose = _state_space_design(model, zero_phase, ss_margin, unstable_tol,
                                                 r_infinity)
        if ss is not None:
            return ss
        if route == "state-space":
            raise DesignError(f"MIMO ZPETC (E10), state-space route: {why}")
        notes = (why,)
    # unit-free, on G~ = D^-1 SP / 2^e (zeros at z = 1 inverted; factorise does both)
    try:
        fx = factorise(model, what="MIMO ZPETC (E10)", mfd_method=mfd_method,
                       mfd_tol=mfd_tol, unstable_tol=unstable_tol, r_infinity=r_infinity,
                       coef_tol=coef_tol, dps=dps)
    except DesignError as exc:  # the Smith route cannot start: the looser state-space L
        if loose is None:
            raise
        return dataclasses.replace(loose, notes=loose.notes + (
            f"the Smith route failed ({exc}): the state-space L was kept",))
    g, mfd, sf, p = fx.g, fx.mfd, fx.sf, fx.g.n_outputs
    eps_s, eps_u, d_cum, betas, unstable = fx.eps_s, fx.eps_u, fx.d_cum, fx.betas, fx.unstable
    Ts = g.Ts
    # U, V choice
    i0 = next((i for i in range(p) if eps_u[i].degree() > 0), p)
    uv_used = "least-degree"
    if uv == "conditioned" and zero_phase == "per-factor" and i0 < p and i0 > 0 and unstable.size:
        wgrid = np.linspace(0.0, np.pi, 128)
        zgrid = np.exp(1j * wgrid)
        phi = np.abs(np.prod(zgrid[:, None] - unstable[None, :], axis=1)) ** 2 / float(betas[-1])
        weight = np.minimum(np.abs(1.0 - phi), 1.0) ** 2 if uv_weight == "error" else np.ones_like(phi)
        sf = _condition_uv(sf, mfd.D, i0, wgrid, weight, int(uv_degree), int(uv_passes))
        uv_used = "conditioned"

    # 4. L = D_R V diag(c_i) U / A,  A = z^K eps_rs
    K = d_cum[-1] + eps_u[-1].degree()
    D_ex = mfd.D.to_exact()
    if zero_phase == "common":
        # L = phi_r N^-1 with phi_r = eps_ru(1/z) eps_ru(z) / beta_r, N^-1 = M / eps_r where
        # M = V diag(eps_r / eps_i) U is exact (eps_i | eps_r); only the denominator
        # eps_r / eps_ru ~ z^{d_r} eps_rs comes from rounded roots, so the exact cancellations
        # inside M (huge U, V coefficients) are kept: P = D M rev(eps_ru) / beta_r.
        P_exact = scaled(eps_r_inverse(fx), rev(eps_u[-1]) * (1 / betas[-1]))
    else:
        from flint import fmpq_poly  # python-flint: a slow import, on the Smith route only
        diag = []
        for i in range(p):
            ratio = eps_s[-1] // eps_s[i]
            m_i = eps_u[i].degree()
            rev_i = rev(eps_u[i])
            shift = K - (d_cum[i] + m_i)
            diag.append(rev_i.left_shift(shift) * ratio * (1 / betas[i]))
        Lmid = ExactPolyMatrix.from_rows(
            [[diag[i] if i == j else fmpq_poly([]) for j in range(p)] for i in range(p)]
        )
        P_exact = D_ex @ sf.V @ Lmid @ sf.U
    filt, preview, realisation = realise_filter(P_exact, eps_s[-1], K, Ts, dps, minimal)
    stable = filt.is_stable()
    filt = rescale_filter(PreviewFilter.with_integrators(filt, fx.factor), fx.exponent,
                          fx.mantissa)
    if sf is not fx.sf:  # the conditioned U, V
        fx = dataclasses.replace(fx, sf=sf)
    design = MimoZpetcDesign(**smith_fields(fx, filt, preview, stable, realisation),
                             uv_coefficient_bits=sf.coefficient_bits(), uv_choice=uv_used,
                             zero_phase=zero_phase, route="smith", notes=notes)
    wg = np.linspace(0.0, np.pi, 1024)
    object.__setattr__(design, "lg_error_max", float(np.max(design.lg_error(wg))))
    return design



def _state_space_design(model, zero_phase: str, ss_margin: float, unstable_tol: float,
                        r_infinity: float):
    """``(design, "", None)`` by a state-space route, or ``(None, why not, looser)``.

    ``looser``: the common-zero-phase design whose check missed the exact inverse's tolerance
    but met :data:`LOOSE_LG_TOL`, for the auto route when the Smith route cannot start (else
    ``None``). Module docstring for the routes.

    No zero with ``|z| >= 1 - ss_margin``: the exact inverse
    (:func:`mimoilc.inversion.ss_inverse.state_space_inverse`). Zeros with ``|z| >= 1 -
    unstable_tol`` (none in between) and ``zero_phase="common"``: ``L = phi_r G^-1``
    (:func:`mimoilc.inversion.ss_zpetc.state_space_zpetc`). Zeros at ``z = 1`` of integrating
    loops are inverted by running sums as on the Smith route (``SP = D G~``, ``L = L~ D^-1``).
    Square-ness, stability, normal rank and unaligned zeros at ``z = 1`` are checked as on the
    Smith route (same errors).
    """
    if model.n_outputs != model.n_inputs:
        return None, "not square: the Smith route refuses it", None
    _validate.require_stable(model)
    zeros = model.zeros()  # first: ~1 ms, so a plant for the Smith route pays almost nothing
    at_one = np.abs(zeros - 1.0) <= ss_margin
    nrm, g, factor, loose = None, None, None, ""
    if np.any(at_one):  # integrating loops: SP = D G~, as on the Smith route
        nrm = normalise(model)
        g, factor = split_integrators(nrm.normalised)
        _refuse_unaligned_zero_at_one(g, "MIMO ZPETC (E10)")
        g = g.minimal()
        zeros = g.zeros()
    mag = np.abs(zeros)
    unstable = mag >= 1.0 - unstable_tol
    near = (mag >= 1.0 - ss_margin) & ~unstable
    if np.any(near):
        return None, (f"G has a zero of modulus {np.max(mag[near]):.6g} in [1 - {ss_margin:g}, "
                      f"1 - {unstable_tol:g}) (near the unit circle): designed by the Smith route"), None
    if np.any(mag > r_infinity):  # the Smith route takes them for zeros at infinity
        return None, f"G has a zero of modulus {np.max(mag):.3g} > {r_infinity:g}: Smith route", \
            None
    if np.any(unstable) and zero_phase != "common":
        return None, ("zero_phase='per-factor' depends on the Smith form's U, V: designed by the "
                      "Smith route"), None
    if np.any(np.abs(zeros - 1.0) <= ss_margin):
        return None, "G~ has a zero at z = 1 left: designed by the Smith route", None
    if nrm is None:
        nrm = normalise(model)  # unit-free, as on the Smith route
        g = nrm.normalised.minimal()
    _check_normal_rank(g)
    if not np.any(unstable):
        inv = state_space_inverse(g)
        if not inv.ok:
            return None, (f"the state-space inverse failed its check ({inv.reason}): designed "
                          "by the Smith route"), None
        lbar, preview, zu, beta = inv.lbar, inv.preview, np.zeros(0, dtype=complex), np.nan
        how = inv.realisation
        note = (f"state-space route: exact inverse, preview {inv.preview} from the zeros at "
                f"infinity {list(inv.infinite_zero_orders)}, {inv.realisation} Lbar of "
                f"{inv.lbar.n_states} states; max sigma(I - L G) = {inv.lg_error:.2e} (accepted "
                f"<= {inv.tolerance:.2e}, cond G <= {inv.condition:.3g})")
    else:
        zp = state_space_zpetc(g, unstable_tol=unstable_tol)
        if not zp.ok:
            why = (f"the state-space zero-phase route failed its check ({zp.reason}): "
                   "designed by the Smith route")
            if not (zp.lbar is not None and zp.lbar.is_stable() and zp.lg_error <= LOOSE_LG_TOL):
                return None, why, None
            loose = why
        lbar, preview, zu, beta = zp.lbar, zp.preview, zp.unstable_zeros, zp.beta
        how = zp.realisation
        note = (f"state-space route: L = phi_r G^-1 (common zero phase), preview "
                f"{zp.inverse_preview} + {zu.size} unstable zeros, {zp.realisation} Lbar of "
                f"{lbar.n_states} states; max sigma(L G - phi_r I) / max phi_r = "
                f"{zp.lg_error:.2e} (" + (f"above the {zp.tolerance:.2e} of an exact inverse, "
                f"accepted <= {LOOSE_LG_TOL:g}; the criteria are evaluated on this L" if loose
                else f"accepted <= {zp.tolerance:.2e}") + f", cond G <= {zp.condition:.3g})")
    filt = rescale_filter(PreviewFilter.with_integrators(PreviewFilter(lbar, preview), factor),
                          nrm.exponent, nrm.mantissa)
    empty = np.zeros(0, dtype=complex)
    design = MimoZpetcDesign(
        filter=filt, preview=preview, stable=filt.is_stable(), unstable_zeros=zu,
        zeros_from_smith=empty, zeros_ab08nd=zeros, invariant_factors=[], splits=(),
        smith_residual=float("nan"), smith_exact=False, mfd=None, smith=None,
        model=scaled_model(g, nrm.exponent, nrm.mantissa), uv_coefficient_bits=0,
        uv_choice="none", zero_phase=zero_phase, route="state-space", notes=(note,),
        realisation=how, zero_phase_beta=float(beta))
    wg = np.linspace(0.0, np.pi, 1024)
    object.__setattr__(design, "lg_error_max", float(np.max(design.lg_error(wg))))
    return (None, loose, design) if loose else (design, "", None)
