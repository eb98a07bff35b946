"""Fixed points of the ILC loop (E4, E5): in the frequency domain and, exactly, for a finite trial.

:func:`fixed_points` gives the maps ``r -> f_inf`` and ``r -> e_inf`` per frequency (long-trial
limit, on a model or an FRF); :func:`lifted_fixed_point` the exact limit of one trial of ``N``
samples from the lifted (block Toeplitz) operators of :mod:`mimoilc.analysis.lifted`. Both are
meaningful when the iteration converges (E3, or the finite-trial spectral radius below 1:
:func:`mimoilc.analysis.finite_trial.lifted_convergence`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mimoilc.analysis.lifted import lifted_model, lifted_preview, lifted_zero_phase
from mimoilc.analysis.loopdata import _filter_data, frequency_data
from mimoilc.core.filters import PreviewFilter, ZeroPhaseFilter
from mimoilc.core.integrators import deflate
from mimoilc.core.linalg import sigma_max

__all__ = ["FixedPoint", "fixed_points", "lifted_fixed_point"]


@dataclass(frozen=True, eq=False)
class FixedPoint:
    """Fixed points of the ILC loop in the frequency domain (E4, E5).

    Attributes
    ----------
    w : ndarray, shape (n_freq,)
    f_map : ndarray, shape (n_freq, q, p)
        ``(I - Q (I - L SP))^-1 Q L S``: ``f_inf = f_map r`` (E4).
    e_map : ndarray, shape (n_freq, p, p)
        ``(I - SP (I - Q (I - L SP))^-1 Q L) S``: ``e_inf = e_map r`` (E5).
    Ts : float

    Examples
    --------
    With ``Q = I`` the asymptotic error is zero at every frequency (E5):

    >>> import numpy as np
    >>> from mimoilc import PreviewFilter, StateSpaceModel
    >>> from mimoilc.analysis.fixedpoint import fixed_points
    >>> sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3)
    >>> L = PreviewFilter(StateSpaceModel.gain(1.0, 1e-3))
    >>> fp = fixed_points(sp, L, None, w=np.array([0.1, 1.0]))
    >>> fp.e_map.shape, bool(np.all(fp.error_gain() < 1e-12))
    ((2, 1, 1), True)
    """

    w: np.ndarray
    f_map: np.ndarray
    e_map: np.ndarray
    Ts: float

    def error_gain(self) -> np.ndarray:
        """``sigma_max(e_map)`` per frequency: the worst-case asymptotic error per unit reference."""
        return sigma_max(self.e_map)


def fixed_points(sp, L, Q=None, s=None, w=None) -> FixedPoint:
    """E4 and E5 on a grid, for a design that satisfies E3.

    Parameters
    ----------
    sp : model or FRF, p x q
        Process sensitivity (design model, true plant or measurement).
    L : PreviewFilter or model or FRF, q x p
        The learning filter.
    Q : ZeroPhaseFilter or model or FRF, q x q, optional
        The robustness filter; ``None`` means ``Q = I``.
    s : model or FRF, p x p, optional
        Sensitivity; ``None`` means ``S = I`` (maps ``S r`` instead of ``r``).
    w : ndarray, optional
        Grid [rad/sample] (one frequency is enough); an FRF's own grid by default, else
        :func:`~mimoilc.core.linalg.default_grid`.

    Returns
    -------
    FixedPoint

    Examples
    --------
    With the exact inverse and ``Q = I`` the error vanishes at every frequency and the
    feedforward tends to ``SP^-1 r``:

    >>> import numpy as np
    >>> from mimoilc import StateSpaceModel, design_zpetc, fixed_points
    >>> sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3)
    >>> fp = fixed_points(sp, design_zpetc(sp).filter)
    >>> bool(fp.error_gain().max() < 1e-12)
    True
    >>> bool(np.allclose(fp.f_map[:, 0, 0] * sp.freqresp(fp.w)[:, 0, 0], 1.0))
    True
    """
    w, G, Ld, Qd, Ts, kind = frequency_data(sp, L, Q, w, min_points=1)
    p, q = G.shape[1:]
    Sd = _filter_data(s, w, Ts, p, "S")
    M = np.eye(q) - Qd @ (np.eye(q) - Ld @ G)
    factor = getattr(L, "integrators", None)
    if factor is not None:  # factored: G = D^-1 SP, Ld = L D; L S = Ld (D^-1 S)
        dw = factor.response(w)[:, :, None]
        st = None if s is None or kind == "frf" else deflate(s, factor)
        with np.errstate(divide="ignore", invalid="ignore"):
            St = st.freqresp(w) if st is not None else Sd / dw
            F = np.linalg.solve(M, Qd @ Ld @ St)
            Einf = Sd - (dw * G) @ F
        return FixedPoint(w, F, Einf, Ts)
    F = np.linalg.solve(M, Qd @ Ld @ Sd)
    Einf = (np.eye(p) - G @ np.linalg.solve(M, Qd @ Ld)) @ Sd
    return FixedPoint(w, F, Einf, Ts)


def lifted_fixed_point(problem, L: PreviewFilter, Q: ZeroPhaseFilter | None):
    """Exact fixed point of E2 for the problem's finite trial (lifted E4, E5).

    ``f_inf = (I - Q_N (I - L_N SP_N))^-1 Q_N L_N S r`` and ``e_inf = S r - SP_N f_inf`` with the
    lifted (block Toeplitz) operators of :mod:`mimoilc.analysis.lifted`; meaningful when the
    lifted map's spectral radius is below 1
    (:func:`~mimoilc.analysis.finite_trial.lifted_convergence`). Cost ``O((N q)^3)``: a test
    reference and a check for short trials.

    Parameters
    ----------
    problem : IlcProblem
        Plant ``SP``, reference and sensitivity of the trial (``N`` samples).
    L : PreviewFilter, q x p
        The learning filter.
    Q : ZeroPhaseFilter, q x q, or None
        ``None`` means ``Q = I``.

    Returns
    -------
    (f_inf, e_inf) : ndarrays shaped (N, q) and (N, p)
        Limit feedforward and error of the trial.

    Examples
    --------
    The trials tend to it:

    >>> import numpy as np
    >>> from mimoilc import IlcProblem, StateSpaceModel, ZeroPhaseFilter, design_zpetc, run_trials
    >>> from mimoilc.analysis import lifted_fixed_point
    >>> sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3)
    >>> prob = IlcProblem(sp, np.sin(np.linspace(0, np.pi, 50))[:, None])
    >>> L, Q = design_zpetc(sp).filter, ZeroPhaseFilter.butterworth(2, 0.5, 1, 1e-3)
    >>> f_inf, e_inf = lifted_fixed_point(prob, L, Q)
    >>> h = run_trials(prob, L, Q, 200)
    >>> bool(np.allclose(h.feedforwards[-1], f_inf)), bool(np.allclose(h.errors[-1], e_inf))
    (True, True)
    """
    sp = problem.sp
    N = problem.n_samples
    p, q = sp.shape
    e0 = problem.initial_error()
    SPn = lifted_model(sp, N)
    Ln = lifted_preview(L, N)
    Qn = np.eye(N * q) if Q is None else lifted_zero_phase(Q, N)
    M = np.eye(N * q) - Qn @ (np.eye(N * q) - Ln @ SPn)
    f = np.linalg.solve(M, Qn @ (Ln @ e0.ravel()))
    e = e0.ravel() - SPn @ f
    return f.reshape(N, q), e.reshape(N, p)
