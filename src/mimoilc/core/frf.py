"""Frequency response data: the measured or computed ``(n_freq, p, q)`` counterpart of a model.

An :class:`FRF` holds a 1-D grid ``w`` [rad/sample] on ``[0, pi]``, complex data shaped
``(n_freq, p, q)`` and the sampling time ``Ts`` [s] (for the Hz conversion ``w / (2 pi Ts)``),
and optionally ``data_std``, the standard deviation of each entry's complex error (from an
identification, :mod:`mimoilc.ident`). Everything in :mod:`mimoilc.analysis` accepts an FRF (or a
``control.FrequencyResponseData``, converted by :func:`as_frf`) wherever it accepts a model, so
convergence (E3, E6-E8) and fixed points (E4, E5) can be evaluated on measured data.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mimoilc.core.systems import StateSpaceModel, as_model, check_same_ts
from mimoilc.errors import ContinuousTimeError, NonFiniteError, ShapeError

__all__ = ["FRF", "response_on", "as_frf", "is_frd"]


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
    data_std : array_like, shape (n_freq, p, q), optional
        Standard deviation of each entry's complex error ``sqrt(E|data - true|^2)`` (real,
        ``>= 0``), for example from :func:`mimoilc.ident.estimate_frf`; ``None`` when unknown.

    Examples
    --------
    >>> f = FRF([0.1, 0.2], [1.0, 2.0], Ts=1e-3)   # SISO data: shape (n_freq, 1, 1)
    >>> f.data.shape, f.Ts
    ((2, 1, 1), 0.001)
    """

    w: np.ndarray
    data: np.ndarray
    Ts: float
    data_std: np.ndarray | None = None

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
        if self.data_std is not None:
            sd = np.asarray(self.data_std)
            if sd.dtype.kind == "c" or sd.dtype.kind not in "fiu":
                raise ShapeError("FRF data_std must be real (a standard deviation per entry)")
            if sd.ndim == 1:
                sd = sd[:, None, None]
            if sd.shape != d.shape:
                raise ShapeError(f"FRF data_std must be shaped like data {d.shape}, got "
                                 f"{sd.shape}")
            if not np.all(np.isfinite(sd)):
                raise NonFiniteError("FRF data_std contains NaN or inf")
            if np.any(sd < 0):
                raise ShapeError("FRF data_std must be >= 0")
            sd = np.array(sd, dtype=float)
            sd.setflags(write=False)
            object.__setattr__(self, "data_std", sd)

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
        """The data on ``w``; ``w`` must be this FRF's own grid (use :meth:`interpolate` else)."""
        w = np.atleast_1d(np.asarray(w, dtype=float))
        if w.shape != self.w.shape or not np.allclose(w, self.w, rtol=1e-12, atol=1e-15):
            raise ShapeError("an FRF can only be evaluated on its own frequency grid "
                             "(FRF.interpolate gives it on another grid inside its band)")
        return self.data

    def interpolate(self, w: Any) -> FRF:
        """The FRF on another grid inside the measured band ``[w[0], w[-1]]``.

        Real and imaginary parts are interpolated linearly in frequency, entry by entry;
        ``data_std`` (if any) likewise, which is exact at the measured lines and between them
        assumes the error varies slowly (it is not a bound on the interpolation error, which
        depends on how finely the grid resolves the resonances).

        Parameters
        ----------
        w : array_like, shape (m,)
            Strictly increasing grid [rad/sample] within ``[self.w[0], self.w[-1]]``.

        Raises
        ------
        ShapeError
            A frequency outside the measured band (no extrapolation), or a bad grid.

        Examples
        --------
        >>> import numpy as np
        >>> f = FRF([0.1, 0.2], [1.0, 2.0], Ts=1e-3)
        >>> f.interpolate([0.15]).data.ravel()
        array([1.5+0.j])
        """
        w = np.atleast_1d(np.asarray(w, dtype=float))
        if w.ndim != 1 or w.size == 0:
            raise ShapeError("interpolation grid must be a non-empty 1-D array")
        if not np.all(np.isfinite(w)):
            raise NonFiniteError("interpolation grid contains NaN or inf")
        tol = 1e-12 * max(1.0, abs(self.w[-1]))
        if w.min() < self.w[0] - tol or w.max() > self.w[-1] + tol:
            raise ShapeError(
                f"cannot evaluate the FRF outside its measured band [{self.w[0]:.6g}, "
                f"{self.w[-1]:.6g}] rad/sample (asked for [{w.min():.6g}, {w.max():.6g}]); "
                "FRFs are not extrapolated")
        w = np.clip(w, self.w[0], self.w[-1])
        n, p, q = self.data.shape
        flat = self.data.reshape(n, p * q)

        def interp(a):
            return np.stack([np.interp(w, self.w, a[:, k]) for k in range(a.shape[1])], axis=1)

        d = (interp(flat.real) + 1j * interp(flat.imag)).reshape(w.size, p, q)
        sd = None
        if self.data_std is not None:
            sd = interp(self.data_std.reshape(n, p * q)).reshape(w.size, p, q)
        return FRF(w, d, self.Ts, sd)


def is_frd(obj: Any) -> bool:
    """True if ``obj`` is a ``control.FrequencyResponseData`` (python-control's FRF type).

    Parameters
    ----------
    obj : object

    Examples
    --------
    >>> import control
    >>> is_frd(control.frd([1.0, 2.0], [0.1, 0.2])), is_frd(FRF([0.1], [1.0], Ts=1e-3))
    (True, False)
    """
    return type(obj).__name__ == "FrequencyResponseData" and \
        type(obj).__module__.split(".")[0] == "control"


def as_frf(obj: Any, Ts: float | None = None) -> FRF:
    """An :class:`FRF` from an FRF or a ``control.FrequencyResponseData``.

    python-control stores frequencies in rad/s; they are converted to rad/sample with the
    sampling time, ``w = omega Ts``, which must keep every line in ``[0, pi]`` (Nyquist).

    Parameters
    ----------
    obj : FRF or control.FrequencyResponseData
    Ts : float, optional
        Sampling time [s]; needed when the FRD has no positive ``dt`` (python-control's default
        ``dt = 0``); must agree with a positive ``dt``.

    Raises
    ------
    ContinuousTimeError
        An FRD without a sampling time and no ``Ts``.
    SamplingTimeError
        ``Ts`` and the FRD's ``dt`` disagree.
    ShapeError
        Frequencies above Nyquist, not increasing, or an object that is no FRF.

    Examples
    --------
    >>> import control, numpy as np
    >>> f = as_frf(control.frd(np.ones(3), [1.0, 2.0, 3.0], dt=0.01))
    >>> f.w
    array([0.01, 0.02, 0.03])
    """
    if isinstance(obj, FRF):
        if Ts is not None:
            check_same_ts(obj.Ts, Ts)
        return obj
    if not is_frd(obj):
        raise ShapeError(f"cannot interpret {type(obj).__name__} as an FRF")

    dt = getattr(obj, "dt", None)
    dt = None if dt is None or dt is True or dt == 0 else float(dt)
    if dt is None and Ts is None:
        raise ContinuousTimeError(
            "the FrequencyResponseData has no sampling time (dt); give Ts [s] to convert its "
            "frequencies from rad/s to rad/sample")
    if dt is not None and Ts is not None:
        check_same_ts(dt, Ts)
    ts = dt if dt is not None else float(Ts)
    resp = getattr(obj, "frdata", None)
    if resp is None:
        resp = obj.fresp
    resp = np.asarray(resp)
    if resp.ndim == 1:
        resp = resp[None, None, :]
    omega = np.asarray(obj.omega, dtype=float)
    w = omega * ts
    if np.any(w > np.pi * (1 + 1e-12)):
        raise ShapeError(
            f"FrequencyResponseData has frequencies up to {omega.max():.6g} rad/s, above the "
            f"Nyquist frequency {np.pi / ts:.6g} rad/s of Ts = {ts:g} s")
    return FRF(np.minimum(w, np.pi), np.moveaxis(resp, -1, 0), ts)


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

    Examples
    --------
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> P = StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3)   # 0.5 / (z - 0.5): DC gain 1
    >>> w, data, Ts = response_on(P, [0.0, 1.0])
    >>> data.shape, complex(data[0, 0, 0]), Ts
    ((2, 1, 1), (1+0j), 0.001)
    """
    if is_frd(obj):
        obj = as_frf(obj, Ts)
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
