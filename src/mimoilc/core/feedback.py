"""Diagonal lead feedback for a square plant, tuned per loop to a crossover frequency.

Each loop ``i`` gets a discrete lead filter ``C_i`` designed on the diagonal element ``P_ii`` of
the plant only (decentralised tuning, as on the printer of the source, where the loops
have crossovers of 6 Hz for ``x`` and 5.5 Hz for ``phi``):

    C_i(s) = k_i (1 + s / omega_z) / (1 + s / omega_p) [ / (1 + s / omega_lp) ]
    omega_z = omega_c / sqrt(beta),  omega_p = omega_c sqrt(beta),
    beta = (1 + sin phi_lead) / (1 - sin phi_lead)

so the maximum phase lead ``phi_lead`` sits at the crossover ``omega_c``. The filter is
discretised with the Tustin transform prewarped at ``omega_c`` (in closed form, factor by
factor: ``s = omega_c / tan(omega_c Ts / 2) (z - 1) / (z + 1)``; what
``control.sample_system(C, Ts, "tustin", prewarp_frequency=omega_c)`` computes),
and ``k_i`` is then set so that ``|P_ii(e^{j omega_c Ts}) C_i(e^{j omega_c Ts})| = 1`` exactly on
the discrete model. An optional first-order low-pass at ``lowpass_hz`` can be added.

There is **no integrator**: an integrator would put a pole of ``C`` at ``z = 1`` and hence a
zero of the process sensitivity ``SP = (I + P C)^-1 P`` on the unit circle, which every
ZPETC-type learning filter would have to treat as an unstable zero; the source's ``SP^`` has
exactly the two sampling zeros near ``z = -1.44``. Without an integrator ``SP(1) = C(1)^-1`` is
finite and the ILC removes the low-frequency error instead.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mimoilc.core.sections import tf2ss
from mimoilc.core.systems import StateSpaceModel, as_model
from mimoilc.errors import DesignError, NotSquareError, ShapeError

__all__ = [
    "lead_filter",
    "lead_controller",
    "LoopProperties",
    "loop_properties",
]


def _tustin_factor(c: float, d: float, K: float) -> tuple[np.ndarray, np.ndarray]:
    """``(c s + 1) / (d s + 1)`` under ``s = K (z - 1) / (z + 1)``: ``(b, a)`` in powers of
    ``z^-1`` with ``a[0] = 1`` (closed form of the first-order bilinear transform)."""
    den = d * K + 1.0
    return np.array([c * K + 1.0, 1.0 - c * K]) / den, np.array([1.0, (1.0 - d * K) / den])


def _lead_discrete(crossover_hz: float, phase_lead_deg: float, lowpass_hz: float | None,
                   Ts: float):
    """``(b, a)`` of the lead filter (and low-pass) discretised by Tustin prewarped at the
    crossover, in powers of ``z^-1``; and the crossover ``omega_c`` [rad/s]."""
    if not np.isfinite(crossover_hz) or crossover_hz <= 0:
        raise DesignError(f"crossover frequency must be > 0 Hz, got {crossover_hz!r}")
    if not (0 < phase_lead_deg < 90):
        raise DesignError(f"phase lead must be in (0, 90) degrees, got {phase_lead_deg!r}")
    if lowpass_hz is not None and (not np.isfinite(lowpass_hz) or lowpass_hz <= 0):
        raise DesignError(f"low-pass cut-off must be > 0 Hz, got {lowpass_hz!r}")
    wc = 2 * np.pi * crossover_hz
    if wc * Ts >= np.pi:
        raise DesignError(
            f"crossover {crossover_hz:g} Hz is not below the Nyquist frequency {0.5 / Ts:g} Hz"
        )
    s = np.sin(np.radians(phase_lead_deg))
    beta = (1 + s) / (1 - s)
    wz, wp = wc / np.sqrt(beta), wc * np.sqrt(beta)
    K = wc / np.tan(wc * Ts / 2)  # prewarped: the s = j wc of C(s) lands on z = e^{j wc Ts}
    b, a = _tustin_factor(1 / wz, 1 / wp, K)
    if lowpass_hz is not None:
        b2, a2 = _tustin_factor(0.0, 1 / (2 * np.pi * lowpass_hz), K)
        b, a = np.convolve(b, b2), np.convolve(a, a2)
    return b, a, wc


def lead_filter(plant_ii: Any, crossover_hz: float, phase_lead_deg: float = 50.0,
                lowpass_hz: float | None = None) -> StateSpaceModel:
    """A discrete SISO lead filter giving the loop ``plant_ii * C`` unit gain at ``crossover_hz``.

    Parameters
    ----------
    plant_ii : StateSpaceModel (SISO) or anything :func:`mimoilc.systems.as_model` accepts
        The loop's plant element; its sampling time is the filter's.
    crossover_hz : float
        Desired crossover frequency [Hz], below the Nyquist frequency.
    phase_lead_deg : float
        Maximum phase lead of the filter [deg], placed at the crossover; in (0, 90).
    lowpass_hz : float, optional
        Cut-off [Hz] of an optional first-order low-pass in series.

    Returns
    -------
    StateSpaceModel
        1x1, one state (two with the low-pass).

    Raises
    ------
    DesignError
        Bad crossover, phase lead or low-pass, or a plant with zero gain at the crossover.
    NotSquareError
        ``plant_ii`` not SISO.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> P = StateSpaceModel.from_zpk([-1.0], [1.0, 0.99], 1e-4, 1e-3)   # an integrating stage
    >>> Cf = lead_filter(P, crossover_hz=10.0, phase_lead_deg=50.0)
    >>> wd = 2 * np.pi * 10.0 * 1e-3   # 10 Hz in rad/sample
    >>> round(abs(P.freqresp([wd])[0, 0, 0] * Cf.freqresp([wd])[0, 0, 0]), 9)   # unit loop gain
    1.0
    >>> lead_filter(P, crossover_hz=600.0)   # above the Nyquist frequency (500 Hz)
    Traceback (most recent call last):
    ...
    mimoilc.errors.DesignError: crossover 600 Hz is not below the Nyquist frequency 500 Hz
    """
    P = as_model(plant_ii)
    if P.shape != (1, 1):
        raise NotSquareError(f"lead_filter needs a SISO plant element, got shape {P.shape}")
    b, a, wc = _lead_discrete(float(crossover_hz), float(phase_lead_deg), lowpass_hz, P.Ts)
    wd = wc * P.Ts
    Cd = StateSpaceModel(*tf2ss(b, a), P.Ts)  # controllable canonical form
    g = abs(P.freqresp([wd])[0, 0, 0] * Cd.freqresp([wd])[0, 0, 0])
    if not np.isfinite(g) or g == 0:
        raise DesignError(f"plant has no finite nonzero gain at {crossover_hz:g} Hz")
    return Cd.scaled(1.0 / g)


def lead_controller(plant: Any, crossover_hz: Sequence[float] = (6.0, 5.5),
                    phase_lead_deg: float | Sequence[float] = 50.0,
                    lowpass_hz: float | None | Sequence[float | None] = None) -> StateSpaceModel:
    """Diagonal lead feedback ``C = diag(C_1, ..., C_p)``, each loop tuned on ``P_ii`` alone.

    Parameters
    ----------
    plant : StateSpaceModel, square p x p
        The plant the loops are tuned on (for the printer: the true plant, as a machine's loops
        are tuned on its measured response).
    crossover_hz : sequence of float, length p
        Crossover frequency of each loop [Hz]; the printer's are 6 Hz (x) and 5.5 Hz (phi).
    phase_lead_deg : float or sequence of float
        Maximum phase lead per loop [deg], at the crossover.
    lowpass_hz : None, float or sequence of (float or None)
        Optional first-order low-pass per loop [Hz]; default none.

    Returns
    -------
    StateSpaceModel
        p x p diagonal controller (input: error ``r - y``, output: plant input), ``p`` states
        without low-passes.

    Raises
    ------
    NotSquareError
        Non-square plant.
    ShapeError
        Wrong number of crossovers, phase leads or low-passes.
    DesignError
        See :func:`lead_filter`.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> P = StateSpaceModel.from_zpk([-1.0], [1.0, 0.99], 1e-4, 1e-3)   # an integrating stage
    >>> Z = StateSpaceModel.gain(0.0, 1e-3)
    >>> P2 = StateSpaceModel.from_blocks([[P, Z], [Z, P]])
    >>> K = lead_controller(P2, crossover_hz=(10.0, 5.0), phase_lead_deg=45.0)
    >>> K.shape, K.n_states   # diagonal, one state per loop
    ((2, 2), 2)
    >>> loop_properties(P2, K, n_grid=2000).crossover_hz   # each loop crosses where asked
    array([10.,  5.])
    """
    P = as_model(plant)
    p, q = P.shape
    if p != q:
        raise NotSquareError(f"diagonal feedback needs a square plant, got {P.shape}")
    fc = np.atleast_1d(np.asarray(crossover_hz, dtype=float))
    if fc.shape != (p,):
        raise ShapeError(f"need {p} crossover frequencies, got {fc.shape}")
    ph = np.broadcast_to(np.asarray(phase_lead_deg, dtype=float), (p,)) \
        if np.ndim(phase_lead_deg) == 0 else np.asarray(phase_lead_deg, dtype=float)
    if ph.shape != (p,):
        raise ShapeError(f"need {p} phase leads, got {ph.shape}")
    lp = [lowpass_hz] * p if lowpass_hz is None or np.ndim(lowpass_hz) == 0 else list(lowpass_hz)
    if len(lp) != p:
        raise ShapeError(f"need {p} low-pass cut-offs, got {len(lp)}")
    C = None
    for i in range(p):
        Ci = lead_filter(P.subsystem(i, i), fc[i], float(ph[i]), lp[i])
        C = Ci if C is None else C.append(Ci)
    return C


@dataclass(frozen=True)
class LoopProperties:
    """What a diagonal controller achieves on each loop ``P_ii C_i`` (interaction ignored).

    Attributes
    ----------
    crossover_hz : ndarray, shape (p,)
        Lowest frequency [Hz] at which ``|P_ii C_i| = 1`` (the loop bandwidth).
    phase_margin_deg : ndarray, shape (p,)
        ``180 + arg(P_ii C_i)`` at that crossover [deg], wrapped to (-180, 180].
    all_crossings_hz : tuple of ndarray
        Every unit-gain crossing of each loop [Hz] (lightly damped modes above the bandwidth
        may cross again: phase-stabilised resonances).
    sensitivity_peak : ndarray, shape (p,)
        ``max_w |1 / (1 + P_ii C_i)|`` per loop [-].
    mimo_sensitivity_peak : float
        ``max_w sigma_max((I + P C)^-1)`` [-] (interaction included).

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> P = StateSpaceModel.from_zpk([-1.0], [1.0, 0.99], 1e-4, 1e-3)   # an integrating stage
    >>> lp = loop_properties(P, lead_filter(P, 10.0, 50.0), n_grid=2000)
    >>> isinstance(lp, LoopProperties), lp.crossover_hz, len(lp.all_crossings_hz)
    (True, array([10.]), 1)
    >>> bool(lp.sensitivity_peak[0] >= 1.0)   # |S| peaks above 1 (Bode's integral)
    True
    """

    crossover_hz: np.ndarray
    phase_margin_deg: np.ndarray
    all_crossings_hz: tuple
    sensitivity_peak: np.ndarray
    mimo_sensitivity_peak: float


def loop_properties(plant: Any, controller: Any, n_grid: int = 20000) -> LoopProperties:
    """Crossovers, phase margins and sensitivity peaks of the diagonal loops ``P_ii C_ii``.

    Each crossing is located on a dense linear grid of ``n_grid`` points over ``(0, pi]``
    rad/sample and refined by bisection on ``log|P_ii C_ii| = 0`` (``scipy.optimize.brentq``).

    Parameters
    ----------
    plant, controller : StateSpaceModel
        Square plant ``P`` (p x p) and controller ``C`` (p x p), same ``Ts``.
    n_grid : int
        Grid size for locating crossings and sensitivity peaks.

    Returns
    -------
    LoopProperties

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> P = StateSpaceModel.from_zpk([-1.0], [1.0, 0.99], 1e-4, 1e-3)   # an integrating stage
    >>> lp = loop_properties(P, lead_filter(P, 10.0, 50.0), n_grid=2000)
    >>> lp.crossover_hz, bool(0 < lp.phase_margin_deg[0] < 90)
    (array([10.]), True)
    >>> bool(np.isclose(lp.mimo_sensitivity_peak, lp.sensitivity_peak[0]))   # SISO: the same
    True
    """
    from scipy.optimize import brentq

    P, C = as_model(plant), as_model(controller)
    p = P.n_outputs
    if P.shape != (p, p) or C.shape != (p, p):
        raise NotSquareError(f"need square P and C of equal size, got {P.shape}, {C.shape}")
    Ts = P.Ts
    w = np.linspace(np.pi / n_grid, np.pi, n_grid)
    Pf, Cf = P.freqresp(w), C.freqresp(w)
    crossings, fc, pm, ms = [], np.empty(p), np.empty(p), np.empty(p)
    for i in range(p):

        def loop(x, i=i):
            x = np.atleast_1d(x)
            return P.freqresp(x)[:, i, i] * C.freqresp(x)[:, i, i]

        def logmag(x):
            return float(np.log(np.abs(loop(x)[0])))

        Lg = Pf[:, i, i] * Cf[:, i, i]
        lm = np.log(np.abs(Lg))
        idx = np.nonzero((lm[:-1] > 0) != (lm[1:] > 0))[0]
        roots = []
        for k in idx:
            a, b = logmag(w[k]), logmag(w[k + 1])
            if a == 0.0 or b == 0.0 or a * b > 0:  # crossing on a grid point
                roots.append(w[k] if abs(a) <= abs(b) else w[k + 1])
            else:
                roots.append(brentq(logmag, w[k], w[k + 1], xtol=1e-14))
        roots = np.asarray(roots)
        if roots.size == 0:
            raise DesignError(f"loop {i} has no unit-gain crossover")
        crossings.append(roots / (2 * np.pi * Ts))
        fc[i] = roots[0] / (2 * np.pi * Ts)
        Lc = loop(roots[0])[0]
        pm[i] = (np.degrees(np.angle(Lc)) + 180.0 + 180.0) % 360.0 - 180.0
        ms[i] = np.max(np.abs(1.0 / (1.0 + Lg)))
    S = np.linalg.inv(np.eye(p) + Pf @ Cf)
    mimo = float(np.max(np.linalg.svd(S, compute_uv=False)[:, 0]))
    return LoopProperties(fc, pm, tuple(crossings), ms, mimo)
