"""The finite-trial verdict (E2 for trials of ``N`` samples): norm and spectral radius of the
lifted trial map ``Q_N (I - L_N SP_N)``, dense or through the ``O(N)`` operator.

:func:`lifted_convergence` is the finite-trial counterpart of the frequency-domain criteria of
:mod:`~mimoilc.analysis.criteria`; its result :class:`LiftedConvergence` holds each verdict as
true, false or absent (not certified).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from mimoilc._validate import integer, require_memory
from mimoilc.analysis.lifted import lifted_operator
from mimoilc.analysis.radius import (
    arnoldi_radius,
    block_triangular_radius,
    dense_map,
    dense_radius_facts,
    stein_certificate,
    structure_radius,
)
from mimoilc.analysis.trialmap import TrialMap, _operator_verdict
from mimoilc.core.filters import PreviewFilter, ZeroPhaseFilter
from mimoilc.core.threads import one_blas_thread
from mimoilc.errors import OptionError, ResourceError

__all__ = ["LiftedConvergence", "lifted_convergence", "finite_trial_bytes", "require_trial_memory"]

#: Largest ``N q`` of a dense finite-trial check (:func:`lifted_convergence`): beyond it the
#: ``O((N q)^3)`` eigenvalue problem takes more than a few minutes.
MAX_DENSE_LIFTED_ORDER = 4000


@dataclass(frozen=True, eq=False)
class LiftedConvergence:
    """Convergence facts for trials of ``N`` samples, each true or absent.

    Attributes
    ----------
    n_samples : int
    norm : float
        ``||Q_N (I - L_N SP_N)||_2``: the dense SVD's, exact to rounding (``method ==
        "dense"``: a singular value is perfectly conditioned), or the Lanczos estimate, which is a
        certified lower bound (``method == "operator"``). Below 1 means monotonic
        convergence of ``||f_j||_2`` (and of the error's distance to its limit) for this ``N``.
    spectral_radius : float or None
        Exact by structure, the largest modulus of the dense eigenvalues (accurate to
        ``radius_error``, which can be large for a non-normal map) or the Arnoldi estimate
        (``radius_check`` says which; ``None`` if ARPACK did not converge or only a bound is
        known). The true radius ``< 1`` iff the trial-to-trial iteration converges at all.
    method : {"dense", "operator"}
        Dense lifted matrices, or the ``O(N)`` operator (:mod:`mimoilc.analysis.trialmap`).
    norm_bound : float or None
        Upper bound on the norm: the norm itself (dense), a deterministic bound (symbol peak
        plus the exact finite-rank edge correction) or a probabilistic Lanczos bound.
    bound : {"exact", "deterministic", "probabilistic", "none"}
    failure_probability : float
        Probability that the probabilistic bound is wrong (0 otherwise).
    radius_check : {"dense", "structure", "bound", "estimate"}
        What the spectral radius rests on: dense eigenvalues with their accuracy
        ``radius_error`` (:func:`~mimoilc.analysis.radius.dense_radius_facts`: they decide
        only when no eigenvalue is within ``radius_error`` of the unit circle), the structure
        of the map (:func:`~mimoilc.analysis.radius.structure_radius`, exact), a proved bound
        ``radius_below`` (the norm bound or a Stein certificate,
        :func:`~mimoilc.analysis.radius.stein_certificate`; the value itself is then the
        Arnoldi estimate) or the estimate alone (no verdict). Default: ``"dense"`` for dense,
        ``"estimate"`` for the operator. (Results saved before this version say ``"exact"``
        for dense eigenvalues.)
    radius_below : float or None
        Proved: spectral radius ``< radius_below``.
    radius_at_least : float or None
        Proved: spectral radius ``>= radius_at_least``.
    radius_note : str
        How the structure, the certificate or the dense eigenvalues gave the facts.
    radius_error : float or None
        Accuracy of a dense ``spectral_radius`` (``inf``: unknown), else ``None`` (a dense
        result built without it is taken at its value, as results saved before it were; with
        ``radius_check "bound"`` the value is then an Arnoldi estimate, see
        :func:`lifted_convergence`).

    Examples
    --------
    >>> from mimoilc.analysis.finite_trial import LiftedConvergence
    >>> lc = LiftedConvergence(100, norm=0.5, spectral_radius=0.4)
    >>> lc.monotonic, lc.converges
    (True, True)

    An operator estimate without an upper bound certifies nothing:

    >>> LiftedConvergence(100, 0.9, None, "operator", None, "none").converges is None
    True
    """

    n_samples: int
    norm: float
    spectral_radius: float | None
    method: str = "dense"
    norm_bound: float | None = None
    bound: str = "exact"
    failure_probability: float = 0.0
    radius_check: str | None = None
    radius_below: float | None = None
    radius_at_least: float | None = None
    radius_note: str = ""
    radius_error: float | None = None

    def __post_init__(self):
        if self.radius_check is None:
            object.__setattr__(self, "radius_check",
                               "dense" if self.method == "dense" else "estimate")
        if self.method == "dense" and self.norm_bound is None:
            object.__setattr__(self, "norm_bound", self.norm)

    @property
    def monotonic(self) -> bool | None:
        """True if the norm is shown below 1, False if shown at or above 1, else ``None``."""
        if self.norm_bound is not None and self.norm_bound < 1.0:
            return True
        return False if self.norm >= 1.0 else None

    @property
    def converges(self) -> bool | None:
        """True if the spectral radius is shown below 1 (structure, the norm bound, a Stein
        certificate or dense eigenvalues far enough from the unit circle for their accuracy),
        False if shown at or above 1, else ``None`` (not certified: an Arnoldi estimate, or
        dense eigenvalues within their accuracy of the circle, decide nothing)."""
        if self.spectral_radius is not None and (
                self.radius_check in ("exact", "structure")
                or (self.radius_check == "dense" and self.radius_error is None)):
            return self.spectral_radius < 1.0  # exact, or a value given without its accuracy
        if self.radius_at_least is not None and self.radius_at_least >= 1.0:
            return False
        if self.norm_bound is not None and self.norm_bound < 1.0:
            return True
        if self.radius_below is not None and self.radius_below <= 1.0:
            return True
        return None

    def describe(self) -> str:
        """One line: norm (and bound), spectral radius, verdict."""
        head = f"N = {self.n_samples}: ||Q_N (I - L_N SP_N)||_2 "
        if self.method == "dense":
            head += f"= {self.norm:.7g}, spectral radius {self._radius_text()}"
        else:
            bound = ("no upper bound" if self.norm_bound is None else
                     f"<= {self.norm_bound:.7g} ({self.bound}"
                     + (f", failure probability {self.failure_probability:.0e})"
                        if self.bound == "probabilistic" else ")"))
            head += f">= {self.norm:.7g}, {bound}; spectral radius {self._radius_text()}"
        # "diverges" only where a radius above 1 was found; an eigenvalue 1 (a preview with
        # Q = I: the last samples never learn) keeps the error bounded but never converges
        diverges = self.spectral_radius is not None and self.spectral_radius > 1.0
        verdict = {True: "converges", False: "diverges" if diverges else "does not converge",
                   None: "convergence not certified"}[self.converges]
        if self.monotonic and self.converges:
            verdict += ", monotonically"
        elif self.monotonic is False and self.converges:
            verdict += ", not monotonically"
        return f"{head} -> {verdict}"

    def _radius_text(self) -> str:
        r = self.spectral_radius
        dense_value = self.method == "dense" and not (self.radius_check == "bound"
                                                      and self.radius_error is None)
        est = ("not computed" if r is None else f"about {r:.7g} (dense eigenvalues)"
               if dense_value else f"about {r:.7g} (Arnoldi estimate)")
        if self.radius_check in ("dense", "exact"):  # "exact": built before the accuracy
            why = self.radius_note or "dense eigenvalues"
            return f"{r:.7g} ({why}" + (": 1 lies within that accuracy, undecided)"
                                        if self.converges is None else ")")
        if self.radius_check == "structure":
            if r is None:
                return f">= {self.radius_at_least:.7g} (by structure: {self.radius_note})"
            return f"{r:.7g} (exact by structure: {self.radius_note})"
        if self.radius_check == "bound" and self.radius_below is not None:
            why = self.radius_note or "proved"
            return f"< {self.radius_below:.7g} ({why}), {est}"
        return est + ("" if r is None else ", not a certificate")


#: ``N q`` up to which ``method="auto"`` uses the dense lifted matrices (seconds).
AUTO_DENSE_ORDER = 1000
#: ``N q`` from which ``method="auto"`` on the dense map takes a norm below 1 as the radius
#: bound, with an Arnoldi value, instead of computing its Schur form (below it the
#: eigenvalues cost a few milliseconds and are reported with their accuracy).
NORM_FIRST_ORDER = 200


def lifted_convergence(sp, L: PreviewFilter, Q: ZeroPhaseFilter | None,
                       n_samples: int, method: str = "auto") -> LiftedConvergence:
    """Finite-``N`` check of E2: norm and spectral radius of ``Q_N (I - L_N SP_N)``.

    Theory pages: Finite trials.

    ``method="dense"`` forms the lifted matrices (the map exact to rounding; its eigenvalues
    decide only with their accuracy, :func:`~mimoilc.analysis.radius.dense_radius_facts`, so
    a radius within that accuracy of 1 is no verdict unless a Stein certificate then proves
    ``rho < 1``, :func:`~mimoilc.analysis.radius.stein_certificate`, ``radius_check
    "bound"``; a strongly non-normal map, e.g. a filter with a large high-frequency gain,
    has eigenvalues whose accuracy decides nothing): ``O((N q)^3)`` time and
    ``O((N q)^2)`` memory, refused (:class:`ResourceError`, with the estimate) above
    :data:`MAX_DENSE_LIFTED_ORDER` or the memory limit. ``method="operator"`` never forms them
    (:func:`mimoilc.analysis.trialmap.operator_verdict`, ``O(N)`` memory): Lanczos estimates plus
    an upper bound on the norm; the spectral radius is then decided only by a proof
    (:func:`settle_radius`: the norm bound, the structure of a ``Q = I`` map, a Stein
    certificate), else it stays an Arnoldi estimate and ``converges`` is ``None``
    (``radius_check`` says which). ``"auto"`` (default) is dense for ``N q <=``
    :data:`AUTO_DENSE_ORDER` (where, from ``N q >=`` :data:`NORM_FIRST_ORDER`, the Schur
    form is skipped when it cannot add a verdict: with a ``Q``, a dense norm below 1 proves
    ``rho <= ||M|| < 1`` and the value is an Arnoldi estimate, ``radius_check "bound"``; with
    ``Q = I`` the structure decides, ``rho >= 1`` without a value when only the preview's
    eigenvalue 1 is known, unless the map is block triangular), else the operator, falling
    back to dense eigenvalues (and the dense norm if the operator did not decide it) when no
    proof is found and the dense problem is allowed. With ``Q = I`` the structure decides first (an eigenvalue exactly 1 with a
    preview: the last samples never learn).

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
    n_samples = integer(n_samples, "trial length", minimum=1)
    if method not in ("auto", "dense", "operator"):
        raise OptionError(f"method must be 'auto', 'dense' or 'operator', got {method!r}")
    q = L.shape[0]  # a PreviewFilter (validated by the callers and lifted_operator)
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
        require_trial_memory(sp, L, Q, n_samples)
        with one_blas_thread():  # thin products: one thread
            tm = TrialMap(sp, L, Q, n_samples)
            lc = LiftedConvergence(int(n_samples), method="operator",
                                   **_operator_verdict(tm, 1e-10))
            lc = settle_radius(lc, tm, dense=method == "auto" and dense_ok)
        if lc is not None:
            return lc
    require_memory(need, what)
    if n > MAX_DENSE_LIFTED_ORDER:
        raise ResourceError(
            f"the finite-trial check of N = {n_samples} samples is a dense {n} x {n} eigenvalue "
            f"problem (O(n^3), about {2.5e1 * n ** 3 / 1e10 / 60:.3g} min at 10 GFLOP/s); the "
            f"limit is n = N q <= {MAX_DENSE_LIFTED_ORDER}: use a shorter --trial-length"
        )
    M = lifted_operator(sp, L, Q, n_samples)
    with one_blas_thread():  # the SVD of a 1000-row map: 6x the CPU on two threads under load
        norm = float(np.linalg.norm(M, 2))
    lc = LiftedConvergence(int(n_samples), norm, None, "dense", norm, "exact", 0.0)
    tm_identity = TrialMap(sp, L, None, n_samples) if Q is None else None
    if method == "auto" and Q is None and n >= NORM_FIRST_ORDER:
        # Q = I: the structure gives the radius exactly, or with a preview proves rho >= 1
        # (the last samples never learn); the Schur form would add nothing but a value whose
        # accuracy decides nothing (0.15 s at n = 400). An exactly block-triangular map gets
        # its diagonal blocks' eigenvalues, as before.
        st = structure_radius(tm_identity)
        if st is not None and block_triangular_radius(M, q) is None:
            return replace(lc, spectral_radius=st["spectral_radius"], radius_check="structure",
                           radius_at_least=st["at_least"], radius_note=st["note"],
                           radius_error=None if st["spectral_radius"] is None else 0.0)
    if method == "auto" and Q is not None and n >= NORM_FIRST_ORDER:
        # rho <= ||M||: a norm below 1 (with the SVD's rounding) already proves convergence,
        # monotonic; the Schur form would only give the value (0.15 s at n = 400)
        below = float(np.nextafter(norm * (1.0 + 4.0 * n * np.finfo(float).eps), np.inf))
        if below < 1.0:
            with one_blas_thread():
                r = arnoldi_radius(M)
            return replace(lc, spectral_radius=r, radius_check="bound", radius_below=below,
                           radius_note="at most the norm (dense SVD)")
    lc = replace(lc, **_dense_facts(M, q, tm_identity))
    if lc.converges is None:  # the dense accuracy decides nothing: try a proof
        lc = _stein_after_dense(lc, TrialMap(sp, L, Q, n_samples))
    return lc


def _stein_after_dense(lc: LiftedConvergence, tm: TrialMap) -> LiftedConvergence:
    """Dense facts that decide nothing, with ``rho < 1`` proved by a Stein certificate if one
    is found (:func:`~mimoilc.analysis.radius.stein_certificate`, the weighted map included,
    as the operator route and the Q search do); else the facts with what was tried."""
    cert = stein_certificate(tm, 1.0)
    if cert is None:
        # b^2 P - M^T P M > 0 gives ||M|| <= b sqrt(cond P); the check's rounding, about
        # eps ||M||^2 cond(P) against P's smallest eigenvalue, is then >= eps ||M||^4
        why = ""
        if np.finfo(float).eps * lc.norm ** 4 >= 1.0:
            why = (f" (any certificate needs a P of condition >= ||M||^2 = {lc.norm ** 2:.2g}, "
                   "so the check's rounding, about eps ||M||^4, exceeds its margin)")
        return replace(lc, radius_note=lc.radius_note + "; no Stein certificate of rho < 1 "
                       "was found" + why)
    on = "" if cert.radius == 1.0 else f" on |z| = {cert.radius:.6g}"
    return replace(lc, radius_check="bound", radius_below=1.0,
                   radius_note=f"Stein certificate, window {cert.window} samples{on}, margin "
                               f"{cert.margin:.2g}; the value is the largest dense "
                               "eigenvalue, whose accuracy decides nothing")


def _dense_facts(M, q: int, tm_identity=None) -> dict:
    """The radius fields of a dense map (structure of a ``Q = I`` map first, if given)."""
    f = dense_radius_facts(M, q)
    st = None if tm_identity is None or f["check"] == "structure" else \
        structure_radius(tm_identity)
    if st is not None and st["spectral_radius"] is not None:
        return dict(spectral_radius=st["spectral_radius"], radius_check="structure",
                    radius_at_least=st["at_least"], radius_note=st["note"], radius_error=0.0)
    if f["check"] == "structure":
        return dict(spectral_radius=f["spectral_radius"], radius_check="structure",
                    radius_at_least=f["at_least"], radius_note=f["note"], radius_error=0.0)
    at_least = f["at_least"] if st is None else max(st["at_least"], f["at_least"] or 0.0)
    note = f["note"] if st is None else f"{st['note']}; {f['note']}"
    return dict(spectral_radius=f["spectral_radius"], radius_check="dense",
                radius_below=f["below"], radius_at_least=at_least, radius_note=note,
                radius_error=f["error"])


def settle_radius(lc: LiftedConvergence, tm: TrialMap, dense: bool) -> LiftedConvergence | None:
    """The operator's facts with the spectral radius decided where a proof is available.

    In order: the norm bound below 1; the structure of a map with ``Q = I``
    (:func:`~mimoilc.analysis.radius.structure_radius`); a Stein certificate of
    ``rho < 1`` (:func:`~mimoilc.analysis.radius.stein_certificate`); with ``dense``, the
    dense eigenvalues with their accuracy (the norm facts stay the operator's when they decide
    monotonicity, else
    ``None`` is returned: the caller computes the dense map, norm included). Otherwise the
    radius stays an estimate and ``converges`` is ``None``.

    Parameters
    ----------
    lc : LiftedConvergence
        Operator facts (:func:`~mimoilc.analysis.trialmap.operator_verdict`).
    tm : TrialMap
        The same map.
    dense : bool
        Whether the dense eigenvalue problem is allowed.

    Returns
    -------
    LiftedConvergence or None

    Examples
    --------
    With ``Q = I`` and a preview, the last samples never learn: 1 is an eigenvalue.

    >>> from mimoilc import PreviewFilter, StateSpaceModel
    >>> from mimoilc.analysis.trialmap import TrialMap
    >>> sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0)
    >>> tm = TrialMap(sp, PreviewFilter(StateSpaceModel.gain(1.0, 1.0), 1), None, 40)
    >>> lc = settle_radius(LiftedConvergence(40, 1.0, 0.9, "operator", None, "none"), tm, False)
    >>> lc.converges, lc.radius_check, lc.radius_at_least
    (False, 'structure', 1.0)
    """
    if lc.norm_bound is not None and lc.norm_bound < 1.0:
        return replace(lc, radius_check="bound", radius_below=lc.norm_bound,
                       radius_note="at most the norm bound")
    st = structure_radius(tm)
    if st is not None:
        return replace(lc, spectral_radius=st["spectral_radius"], radius_check="structure",
                       radius_at_least=st["at_least"], radius_note=st["note"])
    cert = stein_certificate(tm, 1.0)
    if cert is not None:
        return replace(lc, radius_check="bound", radius_below=1.0,
                       radius_note=f"Stein certificate, window {cert.window} samples, margin "
                                   f"{cert.margin:.2g}")
    if not dense:
        return lc
    if lc.monotonic is None:  # the norm is undecided too: the full dense check
        return None
    return replace(lc, **_dense_facts(dense_map(tm), tm.q))


def finite_trial_bytes(target, L, Q, trial_length: int) -> float:
    """Memory [bytes] of the O(N) finite-trial check, estimated before it starts.

    The trial-map operator keeps a few hundred vectors of ``N q`` samples (its Lanczos basis
    and ARPACK work space, about 130 per channel measured) and complex state sequences of
    ``SP``, ``Lbar`` and ``Q`` (``N n`` per input channel); the estimate is their sum.

    Parameters
    ----------
    target : StateSpaceModel
        ``SP`` (p x q).
    L : PreviewFilter
        The learning filter (q x p).
    Q : ZeroPhaseFilter or None
        The robustness filter.
    trial_length : int
        ``N`` [samples].

    Examples
    --------
    >>> from mimoilc import PreviewFilter, StateSpaceModel
    >>> sp = StateSpaceModel([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1e-3)
    >>> L = PreviewFilter(StateSpaceModel.gain(1.0, 1e-3), 1)
    >>> finite_trial_bytes(sp, L, None, 1000) == 8.0 * 1000 * (130 + 4 * 1)
    True
    """
    p, q = target.shape
    order = 0 if Q is None else np.max(np.atleast_1d(getattr(Q, "order", 0) or 0))
    n_q = 2 * int(order) * q
    n_x = target.n_states + L.lbar.n_states + n_q
    return 8.0 * trial_length * (130.0 * q + 4.0 * n_x * max(p, q))


def require_trial_memory(target, L, Q, trial_length: int) -> None:
    """Refuse a finite-trial check that would not fit in memory, before it starts.

    :class:`~mimoilc.errors.ResourceError` with the estimate of :func:`finite_trial_bytes`.

    Parameters
    ----------
    target, L, Q, trial_length
        As :func:`finite_trial_bytes`.

    Examples
    --------
    >>> from mimoilc import PreviewFilter, StateSpaceModel
    >>> sp = StateSpaceModel([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1e-3)
    >>> L = PreviewFilter(StateSpaceModel.gain(1.0, 1e-3), 1)
    >>> require_trial_memory(sp, L, None, 1000)  # 4 MB: accepted
    """
    require_memory(
        finite_trial_bytes(target, L, Q, trial_length),
        f"the finite-trial check of N = {trial_length} samples (the trial map applied by "
        "recursions, its Lanczos basis and state sequences)")
