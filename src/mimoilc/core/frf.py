"""Frequency response data: the measured or computed ``(n_freq, p, q)`` counterpart of a model.

An :class:`FRF` holds a 1-D grid ``w`` [rad/sample] on ``[0, pi]``, complex data shaped
``(n_freq, p, q)`` and the sampling time ``Ts`` [s] (for the Hz conversion ``w / (2 pi Ts)``).
Everything in :mod:`mimoilc.analysis` accepts an FRF wherever it accepts a model, so convergence
(E3, E6-E8) and fixed points (E4, E5) can be evaluated on measured data.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mimoilc.core.systems import StateSpaceModel, as_model, check_same_ts
from mimoilc.errors import NonFiniteError, ShapeError

__all__ = ["FRF", "response_on"]


@dataclass(frozen=True, eq=False)
class FRF:
    """Frequency response data.

    Parameters
    ----------
    w : array_like, shape (n_freq,)
        Strictly increasing grid [rad/sample] within ``[0, pi]``.
    data : array_like, shape (n_freq, p, q)
        Complex response; a 1-D array is read as SISO ``(n_freq, 1, 1)``.
    Ts : float
        Sampling time [s], ``> 0``.
    """

    w: np.ndarray
    data: np.ndarray
    Ts: float

    def __post_init__(self) -> None:
        w = np.asarray(self.w, dtype=float)
        d = np.asarray(self.data, dtype=complex)
        if d.ndim == 1:
            d = d[:, None, None]
        if w.ndim != 1 or d.ndim != 3 or d.shape[0] != w.size:
            raise ShapeError(
                f"FRF grid must be 1-D and data (n_freq, p, q) with n_freq = len(w); got w "
                f"{w.shape}, data {d.shape}"
            )
        if w.size == 0:
            raise ShapeError("FRF has no frequencies")
        if not (np.all(np.isfinite(w)) and np.all(np.isfinite(d))):
            raise NonFiniteError("FRF grid or data contains NaN or inf")
        if np.any(np.diff(w) <= 0):
            raise ShapeError("FRF grid must be strictly increasing")
        if w[0] < 0 or w[-1] > np.pi * (1 + 1e-12):
            raise ShapeError("FRF grid must lie in [0, pi] rad/sample")
        StateSpaceModel.gain(1.0, self.Ts)  # validates Ts
        w = w.copy()
        d = d.copy()
        w.setflags(write=False)
        d.setflags(write=False)
        object.__setattr__(self, "w", w)
        object.__setattr__(self, "data", d)
        object.__setattr__(self, "Ts", float(self.Ts))

    @property
    def shape(self) -> tuple[int, int]:
        """``(p, q)``."""
        return self.data.shape[1:]

    @property
    def freq_hz(self) -> np.ndarray:
        """The grid in Hz, ``w / (2 pi Ts)``."""
        return self.w / (2 * np.pi * self.Ts)

    @staticmethod
    def from_model(model: Any, w: Any) -> FRF:
        """Evaluate a model (anything :func:`mimoilc.systems.as_model` accepts) on ``w``."""
        m = as_model(model)
        w = np.asarray(w, dtype=float)
        return FRF(w, m.freqresp(w), m.Ts)

    @staticmethod
    def from_hz(freq_hz: Any, data: Any, Ts: float) -> FRF:
        """Measured data on a grid in Hz (converted to rad/sample with ``Ts``)."""
        return FRF(2 * np.pi * float(Ts) * np.asarray(freq_hz, dtype=float), data, Ts)

    def freqresp(self, w: Any) -> np.ndarray:
        """The data on ``w``; ``w`` must be this FRF's own grid (no interpolation is done)."""
        w = np.atleast_1d(np.asarray(w, dtype=float))
        if w.shape != self.w.shape or not np.allclose(w, self.w, rtol=1e-12, atol=1e-15):
            raise ShapeError("an FRF can only be evaluated on its own frequency grid")
        return self.data


def response_on(obj: Any, w: np.ndarray | None = None, Ts: float | None = None):
    """Frequency response of a model, filter or FRF on a common grid.

    Parameters
    ----------
    obj : StateSpaceModel, FRF, PreviewFilter, ZeroPhaseFilter or anything ``as_model`` accepts
    w : ndarray, optional
        Grid [rad/sample]; defaults to the FRF's grid when ``obj`` is an FRF.
    Ts : float, optional
        Expected sampling time; a mismatch raises :class:`SamplingTimeError`.

    Returns
    -------
    (w, data, Ts) : data shaped (n_freq, p, q)
    """
    if isinstance(obj, FRF):
        if w is None:
            w = obj.w
        if Ts is not None:
            check_same_ts(obj.Ts, Ts)
        return w, obj.freqresp(w), obj.Ts
    if w is None:
        raise ShapeError("a frequency grid is needed to evaluate a model")
    if not hasattr(obj, "freqresp") or not hasattr(obj, "Ts"):
        obj = as_model(obj)
    if Ts is not None:
        check_same_ts(obj.Ts, Ts)
    return np.asarray(w, dtype=float), obj.freqresp(w), obj.Ts
