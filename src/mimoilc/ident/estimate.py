"""FRF estimation from periodic experiments, with the standard deviation of every entry.

For each experiment ``e`` (input ``u_e`` shaped ``(n, q)``, output ``y_e`` shaped ``(n, p)``, a
whole number of periods of ``N`` samples) the first ``K`` (transient) periods are dropped, each
remaining period ``m = 1..M`` is transformed (``U_em(k)``, ``Y_em(k)``, DFT line ``k``), and the
periods are averaged: ``Ubar_e(k)``, ``Ybar_e(k)``. Stacking the experiments as columns,

    Ybar(k) = G(k) Ubar(k)        (p x n_exp) = (p x q)(q x n_exp),

so ``G(k) = Ybar(k) Ubar(k)^+`` (``Ubar^-1`` for ``n_exp = q``, least squares for more).

Uncertainty
-----------
The sample variance over periods ``s2_ie(k) = sum_m |Y_iem - Ybar_ie|^2 / (M (M - 1))`` is the
variance of the mean ``Ybar_ie(k)``. Experiments are independent, so the error of entry ``(i, j)``
of ``G = Ybar U^+`` has variance ``sum_e s2_ie |U^+_ej|^2``; ``data_std`` is its square root (the
standard deviation of the complex error, ``E|G_ij - G0_ij|^2``; real and imaginary parts carry
half the variance each for circular noise). This **assumes the input is known exactly** (it is
the generated signal, or measured without noise). When the input is measured with noise, as in
closed loop where the plant input contains filtered output noise, the noise of ``Ubar`` is
correlated with that of ``Ybar``: ``Ybar U^+`` is then biased (errors-in-variables) and the
propagated standard deviation is too small. The closed-loop remedy is the indirect route: measure
the maps from the known reference/feedforward to both ``u`` and ``y`` and take their ratio, or
use a longer record so that the input noise averages out; the input's spread over periods is
reported (``input_noise``) so the condition can be checked.

Detection
---------
Lines where the input has no power are not estimated ("not excited"); lines where ``Ubar(k)`` is
ill-conditioned (``cond > cond_limit``) are dropped ("ill-conditioned input matrix"). On lines
left unexcited on purpose inside the band the output level is compared with the noise level: a
periodic output there, well above the noise, is a sign of nonlinearity (or a periodic
disturbance). Data that is not periodic with the given period (wrong period, drift, a
non-periodic input) is refused: the input must repeat period to period, and the output's
period-to-period spread must not exceed its periodic part.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mimoilc import _validate
from mimoilc.core.frf import FRF
from mimoilc.core.linalg import sigma_max
from mimoilc.errors import MimoIlcError, OptionError, ShapeError

#: A first period that differs from the last this many times more than the second-last does
#: means the output is still settling (a note says so).
SETTLING_RATIO = 3.0

__all__ = ["NonPeriodicError", "FrfEstimate", "estimate_frf"]


class NonPeriodicError(MimoIlcError):
    """Data that does not repeat with the given period (wrong period, drift, random input).

    Examples
    --------
    A random (non-periodic) input is refused by :func:`estimate_frf`:

    >>> import numpy as np
    >>> from mimoilc import StateSpaceModel
    >>> from mimoilc.errors import MimoIlcError
    >>> g = StateSpaceModel([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1e-3)
    >>> u = np.random.default_rng(0).standard_normal((256, 1))
    >>> try:
    ...     estimate_frf([(u, g.simulate(u))], 64, 1e-3)
    ... except NonPeriodicError as exc:
    ...     print(isinstance(exc, MimoIlcError))
    True
    """


@dataclass(frozen=True, eq=False)
class FrfEstimate:
    """Result of :func:`estimate_frf`.

    Attributes
    ----------
    frf : FRF
        The estimate on the excited, well-conditioned lines, with ``data_std``.
    lines : ndarray of int
        DFT lines of ``frf.w``.
    dropped_w : ndarray
        Lines not estimated [rad/sample] (inside the excited band, plus ill-conditioned ones).
    dropped_reason : list of str
        Why, per dropped line: ``"not excited"`` or ``"ill-conditioned input matrix (cond ...)"``.
    n_periods_used : int
        ``M``, periods averaged per experiment.
    noise_rms : ndarray, shape (p,)
        The output's non-periodic part per output (RMS over the record of ``y_m - mean_m y_m``,
        corrected by ``sqrt(M / (M - 1))``) [output unit]: the estimated noise level.
    noise_level : ndarray, shape (p,)
        RMS over the excited lines of the standard deviation of one period's output DFT,
        divided by ``N`` [output unit]: the noise per line (``noise_rms / sqrt(N)`` for white
        noise).
    unexcited_level : ndarray or None, shape (p,)
        On unexcited lines inside the band: RMS of the averaged output, in the same units.
    unexcited_ratio : float or None
        ``max_i unexcited_level / noise_level`` (about 1 for a linear system with periodic
        excitation and random noise; well above 1 hints at nonlinearity or a periodic
        disturbance at those lines).
    input_noise : float
        Largest relative period-to-period spread of the input on the excited lines (0 for a
        generated input; see the module notes on measured inputs).
    output_periodicity : float
        Largest over experiments of ``rms(period - mean period) / rms(mean period)`` of the output.
    negated : bool
    notes : list of str

    Examples
    --------
    Four periods, the first dropped as transient: three are averaged; noise-free data give
    the model's response on every excited line:

    >>> import numpy as np
    >>> from mimoilc import StateSpaceModel
    >>> from mimoilc.ident import multisine
    >>> g = StateSpaceModel([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1e-3)
    >>> ex = multisine(1e-3, 1, 64, 4, band=(20.0, 400.0))
    >>> est = estimate_frf([(ex.u[0], g.simulate(ex.u[0]))], 64, 1e-3)
    >>> est.n_periods_used, bool(np.array_equal(est.lines, ex.lines)), est.dropped_w.size
    (3, True, 0)
    """

    frf: FRF
    lines: np.ndarray
    dropped_w: np.ndarray
    dropped_reason: list
    n_periods_used: int
    noise_rms: np.ndarray
    noise_level: np.ndarray
    unexcited_level: np.ndarray | None
    unexcited_ratio: float | None
    input_noise: float
    output_periodicity: float
    negated: bool
    notes: list = field(default_factory=list)

    def summary(self) -> dict:
        """JSON-ready numbers (no arrays of the FRF itself)."""
        return {"n_freq": int(self.frf.w.size), "n_dropped": int(self.dropped_w.size),
                "n_periods_used": self.n_periods_used,
                "noise_rms": [float(x) for x in self.noise_rms],
                "noise_level": [float(x) for x in self.noise_level],
                "unexcited_level": (None if self.unexcited_level is None
                                    else [float(x) for x in self.unexcited_level]),
                "unexcited_ratio": self.unexcited_ratio, "input_noise": self.input_noise,
                "output_periodicity": self.output_periodicity,
                "max_relative_std": float(np.max(self.frf.data_std
                                                 / np.maximum(np.abs(self.frf.data), 1e-300))),
                "negated": self.negated, "notes": list(self.notes)}

    def to_fields(self) -> dict:
        """Fields of an FRF file: ``Ts, w, data, data_std, dropped_w, dropped_reason``."""
        return {"Ts": self.frf.Ts, "w": self.frf.w, "data": self.frf.data,
                "data_std": self.frf.data_std, "dropped_w": self.dropped_w,
                "dropped_reason": np.asarray(self.dropped_reason, dtype=str)}


def _check_pair(k, u, y, period, q, p):
    u = np.asarray(u)
    y = np.asarray(y)
    if u.ndim == 1:
        u = u[:, None]
    if y.ndim == 1:
        y = y[:, None]
    if u.ndim != 2 or y.ndim != 2:
        raise ShapeError(f"experiment {k}: inputs must be (n_samples, q), outputs "
                         f"(n_samples, p); got {u.shape} and {y.shape}")
    u = _validate.finite_array(u, f"experiment {k} inputs")
    y = _validate.finite_array(y, f"experiment {k} outputs")
    if u.shape[0] != y.shape[0]:
        raise ShapeError(f"experiment {k}: {u.shape[0]} input samples but {y.shape[0]} output "
                         "samples")
    if q is not None and (u.shape[1] != q or y.shape[1] != p):
        raise ShapeError(f"experiment {k}: {u.shape[1]} inputs and {y.shape[1]} outputs, the "
                         f"first experiment has {q} and {p}")
    if u.shape[0] % period:
        raise ShapeError(f"experiment {k}: the period {period} does not divide the record of "
                         f"{u.shape[0]} samples")
    return u, y


def estimate_frf(experiments, period: int, Ts: float, *, transient_periods: int = 1,
                 negate: bool = False, cond_limit: float = 1e8, excited_tol: float = 1e-6,
                 input_tol: float = 1e-3, max_output_spread: float = 1.0) -> FrfEstimate:
    """FRF with ``data_std`` from periodic experiments (see the module notes).

    Parameters
    ----------
    experiments : sequence of (u, y)
        ``u`` shaped ``(n_samples, q)``, ``y`` shaped ``(n_samples, p)``, at least ``q``
        experiments with linearly independent inputs on every line (any periodic excitation).
    period : int
        Period ``N`` [samples]; must divide every record.
    Ts : float
        Sampling time [s].
    transient_periods : int
        ``K``, periods dropped at the start of each record; at least 2 must remain.
    negate : bool
        Return ``-G``: for ILC, ``SP`` is measured from the feedforward ``f`` to the plant
        output ``y``; with the error ``e = r - y`` as the output, the map from ``f`` to ``e``
        is ``-SP`` and ``negate=True`` gives ``SP``.
    cond_limit : float
        Lines where ``cond(Ubar(k)) > cond_limit`` are dropped.
    excited_tol : float
        A line is excited when its input power exceeds ``excited_tol`` times the largest.
    input_tol : float
        Largest relative period-to-period spread of the input accepted as periodic.
    max_output_spread : float
        Refuse when the output's period-to-period spread exceeds this fraction of its periodic
        part (RMS over the record) in every experiment: the data is not periodic.

    Returns
    -------
    FrfEstimate

    Raises
    ------
    ShapeError
        Mismatched lengths or channel counts, a period that does not divide a record.
    NonFiniteError
        NaN or inf in the data.
    OptionError
        Fewer experiments than inputs, fewer than 2 periods after the transient, no line
        excited, or inputs rank-deficient on every line.
    NonPeriodicError
        Input or output not periodic with ``period``.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc import StateSpaceModel
    >>> from mimoilc.ident import multisine
    >>> g = StateSpaceModel([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1e-3)
    >>> ex = multisine(1e-3, 1, 64, 4, band=(20.0, 400.0))
    >>> est = estimate_frf([(ex.u[0], g.simulate(ex.u[0]))], 64, 1e-3)
    >>> bool(np.allclose(est.frf.data, g.freqresp(est.frf.w), atol=1e-9))
    True
    """
    period = _validate.integer(period, "period", minimum=2)
    Ts = _validate.positive(Ts, "Ts")
    K = _validate.integer(transient_periods, "transient periods", minimum=0)
    experiments = list(experiments)
    if not experiments:
        raise OptionError("no experiments given")
    U, Y, spreads, uspread, nvar = [], [], [], 0.0, []
    q = p = None
    M = None
    settling: list = []
    for k, exp in enumerate(experiments, 1):
        if len(exp) != 2:
            raise ShapeError(f"experiment {k} must be a pair (u, y)")
        u, y = _check_pair(k, exp[0], exp[1], period, q, p)
        q, p = u.shape[1], y.shape[1]
        n_per = u.shape[0] // period
        if n_per - K < 2:
            raise OptionError(f"experiment {k}: {n_per} period(s) of {period} samples with "
                              f"{K} transient period(s) dropped leaves {n_per - K}; at least 2 "
                              "are needed for the spread over periods")
        Mk = n_per - K
        if M is not None and Mk != M:
            raise ShapeError(f"experiment {k}: {Mk} periods after the transient, the first "
                             f"experiment has {M}; give records of equal length")
        M = Mk
        _validate.require_memory(16.0 * Mk * (period // 2 + 1) * (p + q), "the per-period DFTs")
        ur = u[K * period:].reshape(Mk, period, q)
        yr = y[K * period:].reshape(Mk, period, p)
        Uk = np.fft.rfft(ur, axis=1)
        Yk = np.fft.rfft(yr, axis=1)
        U.append(Uk)
        Y.append(Yk)
        ym = yr.mean(axis=0)
        rs = np.sqrt(np.mean((yr - ym) ** 2))
        nvar.append(np.mean((yr - ym) ** 2, axis=(0, 1)) * Mk / (Mk - 1))
        rm = np.sqrt(np.mean((ym - ym.mean(axis=0)) ** 2))
        spreads.append(rs / rm if rm > 0 else np.inf)
        if Mk >= 3:  # a transient left in the periods used: their differences shrink
            dev = np.sqrt(np.mean((yr[:-1] - yr[-1]) ** 2, axis=(1, 2)))   # (Mk - 1,)
            if dev[-1] > 0 and dev[0] > SETTLING_RATIO * dev[-1]:
                settling.append((k, float(dev[0]), float(dev[-1])))
            elif dev[-1] == 0 and dev[0] > 0:
                settling.append((k, float(dev[0]), 0.0))
    n_exp = len(experiments)
    if n_exp < q:
        raise OptionError(f"{q} inputs need at least {q} experiments (linearly independent "
                          f"inputs); got {n_exp}")
    U = np.stack(U, axis=-1)           # (M, F, q, E)
    Y = np.stack(Y, axis=-1)           # (M, F, p, E)
    Ub = U.mean(axis=0)                # (F, q, E)
    Yb = Y.mean(axis=0)
    power = np.sum(np.abs(Ub) ** 2, axis=(1, 2))
    power[0] = 0.0                                    # DC: offsets and drift, never estimated
    if period % 2 == 0:
        power[-1] = 0.0                               # Nyquist line: no phase
    if not np.any(power > 0):
        raise OptionError("no line is excited: the inputs have no power on any DFT line "
                          f"1 <= k < {period}/2")
    excited = power > excited_tol * power.max()
    # input periodicity on the excited lines
    du = np.sqrt(np.sum(np.abs(U - Ub) ** 2, axis=(0, 2, 3)) / M)
    uspread = float(np.max(du[excited] / np.sqrt(np.sum(np.abs(Ub[excited]) ** 2,
                                                        axis=(1, 2)))))
    if uspread > input_tol:
        raise NonPeriodicError(
            f"the input is not periodic with period {period}: its DFT changes by up to "
            f"{uspread:.3g} (relative) from period to period on the excited lines (limit "
            f"{input_tol:g}); check the period, or pass input_tol for a measured noisy input")
    out_spread = float(np.min(spreads))
    if out_spread > max_output_spread:
        raise NonPeriodicError(
            f"the output is not periodic with period {period}: its period-to-period spread is "
            f"{out_spread:.3g} times its periodic part in every experiment (limit "
            f"{max_output_spread:g}); check the period and the transient periods")
    lines_all = np.flatnonzero(excited)
    band = (lines_all.min(), lines_all.max())
    s = np.linalg.svd(Ub[lines_all], compute_uv=False)   # (n, min(q, E))
    cond = np.where(s[:, -1] > 0, s[:, 0] / np.where(s[:, -1] > 0, s[:, -1], 1.0), np.inf)
    if s.shape[1] < q:
        cond[:] = np.inf
    good = cond <= cond_limit
    if not np.any(good):
        raise OptionError(f"the input matrix is rank deficient or ill-conditioned (cond > "
                          f"{cond_limit:g}) on every excited line: the experiments' inputs are "
                          "not linearly independent")
    lines = lines_all[good]
    Ubl, Ybl = Ub[lines], Yb[lines]
    Upinv = np.linalg.pinv(Ubl)                           # (n, E, q)
    G = Ybl @ Upinv                                       # (n, p, q)
    s2 = np.sum(np.abs(Y[:, lines] - Ybl) ** 2, axis=0) / (M * (M - 1))   # (n, p, E)
    var = np.einsum("kie,kej->kij", s2, np.abs(Upinv) ** 2)
    std = np.sqrt(var)
    if negate:
        G = -G
    w = 2 * np.pi * lines / period
    frf = FRF(w, G, Ts, std)
    # dropped lines: unexcited inside the band, ill-conditioned
    inband = np.arange(band[0], band[1] + 1)
    unexc = inband[~excited[inband]]
    bad = lines_all[~good]
    dropped = np.concatenate([unexc, bad])
    reasons = ["not excited"] * unexc.size + [
        f"ill-conditioned input matrix (cond {c:.3g} > {cond_limit:g})" for c in cond[~good]]
    order = np.argsort(dropped, kind="stable")
    dropped_w = 2 * np.pi * dropped[order] / period
    reasons = [reasons[i] for i in order]
    # noise level (per output, signal units: one-period DFT / N, one-period std = sqrt(M) s)
    s_one = np.sqrt(s2 * M) / period                      # (n, p, E)
    noise = np.sqrt(np.mean(s_one ** 2, axis=(0, 2)))
    notes = []
    if settling:
        k, first, last = max(settling, key=lambda t: t[1] / max(t[2], 1e-300))
        notes.append(f"the output is still settling in the periods used (experiment {k}: its "
                     f"RMS difference from the last period falls from {first:.3g} in the first "
                     f"to {last:.3g} in the second-last): the transient inflates noise_rms and "
                     f"data_std; raise --transient-periods (now {K})")
    un_level = un_ratio = None
    if unexc.size:
        yl = np.abs(Yb[unexc]) / period                   # averaged output there (n_u, p, E)
        sl = np.sqrt(np.sum(np.abs(Y[:, unexc] - Yb[unexc]) ** 2, axis=0) / (M * (M - 1))) \
            / period
        un_level = np.sqrt(np.mean(yl ** 2, axis=(0, 2)))
        ref = np.sqrt(np.mean(sl ** 2, axis=(0, 2)))
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(ref > 0, un_level / ref, np.where(un_level > 0, np.inf, 1.0))
        un_ratio = float(np.max(r))
        if un_ratio > 3.0:
            notes.append(f"the output on unexcited lines is {un_ratio:.3g} times the noise "
                         "level there: a sign of nonlinearity or a periodic disturbance")
    if float(np.max(sigma_max(std) / np.maximum(sigma_max(G), 1e-300))) > 0.3:
        notes.append("some lines have a standard deviation above 30 % of the response: "
                     "average more periods or raise the excitation there")
    noise_rms = np.sqrt(np.mean(nvar, axis=0))
    return FrfEstimate(frf, lines.astype(int), dropped_w, reasons, int(M), noise_rms, noise,
                       un_level,
                       un_ratio, uspread, float(np.max(spreads)), bool(negate), notes)
