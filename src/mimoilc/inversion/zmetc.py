"""ZMETC learning filters: the magnitude-matching sibling of ZPETC (theory pages: SISO ZPETC and ZMETC).

ZPETC (E9, E10) cancels the *phase* of the unstable zeros and keeps a zero-phase factor
``phi = |B_u|^2 / beta`` whose magnitude grows away from DC (for Example 7's zero at
``u = 1.1025``, ``phi(-1) = (1 + u)^2 / (1 - u)^2 ~ 420``). ZMETC instead cancels their
*magnitude*: the unstable zeros are replaced by their mirror images ``1/u``, so that ``L G`` is
the all-pass

    psi(z) = B_u(z) / rev(B_u)(z),   rev(p)(z) = z^m p(1/z)  (roots 1/u, inside the circle),

with ``|psi(e^{jw})| = 1`` and ``psi(1) = B_u(1) / B_u(1) = 1`` (exact at DC, no ``beta``), and::

    |1 - psi| <= 2  everywhere  (no high-frequency amplification),

at the price of the all-pass's phase lag (``|1 - psi| < 1`` only while its phase is below
60 degrees).

SISO (theory pages: SISO ZPETC and ZMETC). ``G = K B_s B_u / A`` (the factorisation of
:func:`mimoilc.zpetc.design_zpetc`: ``B_s``, ``B_u`` monic, relative degree ``d + m`` above
``deg B_s``)::

    L = A / (K B_s rev(B_u)) = A / (K B_s z^m B_u(1/z)),   L G = psi,

non-causal with preview ``d`` (``z^-d L`` is proper): ``m`` samples less than ZPETC's ``d + m``,
since ``psi`` is causal.

MIMO (the source names it as open work). With the right MFD, exact Smith form and nested split
``eps_i = z^{d_i} eps_is eps_iu`` of :mod:`mimoilc.mimo_zpetc` (steps 1-3), every channel gets the
all-pass of the *last* invariant factor, ``psi_r = eps_ru / rev(eps_ru)``::

    L = psi_r G^-1 = psi_r D_R N_R^-1,    L G = psi_r I,

which, like the common ZPETC, does not depend on the choice of ``U, V``; and ``I - L G =
(1 - psi_r) I``, so ``sigma_max(I - L G) = |1 - psi_r| <= 2``. It is assembled exactly as the
common ZPETC is: with ``M = V diag(eps_r / eps_i) U = eps_r N_R^-1`` multiplied out in rational
arithmetic,

    L = D_R M / (z^{d_r} eps_rs rev(eps_ru)),

so its poles are the roots of ``eps_rs`` and of ``rev(eps_ru)`` (``1/u``), all strictly inside,
plus ``0``. The preview is ``deg(D_R M) - d_r - deg eps_rs - deg eps_ru``, i.e. ``deg eps_ru``
samples less than the common ZPETC's. Zeros *on* the unit circle cannot be mirrored (the
all-pass would cancel them with poles on the circle) and are refused, with one exception: zeros
at ``z = 1`` of an integrating loop (``SP = D G~``) are inverted exactly, ``L = L~ D^-1`` with
``L~`` the ZMETC of ``G~`` (:mod:`mimoilc.core.integrators`). The design runs on a power-of-two
normalised model (:mod:`mimoilc.core.scaling`): ``k SP`` gives ``L / k``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mimoilc import _validate
from mimoilc.core.filters import PreviewFilter
from mimoilc.core.integrators import IntegratorFactor, split_integrators
from mimoilc.core.result import DesignResult
from mimoilc.core.scaling import rescale_filter
from mimoilc.core.systems import StateSpaceModel, as_model
from mimoilc.errors import DesignError, OptionError
from mimoilc.inversion.factorise import (
    SmithDesign,
    _to_model,
    eps_r_inverse,
    factorise,
    nested_splits,
    rev,
    smith_fields,
)
from mimoilc.inversion.realise import realise_filter
from mimoilc.inversion.zpetc import design_zpetc

__all__ = ["ZmetcDesign", "MimoZmetcDesign", "allpass_response", "design_zmetc",
           "design_mimo_zmetc"]


def allpass_response(unstable_zeros: Any, w: Any) -> np.ndarray:
    """All-pass ``psi(e^{jw}) = prod_u (z - u) / (1 - u z)``, shape ``(n_freq,)``.

    ``u`` is a conjugate-closed set of zeros; ``psi = 1`` for no zeros.

    Parameters
    ----------
    unstable_zeros : array_like of complex
        The zeros ``u`` (``|u| > 1``), closed under conjugation.
    w : array_like, shape (n_freq,)
        Grid [rad/sample].

    Returns
    -------
    ndarray of complex, shape (n_freq,)

    Examples
    --------
    ``|psi| = 1``; for ``u = 2``: ``psi(1) = 1``, ``psi(-1) = -1``:

    >>> import numpy as np
    >>> psi = allpass_response([2.0], [0.0, 1.0, np.pi])
    >>> np.abs(psi).round(12).tolist(), psi[[0, 2]].real.round(12).tolist()
    ([1.0, 1.0, 1.0], [1.0, -1.0])
    """
    w = np.atleast_1d(np.asarray(w, dtype=float))
    z = np.exp(1j * w)
    u = np.asarray(unstable_zeros, dtype=complex).ravel()
    if u.size == 0:
        return np.ones(z.size, dtype=complex)
    return np.prod((z[:, None] - u[None, :]) / (1.0 - u[None, :] * z[:, None]), axis=1)


def _refuse_on_circle(zu: np.ndarray, circle_tol: float) -> None:
    on = np.abs(np.abs(zu) - 1.0) <= circle_tol
    if np.any(on):
        raise DesignError(
            f"ZMETC cannot mirror zeros on the unit circle ({np.sort_complex(zu[on])}, "
            f"| |u| - 1 | <= {circle_tol:g}): the all-pass would cancel them with poles on the "
            "circle. Use ZPETC (its zero-phase factor vanishes there) or the H-infinity design"
        )


@dataclass(frozen=True, eq=False, repr=False)
class ZmetcDesign(DesignResult):
    """A SISO ZMETC learning filter ``L = A / (K B_s rev(B_u))``.

    Attributes
    ----------
    filter : PreviewFilter
        ``L = z^preview Lbar``.
    preview : int
        ``d`` [samples].
    delay : int
        ``d`` (as in :class:`mimoilc.zpetc.ZpetcDesign`).
    gain : float
        ``K``, the first nonzero Markov parameter of ``G``.
    stable_zeros, unstable_zeros : ndarray of complex
        Roots of ``B_s`` and ``B_u``; the poles of ``Lbar`` are ``stable_zeros``,
        ``1 / unstable_zeros`` and ``0``.
    stable : bool
        ``Lbar`` is Schur stable (checked).
    model : StateSpaceModel
        The (minimal) design model.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc import StateSpaceModel
    >>> d = design_zmetc(StateSpaceModel.from_zpk([2.0], [0.5, 0.3], 1.0, 1e-3))
    >>> w = np.linspace(0, np.pi, 9)
    >>> bool(np.allclose(d.lg(w), d.allpass(w))), bool(np.allclose(np.abs(d.lg(w)), 1.0))
    (True, True)
    """

    method_name = "zmetc"

    filter: PreviewFilter
    preview: int
    delay: int
    gain: float
    stable_zeros: np.ndarray
    unstable_zeros: np.ndarray
    stable: bool
    model: StateSpaceModel = field(repr=False)

    def allpass(self, w: Any) -> np.ndarray:
        """The designed ``L G = psi = B_u / rev(B_u)`` (``|psi| = 1``), shape ``(n_freq,)``."""
        return allpass_response(self.unstable_zeros, w)

    def lg(self, w: Any) -> np.ndarray:
        """``L(e^{jw}) G(e^{jw})`` from the realisations, shape ``(n_freq,)`` (``L~ G~`` for an
        integrating loop: ``model`` is ``G~``)."""
        w = np.atleast_1d(np.asarray(w, dtype=float))
        return (self.filter.tilde.freqresp(w) @ self.model.freqresp(w))[:, 0, 0]

    def lg_error(self, w: Any) -> np.ndarray:
        """``|1 - L G|``, shape ``(n_freq,)``."""
        return np.abs(1.0 - self.lg(w))


def design_zmetc(model: Any, *, unstable_tol: float = 1e-9, circle_tol: float = 1e-6) -> ZmetcDesign:
    """SISO ZMETC learning filter ``L = A / (K B_s z^m B_u(1/z))`` (theory pages: SISO ZPETC and ZMETC).

    Parameters
    ----------
    model : SISO model (anything :func:`~mimoilc.systems.as_model` accepts)
        Stable, proper, discrete time.
    unstable_tol : float
        Zeros with ``|z| >= 1 - unstable_tol`` count as unstable (as in ZPETC).
    circle_tol : float
        Unstable zeros with ``| |u| - 1 | <= circle_tol`` are on the unit circle: refused.

    Raises
    ------
    ContinuousTimeError
        Continuous-time input.
    ShapeError
        Not SISO, or identically zero.
    UnstableSystemError
        Unstable ``G``.
    DesignError
        A zero on the unit circle.

    Examples
    --------
    The unstable zero at 2 is mirrored, not given preview: the preview is the delay (1):

    >>> from mimoilc import StateSpaceModel
    >>> d = design_zmetc(StateSpaceModel.from_zpk([2.0], [0.5, 0.3], 1.0, 1e-3))
    >>> d.preview, d.stable, d.unstable_zeros.real.round(9).tolist()
    (1, True, [2.0])

    A zero on the unit circle cannot be mirrored:

    >>> from mimoilc.errors import DesignError, MimoIlcError
    >>> try:
    ...     design_zmetc(StateSpaceModel.from_zpk([-1.0], [0.5, 0.3], 1.0, 1e-3))
    ... except DesignError as exc:
    ...     print(isinstance(exc, MimoIlcError))
    True
    """
    z = design_zpetc(model, unstable_tol=unstable_tol)  # the factorisation G = K B_s B_u / A
    g = split_integrators(as_model(model))[0].minimal()  # G~: zeros at z = 1 are inverted
    zs, zu, d, K = z.stable_zeros, z.unstable_zeros, z.delay, z.gain
    _refuse_on_circle(zu, circle_tol)
    m = zu.size
    # Lbar = z^-d L = A / (K B_s rev(B_u) z^d),  rev(B_u) = prod(1 - u z) = prod(-u) prod(z - 1/u)
    den_roots = np.r_[zs, 1.0 / zu, np.zeros(d)] if m else np.r_[zs, np.zeros(d)]
    k = 1.0 / (K * float(np.real(np.prod(-zu)))) if m else 1.0 / K
    lbar = StateSpaceModel.from_zpk(g.poles(), den_roots, k, g.Ts)
    filt = PreviewFilter(lbar, d)
    if not filt.is_stable():
        raise DesignError(
            f"the causal part of L has a pole of modulus {lbar.spectral_radius():.6g} >= 1")
    filt = PreviewFilter.with_integrators(filt, IntegratorFactor((z.integrators,), g.Ts))
    return ZmetcDesign(filt, d, d, K, zs, zu, True, g)


@dataclass(frozen=True, eq=False, repr=False)
class MimoZmetcDesign(SmithDesign):
    """A MIMO ZMETC learning filter ``L = psi_r G^-1`` and what it achieved.

    The fields shared with MIMO ZPETC, ``lg``, ``lg_error`` and ``zero_report`` come from
    :class:`mimoilc.inversion.factorise.SmithDesign`.

    Attributes
    ----------
    filter : PreviewFilter
        ``L = z^preview Lbar``, shape ``(p, p)``.
    preview : int
        Preview [samples] (``deg eps_ru`` less than the common MIMO ZPETC's).
    stable : bool
        ``Lbar`` has all poles strictly inside the unit circle (checked).
    unstable_zeros : ndarray of complex
        Unstable transmission zeros (roots of the ``eps_iu``, cumulated over ``i``).
    allpass_zeros : ndarray of complex
        Roots of ``eps_ru`` (the last invariant factor's unstable part): the zeros of ``psi_r``.
    zeros_from_smith, zeros_ab08nd : ndarray of complex
        Finite zeros from the invariant factors / from SLICOT AB08ND, for comparison.
    invariant_factors : list of ndarray
        ``eps_i`` as float coefficients (ascending powers of ``z``).
    splits : tuple of InvariantFactorSplit
        Per-quotient factorisation (as in :class:`mimoilc.inversion.mimo_zpetc.MimoZpetcDesign`).
    smith_residual : float
    smith_exact : bool
    mfd : RightMFD
    smith : SmithForm
    model : StateSpaceModel
        The (minimal) design model ``G``.
    realisation : str
        How ``Lbar`` was realised (:func:`mimoilc.inversion.realise.realise_filter`).
    lg_error_max : float
        ``max_w sigma_max(I - L G)`` on a 1024-point grid of ``[0, pi]`` (``<= 2`` up to rounding).

    Examples
    --------
    ``sigma_max(I - L G) = |1 - psi_r|`` by design:

    >>> import numpy as np
    >>> from mimoilc import StateSpaceModel
    >>> def tf(zeros, poles, k):
    ...     return StateSpaceModel.from_zpk(zeros, poles, k, 1e-3)
    >>> G = StateSpaceModel.from_blocks([[tf([2.0], [0.5, 0.3], 1.0), tf([], [0.6], 0.3)],
    ...                                  [tf([], [0.4], 0.2), tf([], [0.7], 1.0)]])
    >>> d = design_mimo_zmetc(G)
    >>> w = np.linspace(0, np.pi, 9)
    >>> bool(np.allclose(d.lg_error(w), d.designed_lg_error(w)))
    True
    """

    method_name = "mimo-zmetc"
    compensation = "magnitude matching: mirrored into the all-pass psi_r, L G = psi_r I"

    allpass_zeros: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    lg_error_max: float = float("nan")

    def allpass(self, w: Any) -> np.ndarray:
        """``psi_r(e^{jw}) = eps_ru / rev(eps_ru)``, the designed ``L G = psi_r I``."""
        return allpass_response(self.allpass_zeros, w)

    def designed_lg_error(self, w: Any) -> np.ndarray:
        """``|1 - psi_r(e^{jw})|`` (``= sigma_max(I - L G)`` by design, ``<= 2``)."""
        return np.abs(1.0 - self.allpass(w))


def design_mimo_zmetc(
    model: Any,
    *,
    mfd_method: str = "auto",
    mfd_tol: float = 1e-6,
    unstable_tol: float = 1e-9,
    circle_tol: float = 1e-6,
    r_infinity: float = 1e8,
    coef_tol: float = 1e-13,
    minimal: bool = True,
    dps: int = 50,
) -> MimoZmetcDesign:
    """MIMO ZMETC learning filter ``L = psi_r G^-1`` (``L G = psi_r I``, ``|psi_r| = 1``).

    The options are those of :func:`mimoilc.inversion.mimo_zpetc.design_mimo_zpetc` that apply
    (``zero_phase`` and the ``uv*`` options do not: ``L`` is independent of ``U, V``), plus
    ``circle_tol``: unstable zeros with ``| |u| - 1 | <= circle_tol`` cannot be mirrored and are
    refused.

    Parameters
    ----------
    model : model, p x p
        Stable, square process sensitivity.
    mfd_method : {"auto", "toeplitz", "tb03ad"}
        How the right MFD is computed (:func:`mimoilc.inversion.mfd.right_mfd`).
    mfd_tol : float
        Rank tolerance of the MFD.
    unstable_tol : float
        Zeros with ``|z| >= 1 - unstable_tol`` count as unstable.
    circle_tol : float
        Zeros closer than this to the unit circle are refused (cannot be mirrored).
    r_infinity : float
        Invariant-factor roots beyond this modulus are taken as zeros at infinity.
    coef_tol : float
        Relative size below which polynomial coefficients are dropped.
    minimal : bool
        Return a minimal realisation of ``Lbar``.
    dps : int
        Decimal digits of the exact root isolation.

    Returns
    -------
    MimoZmetcDesign

    Raises
    ------
    ContinuousTimeError, ImproperSystemError, NotSquareError, UnstableSystemError
        As for :func:`~mimoilc.inversion.mimo_zpetc.design_mimo_zpetc`.
    OptionError
        Unknown ``mfd_method``.
    DesignError
        Normal-rank-deficient ``G``, a zero on the unit circle, or a failed internal check.

    Examples
    --------
    One unstable transmission zero (near 2.09), mirrored into ``psi_r``; the preview stays
    the delay:

    >>> from mimoilc import StateSpaceModel
    >>> def tf(zeros, poles, k):
    ...     return StateSpaceModel.from_zpk(zeros, poles, k, 1e-3)
    >>> G = StateSpaceModel.from_blocks([[tf([2.0], [0.5, 0.3], 1.0), tf([], [0.6], 0.3)],
    ...                                  [tf([], [0.4], 0.2), tf([], [0.7], 1.0)]])
    >>> d = design_mimo_zmetc(G)
    >>> d.preview, d.stable, d.allpass_zeros.real.round(4).tolist()
    (1, True, [2.0945])
    """
    if mfd_method not in ("auto", "toeplitz", "tb03ad"):
        raise OptionError(f"unknown MFD method {mfd_method!r}; use 'auto', 'toeplitz' or 'tb03ad'")
    model = _to_model(model)  # improper transfer functions refused first
    _validate.require_exact_states(model, "MIMO ZMETC")  # bounded work, before any
    # unit-free, on G~ = D^-1 SP / 2^e (zeros at z = 1 inverted; factorise does both)
    fx = factorise(model, what="MIMO ZMETC", mfd_method=mfd_method, mfd_tol=mfd_tol,
                    unstable_tol=unstable_tol, r_infinity=r_infinity, coef_tol=coef_tol, dps=dps)
    g = fx.g
    zu_r = nested_splits(fx.split_objs)[-1][0]
    _refuse_on_circle(zu_r, circle_tol)
    # L = psi_r eps_r^-1 D_R M with eps_r = z^{d_r} eps_rs eps_ru: P = D_R M exact, A = z^{d_r} s
    s_poly = fx.eps_s[-1] * rev(fx.eps_u[-1])
    filt, preview, realisation = realise_filter(eps_r_inverse(fx), s_poly, fx.d_cum[-1], g.Ts,
                                                dps, minimal)
    stable = filt.is_stable()
    filt = rescale_filter(PreviewFilter.with_integrators(filt, fx.factor), fx.exponent,
                          fx.mantissa)
    design = MimoZmetcDesign(**smith_fields(fx, filt, preview, stable, realisation),
                             allpass_zeros=np.sort_complex(np.asarray(zu_r, dtype=complex)))
    wg = np.linspace(0.0, np.pi, 1024)
    object.__setattr__(design, "lg_error_max", float(np.max(design.lg_error(wg))))
    return design
