"""Result types of the H-infinity learning filter (E11) and its verification, shared by all routes.

:class:`HinfDesign` is built only by :func:`make_design` (state-space single-block, two-block
and convex routes alike); :func:`verify_design` is the dense-grid E3 check of a designed
``L = z^p Lbar``; :func:`robustness_filter` checks the ``Q`` handed to a design.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mimoilc.analysis.norms import NormResult, linf_norm
from mimoilc.core.filters import PreviewFilter, ZeroPhaseFilter
from mimoilc.core.result import DesignResult
from mimoilc.core.systems import StateSpaceModel, check_same_ts
from mimoilc.errors import OptionError, ShapeError

# The result types are public (re-exported by mimoilc.hinf); make_design, robustness_filter,
# error_response and verify_design are internals of the two design routes (importable, not API).
__all__ = ["HinfAccuracyWarning", "HinfRegularisation", "HinfDesign"]


class HinfAccuracyWarning(UserWarning):
    """The gamma iteration could not certify levels that the computed filter achieves.

    Examples
    --------
    A :class:`UserWarning`; turn it into an error where an uncertified level is not acceptable:

    >>> import warnings
    >>> issubclass(HinfAccuracyWarning, UserWarning)
    True
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("error", HinfAccuracyWarning)
    ...     try:
    ...         warnings.warn("level not certified", HinfAccuracyWarning)
    ...     except HinfAccuracyWarning as w:
    ...         print("refused:", w)
    refused: level not certified
    """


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

    Examples
    --------
    The record of a design that needed no regularisation (``exact``: E11 was solved as stated):

    >>> r = HinfRegularisation(delays_absorbed=1, effective_preview=1)
    >>> r.exact, r.as_dict()["delays_absorbed"]
    (True, 1)
    >>> HinfRegularisation(weight_eps=1e-3, weight_zeros_moved=2).exact
    False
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


@dataclass(frozen=True, eq=False, repr=False)
class HinfDesign(DesignResult):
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

    Examples
    --------
    Returned by :func:`mimoilc.design_hinf` (and :func:`mimoilc.design_hinf_convex`):

    >>> from mimoilc import StateSpaceModel, design_hinf
    >>> sp = StateSpaceModel([[0.0]], [[1.0]], [[-1.5]], [[1.0]], 1e-3)  # zero at z = 1.5
    >>> d = design_hinf(sp, 2)
    >>> d.method, d.preview, d.filter.shape, d.regularisation.exact
    ('sb10dd', 2, (1, 1), True)
    >>> round(d.achieved_norm, 4)     # E3 on the model: 1.5^-2
    0.4444
    """

    method_name = "hinf"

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


def make_design(lbar: StateSpaceModel, preview: int, *, gamma: float, achieved: NormResult,
                weighted_norm: float, method: str, regularisation: HinfRegularisation,
                unstable_zeros: np.ndarray, gamma_bounds: tuple[float, float],
                n_iterations: int, info: dict, poles: np.ndarray | None = None) -> HinfDesign:
    """The one constructor of :class:`HinfDesign`: ``L = z^preview lbar`` and what it achieves.

    ``achieved`` is the verified E3 norm of the filter (:func:`verify_design`); ``stable`` is
    read from ``lbar`` (:meth:`StateSpaceModel.is_stable`'s rule, ``max |pole| < 1 - 1e-10``),
    from its ``poles`` when the caller has them (e.g. from a Schur form).
    """
    return HinfDesign(
        filter=PreviewFilter(lbar, preview),
        gamma=float(gamma),
        achieved_norm=achieved.norm,
        achieved_worst_w=achieved.worst_w,
        weighted_norm=weighted_norm,
        preview=preview,
        method=method,
        regularisation=regularisation,
        stable=(lbar.is_stable() if poles is None else
                bool(np.max(np.abs(poles), initial=0.0) < 1.0 - 1e-10)),
        unstable_zeros=unstable_zeros,
        gamma_bounds=gamma_bounds,
        n_iterations=n_iterations,
        info=info,
    )


def robustness_filter(Q: ZeroPhaseFilter | None, n_channels: int, Ts: float) -> ZeroPhaseFilter:
    """The robustness filter of a design: ``Q``, or ``I`` for ``None``, checked against ``SP``.

    Raises
    ------
    OptionError
        ``Q`` is not a :class:`ZeroPhaseFilter`.
    SamplingTimeError
        ``Q.Ts`` differs from ``Ts``.
    ShapeError
        ``Q`` has a different number of channels than ``SP`` has inputs.
    """
    if Q is None:
        return ZeroPhaseFilter.identity(n_channels, Ts)
    if not isinstance(Q, ZeroPhaseFilter):
        raise OptionError(f"Q must be a ZeroPhaseFilter or None, got {type(Q).__name__}")
    check_same_ts(Ts, Q.Ts)
    if Q.n_channels != n_channels:
        raise ShapeError(
            f"Q is {Q.n_channels}x{Q.n_channels} but SP has {n_channels} inputs (Q acts on f)"
        )
    return Q
