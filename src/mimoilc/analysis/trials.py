"""The ILC loop over trials (E1, E2): problem, simulation and its typed history.

Each trial starts from zero state and is simulated exactly on the finite signal
(:meth:`mimoilc.systems.StateSpaceModel.simulate`); the update between trials applies the
non-causal ``L`` and zero-phase ``Q`` to the stored signals (:mod:`mimoilc.filters`)::

    (E1)  e_j = S r - SP f_j
    (E2)  f_{j+1} = Q (f_j + L e_j),   f_0 = 0
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mimoilc.core.closedloop import ClosedLoop
from mimoilc.core.filters import PreviewFilter, ZeroPhaseFilter
from mimoilc.core.systems import StateSpaceModel, as_model, check_same_ts, check_signal
from mimoilc.errors import ShapeError, UnstableSystemError

__all__ = ["IlcProblem", "TrialHistory", "run_trials", "error_norm", "ilc_update"]


def ilc_update(f: np.ndarray, e: np.ndarray, L: PreviewFilter,
               Q: ZeroPhaseFilter | None = None) -> np.ndarray:
    """E2, one update: ``f_{j+1} = Q (f_j + L e_j)`` on stored trial signals.

    The one implementation of the update, used by :func:`run_trials` and by the LTI learning
    law (:class:`mimoilc.learning.LtiLaw`). ``Q = None`` means ``Q = I``.

    Parameters
    ----------
    f : ndarray, shape (N, q)
    e : ndarray, shape (N, p)
    L : PreviewFilter, q x p
    Q : ZeroPhaseFilter (or a diagonal one), q x q, optional

    Returns
    -------
    ndarray, shape (N, q)

    Examples
    --------
    ``L = 2 z`` (one sample of preview): ``f_1[k] = 2 e_0[k + 1]``, zero-padded at the end:

    >>> import numpy as np
    >>> from mimoilc import PreviewFilter, StateSpaceModel
    >>> L = PreviewFilter(StateSpaceModel.gain(2.0, 1e-3), 1)
    >>> ilc_update(np.zeros((3, 1)), np.array([[1.0], [2.0], [3.0]]), L)[:, 0].tolist()
    [4.0, 6.0, 0.0]
    """
    upd = f + L.apply(e)
    return Q.apply(upd) if Q is not None else upd


def error_norm(e: np.ndarray) -> float:
    """The source's trial norm ``||e||_2 := sigma_max(E)`` of the ``N x p`` error matrix ``E``.

    Parameters
    ----------
    e : ndarray, shape (N, p)
        One trial's error.

    Returns
    -------
    float

    Examples
    --------
    >>> import numpy as np
    >>> error_norm(np.array([[3.0, 0.0], [0.0, 4.0]]))
    4.0
    """
    return float(np.linalg.norm(e, 2))


@dataclass(frozen=True, eq=False)
class IlcProblem:
    """What is repeated: a reference and the *true* closed loop it runs on.

    Parameters
    ----------
    sp : StateSpaceModel
        True process sensitivity ``SP`` (p x q), stable.
    reference : ndarray, shape (N, p)
        Reference ``r`` of one trial.
    s : StateSpaceModel, optional
        True sensitivity ``S`` (p x p). ``None`` means ``S = I``: the reference then *is* the
        trial-0 error ``e_0 = S r`` (convenient when only ``SP`` is known).

    Examples
    --------
    E1 with ``S = I``: a unit feedforward against a unit reference leaves ``1 - SP 1``,
    which for ``SP = 0.5 / (z - 0.5)`` is ``2^-k``:

    >>> import numpy as np
    >>> from mimoilc import IlcProblem, StateSpaceModel
    >>> p = IlcProblem(StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3), np.ones((4, 1)))
    >>> p.n_samples, p.error(np.ones((4, 1)))[:, 0].tolist()
    (4, [1.0, 0.5, 0.25, 0.125])

    An unstable ``SP`` is refused:

    >>> from mimoilc.errors import MimoIlcError, UnstableSystemError
    >>> try:
    ...     IlcProblem(StateSpaceModel.from_zpk([], [2.0], 1.0, 1e-3), np.ones((4, 1)))
    ... except UnstableSystemError as exc:
    ...     print(isinstance(exc, MimoIlcError))
    True
    """

    sp: StateSpaceModel
    reference: np.ndarray
    s: StateSpaceModel | None = None

    def __post_init__(self) -> None:
        sp = as_model(self.sp)
        object.__setattr__(self, "sp", sp)
        if not sp.is_stable():
            raise UnstableSystemError(
                f"process sensitivity is unstable (spectral radius {sp.spectral_radius():.6g}); "
                "the feedback loop does not stabilise the plant"
            )
        r = check_signal(self.reference, sp.n_outputs, "reference")
        r = r.copy()
        r.setflags(write=False)
        object.__setattr__(self, "reference", r)
        if self.s is not None:
            s = as_model(self.s)
            check_same_ts(s.Ts, sp.Ts)
            if s.shape != (sp.n_outputs, sp.n_outputs):
                raise ShapeError(f"S must be {sp.n_outputs} x {sp.n_outputs}, got {s.shape}")
            object.__setattr__(self, "s", s)

    @staticmethod
    def from_loop(loop: ClosedLoop, reference: np.ndarray) -> IlcProblem:
        """Problem on the true loop ``loop`` (uses its ``S`` and ``SP``)."""
        return IlcProblem(loop.SP, reference, loop.S)

    @property
    def Ts(self) -> float:
        return self.sp.Ts

    @property
    def n_samples(self) -> int:
        return self.reference.shape[0]

    def initial_error(self) -> np.ndarray:
        """``S r``: the error of a trial with ``f = 0``, shape (N, p)."""
        if self.s is None:
            return np.array(self.reference)
        return self.s.simulate(self.reference)

    def error(self, f: np.ndarray, initial_error: np.ndarray | None = None) -> np.ndarray:
        """E1: ``e = S r - SP f`` for a feedforward ``f`` (N, q)."""
        e0 = self.initial_error() if initial_error is None else initial_error
        return e0 - self.sp.simulate(f)


@dataclass(frozen=True, eq=False)
class TrialHistory:
    """Result of :func:`run_trials`; trial ``j`` is index ``j`` (trial 0 has ``f = 0``).

    Attributes
    ----------
    errors : ndarray, shape (n_run, N, p)
    feedforwards : ndarray, shape (n_run, N, q)
    error_norm : ndarray, shape (n_run,)
        ``sigma_max`` of each trial's ``N x p`` error matrix (the source's ``||e_j||_2``).
    rms, peak : ndarray, shape (n_run, p)
        Per-channel RMS and peak absolute error.
    diverged_at_trial : int or None
        First trial whose error norm exceeded ``divergence_factor * ||e_0||`` (or became
        non-finite); simulation stopped there and that trial is *not* stored.
    message : str
        One-line account of how the run ended.
    measured_errors : ndarray, shape (n_run, N, p), or None
        With a noise model: the measured errors ``e_j + v_j`` the law learnt from (``errors``
        are then the true ones, ``d_j`` included); ``None`` without one.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc import IlcProblem, PreviewFilter, StateSpaceModel, run_trials
    >>> p = IlcProblem(StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3), np.ones((4, 1)))
    >>> h = run_trials(p, PreviewFilter(StateSpaceModel.gain(0.5, 1e-3)), None, 3)
    >>> h.n_trials, h.errors.shape, h.diverged, h.message
    (4, (4, 4, 1), False, 'completed 3 trials')
    """

    errors: np.ndarray
    feedforwards: np.ndarray
    error_norm: np.ndarray
    rms: np.ndarray
    peak: np.ndarray
    diverged_at_trial: int | None
    message: str
    measured_errors: np.ndarray | None = None

    @property
    def n_trials(self) -> int:
        """Number of stored trials (including trial 0)."""
        return self.errors.shape[0]

    @property
    def diverged(self) -> bool:
        return self.diverged_at_trial is not None

    def first_trial_above(self, factor: float = 1.0) -> int | None:
        """First trial whose ``||e_j||_2`` exceeds ``factor * ||e_0||_2``, or ``None``.

        With ``factor = 1``: the first trial in which learning made the error worse than no
        learning at all; on a finite horizon this is how divergence is seen in practice (a
        non-normal trial map can grow for many trials before it decays).
        """
        above = np.flatnonzero(self.error_norm > factor * self.error_norm[0])
        if above.size:
            return int(above[0])
        return self.diverged_at_trial


def run_trials(problem: IlcProblem, L: PreviewFilter, Q: ZeroPhaseFilter | None = None,
               n_trials: int = 20, *, divergence_factor: float = 1e3,
               store_signals: bool = True, noise=None) -> TrialHistory:
    """Simulate ``n_trials`` ILC updates (E1, E2) on the true loop of ``problem``.

    Parameters
    ----------
    problem : IlcProblem
    L : PreviewFilter
        Learning filter, q x p. ``L`` may also be a learning law (an object with
        ``update(f, e, trial)``, ``n_inputs`` and ``n_outputs``, e.g.
        :class:`mimoilc.learning.NormOptimalLaw`); then ``Q`` must be ``None`` and the update
        is ``f_{j+1} = L.update(f_j, e_j, j)``.
    Q : ZeroPhaseFilter, optional
        Robustness filter, q x q; ``None`` means ``Q = I``.
    n_trials : int
        Number of updates; trials ``0 .. n_trials`` are simulated.
    divergence_factor : float
        Stop when ``||e_j||_2 > divergence_factor * max(||e_0||_2, tiny)`` or on inf/NaN.
    store_signals : bool
        Keep every trial's ``e_j`` and ``f_j`` (memory ``n_trials * N * (p + q)``); if False only
        the last trial's signals are kept (arrays of length 1).
    noise : TrialNoise, optional
        Trial-varying disturbance ``d_j`` and measurement noise ``v_j`` at the error level
        (:class:`mimoilc.analysis.noise.TrialNoise`, theory pages: Measurements, uncertainty and noise): the true error is
        ``e_j = S r - SP f_j + d_j``, the law learns from the measured ``e_j + v_j``. The history's
        ``errors`` are the true errors, ``measured_errors`` the measured ones.

    Returns
    -------
    TrialHistory

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc import IlcProblem, StateSpaceModel, design_zpetc, run_trials
    >>> sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3)
    >>> r = np.sin(np.linspace(0.0, 2 * np.pi, 200))[:, None]
    >>> h = run_trials(IlcProblem(sp, r), design_zpetc(sp).filter, None, 5)
    >>> len(h.error_norm), bool(h.error_norm[-1] < 1e-2 * h.error_norm[0])  # trials 0..5
    (6, True)
    """
    sp = problem.sp
    p, q = sp.shape
    is_law = not isinstance(L, PreviewFilter) and hasattr(L, "update")
    if is_law:
        if Q is not None:
            raise ShapeError("a learning law carries its own robustness filter: give Q=None")
        check_same_ts(sp.Ts, L.Ts)
        if (L.n_inputs, L.n_outputs) != (q, p):
            raise ShapeError(f"learning law must map {p} error to {q} feedforward channels, got "
                             f"{L.n_outputs} to {L.n_inputs}")
    else:
        check_same_ts(sp.Ts, L.Ts, None if Q is None else Q.Ts)
    if not is_law and L.shape != (q, p):
        raise ShapeError(f"learning filter must be {q} x {p}, got {L.shape}")
    if Q is not None and Q.n_channels != q:
        raise ShapeError(f"robustness filter must be {q} x {q}, got {Q.shape}")
    if int(n_trials) != n_trials or n_trials < 0:
        raise ShapeError("n_trials must be an integer >= 0")
    N = problem.n_samples
    e0 = problem.initial_error()
    f = np.zeros((N, q))
    errs, ffs, norms, rms, peak, meas = [], [], [], [], [], []
    limit = divergence_factor * max(error_norm(e0), np.finfo(float).tiny)
    diverged = None
    message = f"completed {n_trials} trials"
    for j in range(int(n_trials) + 1):
        e = e0 - sp.simulate(f) if j else e0
        em = e
        if noise is not None:
            v, d = noise.trial(j, N, p)
            e = e + d
            em = e + v
            if j == 0:  # the divergence limit refers to trial 0 as it was (noise included)
                limit = divergence_factor * max(error_norm(e), np.finfo(float).tiny)
        nrm = error_norm(e) if np.all(np.isfinite(e)) else np.inf
        if not np.isfinite(nrm) or nrm > limit:
            diverged = j
            message = (f"diverged at trial {j}: ||e||_2 exceeded {divergence_factor:g} x "
                       f"||e_0||_2; stopped")
            break
        if store_signals or not errs:
            errs.append(e)
            ffs.append(f)
            meas.append(em)
        else:  # keep only the latest stored trial (also when the run diverges later)
            errs[-1], ffs[-1], meas[-1] = e, f, em
        norms.append(nrm)
        rms.append(np.sqrt(np.mean(e ** 2, axis=0)))
        peak.append(np.max(np.abs(e), axis=0))
        if j == n_trials:
            break
        f = L.update(f, em, j) if is_law else ilc_update(f, em, L, Q)
        if not np.all(np.isfinite(f)):
            diverged = j + 1
            message = f"diverged at trial {j + 1}: feedforward became non-finite; stopped"
            break
    if not errs:  # diverged at the very first stored trial
        errs.append(e0)
        ffs.append(np.zeros((N, q)))
        meas.append(e0)
    return TrialHistory(np.array(errs), np.array(ffs), np.array(norms),
                        np.array(rms).reshape(-1, p), np.array(peak).reshape(-1, p),
                        diverged, message,
                        np.array(meas) if noise is not None else None)
