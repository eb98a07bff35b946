"""Design method ``norm-optimal``: weights with defaults in the plant's units, and the predicted
per-trial contraction of the law on the design model.

Default weights (per channel, so channels in different units are treated alike):

* ``We = 1`` per error channel: the cost is the squared error in the error's own units.
* ``Wd_j = change_ratio * ||We^{1/2} SP[:, j]||_inf^2`` per input channel ``j`` (default ratio
  0.1). The squared L-infinity norm of column ``j`` bounds the largest eigenvalue of
  ``G_j' We G_j`` for every trial length without forming ``G``, so at the frequencies where
  input ``j`` has its largest gain the error shrinks per trial by about
  ``ratio / (1 + ratio)`` (0.09), and by ``ratio / (ratio + g^2)`` where the gain is a fraction
  ``g`` of that peak: a larger ratio learns more slowly and is more robust to model error.
* ``Wf = 0``: no penalty on the feedforward itself (zero asymptotic error on the design model).

Predicted contraction: on the design model, ``f_{j+1} - f_inf = M^-1 Wd (f_j - f_inf)`` with
``M = G' We G + Wd + Wf`` (see :mod:`mimoilc.learning.norm_optimal`); per frequency (long trials,
away from the edges) that map is ``(SP^H We SP + Wd + Wf)^-1 Wd``, and its ``Wd``-weighted norm
``c(w) = sigma_max(Wd^{1/2} (SP^H We SP + Wd + Wf)^-1 Wd^{1/2}) < 1`` is the per-trial
contraction at ``w``. The design reports ``sup_w c`` (slowest) and ``inf_w c`` (fastest) with
their frequencies, and for short trials the exact lifted factor.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mimoilc import _validate
from mimoilc.analysis.lifted import lifted_model
from mimoilc.analysis.norms import linf_norm
from mimoilc.core.linalg import enriched_grid
from mimoilc.core.result import DesignResult
from mimoilc.core.systems import StateSpaceModel, as_model
from mimoilc.errors import OptionError
from mimoilc.learning.norm_optimal import NormOptimalLaw, channel_weights

__all__ = ["NormOptimalDesign", "design_norm_optimal", "change_weight_basis",
           "frequency_contraction", "DEFAULT_CHANGE_RATIO"]

#: Default ``Wd_j / ||We^{1/2} SP[:, j]||_inf^2``.
DEFAULT_CHANGE_RATIO = 0.1

#: Largest ``N q`` for which the exact lifted contraction is computed.
_LIFTED_CONTRACTION_MAX = 1200


def change_weight_basis(sp: StateSpaceModel, weight_error: np.ndarray) -> np.ndarray:
    """``||We^{1/2} SP[:, j]||_inf^2`` per input channel ``j``: bounds of ``lambda_max(G_j' We G_j)``.

    Parameters
    ----------
    sp : StateSpaceModel, p x q
    weight_error : ndarray, shape (p,)

    Returns
    -------
    ndarray, shape (q,)

    Examples
    --------
    A static gain 2 with ``We = 1``: ``||SP||_inf^2 = 4``.

    >>> import numpy as np
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> sp = StateSpaceModel([[0.0]], [[0.0]], [[0.0]], [[2.0]], 0.001)
    >>> change_weight_basis(sp, np.array([1.0]))
    array([4.])
    """
    sw = np.sqrt(weight_error)
    out = []
    for j in range(sp.n_inputs):
        col = StateSpaceModel(sp.A, sp.B[:, j:j + 1], sw[:, None] * sp.C,
                              sw[:, None] * sp.D[:, j:j + 1], sp.Ts)
        out.append(linf_norm(col).norm ** 2)
    return np.array(out)


def frequency_contraction(sp: StateSpaceModel, weight_error, weight_change, weight_input,
                          w: np.ndarray | None = None, gap: bool = False) -> tuple:
    """Per-trial contraction ``c(w)`` of the norm-optimal law for long trials (see module doc).

    Parameters
    ----------
    sp : StateSpaceModel
        Design model (p x q).
    weight_error, weight_change, weight_input : ndarray
        Diagonals of ``We`` (p), ``Wd`` (q), ``Wf`` (q).
    w : ndarray, optional
        Frequencies [rad/sample]; default a grid enriched near the poles.
    gap : bool
        Also return ``1 - c`` computed without cancellation (where the gain is weak, ``c`` is
        1 to double precision while ``1 - c`` is, say, 1e-35).

    Returns
    -------
    w : ndarray, shape (n_freq,)
        Frequencies [rad/sample].
    c : ndarray, shape (n_freq,)
        ``sigma_max(Wd^{1/2} (SP^H We SP + Wd + Wf)^-1 Wd^{1/2})`` at each frequency: with
        ``Wd > 0`` it is ``1 / (1 + s^2)``, ``s`` the smallest singular value of
        ``[We^1/2 SP Wd^-1/2; (Wf Wd^-1)^1/2]``.
    one_minus_c : ndarray, shape (n_freq,)
        Only with ``gap=True``: ``s^2 / (1 + s^2)``.

    Examples
    --------
    A static unit gain with ``We = Wd = 1``, ``Wf = 0``: ``c = 1 / (1 + 1) = 0.5`` at every
    frequency.

    >>> import numpy as np
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> sp = StateSpaceModel([[0.0]], [[0.0]], [[0.0]], [[1.0]], 0.001)
    >>> one, zero = np.array([1.0]), np.array([0.0])
    >>> w, c = frequency_contraction(sp, one, one, zero, w=np.array([0.1, 1.0]))
    >>> c
    array([0.5, 0.5])
    """
    w = enriched_grid(2000, sp.poles()) if w is None else np.asarray(w, float)
    G = sp.freqresp(w)
    q = sp.n_inputs
    wd = np.asarray(weight_change, float)
    if np.all(wd > 0):
        # X = (I + K)^-1 with K = H^H H + Wf Wd^-1, H = We^1/2 G Wd^-1/2: c = 1 / (1 + s^2),
        # s the smallest singular value of [H; (Wf Wd^-1)^1/2]. No cancellation where c is
        # near 1 (weak gain), which inverting M rounds to 1.
        H = np.sqrt(weight_error)[None, :, None] * G / np.sqrt(wd)[None, None, :]
        r = np.sqrt(np.asarray(weight_input, float) / wd)
        if np.any(r > 0):
            H = np.concatenate([H, np.broadcast_to(np.diag(r), (w.size, q, q))], axis=1)
        s2 = np.zeros(w.size) if H.shape[1] < q else \
            np.linalg.svd(H, compute_uv=False)[:, -1] ** 2  # H^H H singular: c = 1
        c, one_minus_c = 1.0 / (1.0 + s2), s2 / (1.0 + s2)
    else:
        M = np.einsum("kpi,p,kpj->kij", G.conj(), weight_error, G)
        M = M + np.diag(wd + weight_input)[None]
        sd = np.sqrt(wd)
        X = sd[None, :, None] * np.linalg.inv(M) * sd[None, None, :]
        c = np.linalg.svd(X.reshape(-1, q, q), compute_uv=False)[:, 0]
        one_minus_c = 1.0 - c
    return (w, c, one_minus_c) if gap else (w, c)


@dataclass(frozen=True, eq=False, repr=False)
class NormOptimalDesign(DesignResult):
    """Result of :func:`design_norm_optimal`.

    Parameters
    ----------
    law : NormOptimalLaw
        The law (``n_samples`` = the trial length).
    trial_length : int
    weight_error, weight_change, weight_input : ndarray
        The weights used, per channel.
    change_weight_basis : ndarray
        ``||We^{1/2} SP[:, j]||_inf^2`` per input channel (the scale of the default ``Wd``).
    contraction_slowest, contraction_fastest : float
        ``sup_w c(w)`` and ``inf_w c(w)`` (frequency-domain prediction, long trials).
    contraction_slowest_hz, contraction_fastest_hz : float
        Where they occur [Hz].
    contraction_lifted : float or None
        Per-trial factor ``lambda_max(Wd^{1/2} M^-1 Wd^{1/2})`` for this trial length (a
        symmetric eigenvalue problem of the lifted matrices, in floating point),
        over the input directions that reach the error (eigenvalue 1 means ``G`` does not see
        the direction: nothing to learn there); ``None`` when ``N q`` is too large for a dense
        check.
    notes : tuple of str
        What the user should know (directions not learnt, checks not made).
    contraction_slowest_gap : float
        ``1 - contraction_slowest`` computed without cancellation: where ``SP`` is weak (at
        Nyquist for a strictly proper plant) ``contraction_slowest`` is 1 to double precision
        and this says by how little it is below 1.
    method : str
        ``"norm-optimal"``.
    filter : None
        No LTI filter (the law is not LTI).

    Examples
    --------
    On a static unit gain the default ``Wd`` is ``0.1 * 1`` (``change_ratio``), so the
    contraction is ``0.1 / (1 + 0.1) = 1 / 11`` at every frequency:

    >>> from mimoilc.core.systems import StateSpaceModel
    >>> from mimoilc.learning.norm_optimal_design import design_norm_optimal
    >>> res = design_norm_optimal(StateSpaceModel([[0.0]], [[0.0]], [[0.0]], [[1.0]], 0.001), 4)
    >>> isinstance(res, NormOptimalDesign), round(res.contraction_slowest * 11, 12)
    (True, 1.0)
    >>> round(res.contraction_lifted * 11, 12), res.filter is None
    (1.0, True)
    """

    law: Any
    trial_length: int
    weight_error: np.ndarray
    weight_change: np.ndarray
    weight_input: np.ndarray
    change_weight_basis: np.ndarray
    contraction_slowest: float
    contraction_slowest_hz: float
    contraction_fastest: float
    contraction_fastest_hz: float
    contraction_lifted: float | None
    notes: tuple = field(default=())
    contraction_slowest_gap: float | None = None
    method: str = "norm-optimal"
    filter: Any = None


def design_norm_optimal(sp: Any, trial_length: int, weight_error: Any = None,
                        weight_change: Any = None, weight_input: Any = None, *,
                        change_ratio: float = DEFAULT_CHANGE_RATIO,
                        solver: str = "riccati") -> NormOptimalDesign:
    """Norm-optimal law for ``sp`` and trials of ``trial_length`` samples.

    Parameters
    ----------
    sp : StateSpaceModel
        Design model of ``SP`` (p x q), stable.
    trial_length : int
        ``N``; the law only runs on trials of this length.
    weight_error : float or sequence of p, optional
        ``We`` per error channel; default 1.
    weight_change : float or sequence of q, optional
        ``Wd`` per input channel; default ``change_ratio * ||We^{1/2} SP[:, j]||_inf^2``.
    weight_input : float or sequence of q, optional
        ``Wf`` per input channel; default 0.
    change_ratio : float
        Ratio of the default ``Wd`` to the gain bound (ignored when ``weight_change`` is given).
    solver : {"riccati", "lifted"}

    Returns
    -------
    NormOptimalDesign

    Raises
    ------
    OptionError, UnstableSystemError

    Examples
    --------
    >>> from mimoilc.studies.example7 import example7_plant
    >>> d = design_norm_optimal(example7_plant(), 200)
    >>> 0 < d.contraction_fastest <= d.contraction_slowest < 1
    True
    """
    sp = as_model(sp)
    _validate.require_stable(sp, "norm-optimal design model")
    N = _validate.integer(trial_length, "trial_length", minimum=1)
    p, q = sp.shape
    we = channel_weights(1.0 if weight_error is None else weight_error, p, "weight_error")
    if not np.any(we > 0):
        raise OptionError("weight_error must be > 0 on at least one channel")
    basis = change_weight_basis(sp, we)
    notes = []
    if weight_change is None:
        ratio = _validate.positive(change_ratio, "change_ratio")
        wd = ratio * basis
        if np.any(wd <= 0):
            wd = np.where(wd > 0, wd, ratio * max(np.max(basis), 1.0))
            notes.append("an input channel has no gain to the weighted error; its change weight "
                         "uses the largest channel's scale")
    else:
        wd = channel_weights(weight_change, q, "weight_change")
    wf = channel_weights(0.0 if weight_input is None else weight_input, q, "weight_input")
    law = NormOptimalLaw(sp, N, we, wd, wf, solver=solver,
                         provenance={"design_options": {"trial_length": N,
                                                        "change_ratio": float(change_ratio)}})
    w, c, gap = frequency_contraction(sp, we, wd, wf, gap=True)
    hz = w / (2 * np.pi * sp.Ts)
    lifted = None
    if N * q <= _LIFTED_CONTRACTION_MAX:
        G = lifted_model(sp, N)
        M = G.T @ (np.tile(we, N)[:, None] * G) + np.diag(np.tile(wd + wf, N))
        sd = np.sqrt(np.tile(wd, N))
        ev = np.linalg.eigvalsh(sd[:, None] * np.linalg.inv(M) * sd[None, :])
        dead = int(np.sum(ev >= 1.0 - 1e-9))
        lifted = float(np.max(ev[ev < 1.0 - 1e-9])) if dead < ev.size else None
        if dead:
            notes.append(f"{dead} input direction(s) of the trial do not reach the error (e.g. "
                         "the last samples before a delay): they are not learnt (factor 1) and "
                         "are left out of contraction_lifted")
    else:
        notes.append(f"N q = {N * q} > {_LIFTED_CONTRACTION_MAX}: exact lifted contraction not "
                     "computed (frequency-domain prediction only)")
    i, k = int(np.argmin(gap)), int(np.argmin(c))
    return NormOptimalDesign(law, N, we, wd, wf, basis, float(c[i]), float(hz[i]), float(c[k]),
                             float(hz[k]), lifted, tuple(notes),
                             contraction_slowest_gap=float(gap[i]))
