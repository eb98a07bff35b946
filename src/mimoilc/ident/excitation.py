"""Periodic excitation for FRF measurements: random-phase and Schroeder multisines.

A multisine of period ``N`` samples puts power on DFT lines ``k`` (frequency ``k / (N Ts)`` Hz)
only, so that after the transient every period of the response is the same up to noise and the
FRF follows per line from one DFT per period (:func:`mimoilc.ident.estimate_frf`). For ``q``
inputs, ``n_exp >= q`` experiments are made whose line spectra are ``U(k) = D(k) T`` with ``D(k)``
the per-channel multisine coefficients and ``T`` (``q x n_exp``) a matrix with orthogonal rows,
``T T^H = n_exp I``: Hadamard signs when a Hadamard matrix of size ``n_exp`` exists (powers of 2,
:func:`scipy.linalg.hadamard`), else DFT phases ``T[c, e] = exp(-2 pi j c e / n_exp)``. ``U(k)``
is then as well conditioned as the amplitudes allow (``cond U(k) = max A / min A``).

Lines can be left unexcited on purpose inside the band (``detection_every``): the output there is
noise plus whatever nonlinearity or non-periodic disturbance puts there, which the estimator
reports.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from mimoilc import _validate
from mimoilc.errors import OptionError, ShapeError

__all__ = ["Excitation", "multisine", "orthogonal_matrix", "excited_lines"]


def orthogonal_matrix(q: int, n_exp: int) -> tuple[np.ndarray, str]:
    """``T`` (``q x n_exp``) with orthogonal rows of unit-modulus entries, and its kind.

    Hadamard signs (real, ``+-1``) when ``n_exp`` is a power of 2, DFT phases otherwise.

    Parameters
    ----------
    q : int
        Inputs (rows).
    n_exp : int
        Experiments (columns), ``>= q``.

    Returns
    -------
    T : ndarray, shape (q, n_exp)
    kind : {"hadamard", "dft"}

    Examples
    --------
    >>> T, kind = orthogonal_matrix(2, 2)
    >>> kind, T.tolist()
    ('hadamard', [[1.0, 1.0], [1.0, -1.0]])
    """
    q = _validate.integer(q, "channels", minimum=1)
    n_exp = _validate.integer(n_exp, "experiments", minimum=1)
    if n_exp < q:
        raise OptionError(f"{q} inputs need at least {q} experiments, got {n_exp}")
    if n_exp & (n_exp - 1) == 0:
        return scipy.linalg.hadamard(n_exp).astype(float)[:q], "hadamard"
    c, e = np.meshgrid(np.arange(q), np.arange(n_exp), indexing="ij")
    return np.exp(-2j * np.pi * c * e / n_exp), "dft"


def excited_lines(period: int, Ts: float, band: tuple[float, float] | None = None,
                  detection_every: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """DFT lines of a period of ``period`` samples inside ``band`` [Hz].

    Lines ``1 <= k < period / 2`` (DC and Nyquist are never excited: the DC line carries
    offsets and drift, the Nyquist line has no phase). With ``detection_every = m`` every
    ``m``-th line of the band (the 2nd, ``m+2``-th, ...) is left out (returned as the second
    array).

    Parameters
    ----------
    period : int
        Period [samples].
    Ts : float
        Sampling time [s].
    band : (float, float), optional
        ``(f1, f2)`` [Hz]; default from the first line to Nyquist.
    detection_every : int, optional
        Leave every ``m``-th line unexcited.

    Returns
    -------
    lines, detection : ndarray of int
        Excited lines and lines deliberately left unexcited inside the band.

    Raises
    ------
    OptionError
        A band outside ``[0, 1 / (2 Ts)]``, reversed, or holding no line.

    Examples
    --------
    A 16-sample period at 1 kHz has lines every 62.5 Hz:

    >>> lines, det = excited_lines(16, 1e-3, (100.0, 300.0))
    >>> lines.tolist(), det.tolist()
    ([2, 3, 4], [])
    >>> [a.tolist() for a in excited_lines(16, 1.0, detection_every=2)]
    [[1, 3, 5, 7], [2, 4, 6]]

    A reversed band is refused:

    >>> from mimoilc.errors import MimoIlcError, OptionError
    >>> try:
    ...     excited_lines(16, 1e-3, (300.0, 100.0))
    ... except OptionError as exc:
    ...     print(exc, isinstance(exc, MimoIlcError))
    band must have f1 < f2, got 300 >= 100 Hz True
    """
    period = _validate.integer(period, "period", minimum=4)
    Ts = _validate.positive(Ts, "Ts")
    f_nyq = 1.0 / (2 * Ts)
    df = 1.0 / (period * Ts)
    if band is None:
        f1, f2 = df, f_nyq
    else:
        if len(band) != 2:
            raise OptionError(f"band must be (f1, f2) in Hz, got {band!r}")
        f1 = _validate.nonnegative(band[0], "band f1")
        f2 = _validate.positive(band[1], "band f2")
        if not f1 < f2:
            raise OptionError(f"band must have f1 < f2, got {f1:g} >= {f2:g} Hz")
        if f2 > f_nyq * (1 + 1e-12):
            raise OptionError(f"band upper edge {f2:g} Hz is above Nyquist {f_nyq:g} Hz")
    k = np.arange(1, (period + 1) // 2)  # k < N/2
    k = k[(k * df >= f1 * (1 - 1e-12)) & (k * df <= f2 * (1 + 1e-12))]
    det = np.zeros(0, dtype=int)
    if detection_every is not None:
        m = _validate.integer(detection_every, "detection_every", minimum=2)
        mask = (np.arange(k.size) % m) == 1
        det, k = k[mask], k[~mask]
    if k.size == 0:
        raise OptionError(f"no DFT line of a {period}-sample period ({df:g} Hz spacing) lies in "
                          f"the band [{f1:g}, {f2:g}] Hz")
    return k.astype(int), det.astype(int)


@dataclass(frozen=True, eq=False)
class Excitation:
    """Periodic multisine experiments (see :func:`multisine`).

    Attributes
    ----------
    u : ndarray, shape (n_exp, n_periods * period, q)
        The input signals, one per experiment.
    lines : ndarray of int, shape (n_lines,)
        Excited DFT lines ``k`` (frequency ``k / (period Ts)`` Hz).
    detection_lines : ndarray of int
        Lines inside the band left unexcited on purpose.
    spectrum : ndarray, shape (n_lines, q, n_exp)
        ``U(k)``: the DFT of one period of each experiment on the excited lines.
    T : ndarray, shape (q, n_exp)
        The orthogonal matrix across experiments; ``T_kind`` is ``"hadamard"`` or ``"dft"``.
    period, n_periods : int
    Ts : float
    T_kind : str
        ``"hadamard"`` or ``"dft"``.
    kind : str
        ``"random"`` or ``"schroeder"``.
    rms : ndarray, shape (q,)
        RMS value of each channel (every experiment has the same).

    Examples
    --------
    >>> ex = multisine(1e-3, 1, 64, 4, band=(20.0, 400.0))
    >>> ex.u.shape, ex.T_kind, bool(np.allclose(ex.freq_hz, ex.lines / (64 * 1e-3)))
    ((1, 256, 1), 'hadamard', True)
    >>> bool(np.allclose(np.sqrt(np.mean(ex.u[0] ** 2, axis=0)), ex.rms))
    True
    """

    u: np.ndarray
    lines: np.ndarray
    detection_lines: np.ndarray
    spectrum: np.ndarray
    T: np.ndarray
    T_kind: str
    period: int
    n_periods: int
    Ts: float
    kind: str
    rms: np.ndarray

    @property
    def freq_hz(self) -> np.ndarray:
        """Excited frequencies [Hz]."""
        return self.lines / (self.period * self.Ts)

    @property
    def w(self) -> np.ndarray:
        """Excited frequencies [rad/sample]."""
        return 2 * np.pi * self.lines / self.period

    def describe(self) -> dict:
        """JSON-ready summary: lines, frequencies, experiments and amplitudes."""
        return {"Ts": self.Ts, "period": self.period, "n_periods": self.n_periods,
                "kind": self.kind, "orthogonal": self.T_kind,
                "n_experiments": int(self.u.shape[0]), "channels": int(self.u.shape[2]),
                "rms": [float(a) for a in self.rms],
                "lines": [int(k) for k in self.lines],
                "freq_hz": [float(f) for f in self.freq_hz],
                "detection_lines": [int(k) for k in self.detection_lines],
                "detection_freq_hz": [float(k / (self.period * self.Ts))
                                      for k in self.detection_lines]}


def multisine(Ts: float, channels: int, period: int, n_periods: int, *,
              band: tuple[float, float] | None = None, amplitude=1.0, kind: str = "random",
              n_experiments: int | None = None, detection_every: int | None = None,
              seed: int | None = 0) -> Excitation:
    """Orthogonal multisine experiments for a ``q``-input FRF measurement.

    Parameters
    ----------
    Ts : float
        Sampling time [s].
    channels : int
        ``q``, number of inputs.
    period : int
        Period ``N`` [samples]; line spacing ``1 / (N Ts)`` Hz.
    n_periods : int
        Periods per experiment (include the transient periods the estimator will drop).
    band : (float, float), optional
        Excited band [Hz]; default from the first line to Nyquist.
    amplitude : float or sequence of float
        RMS value per channel (one value for all, or ``q`` values), in the input's unit.
    kind : {"random", "schroeder"}
        Random phases (uniform, ``seed``) or Schroeder phases ``-pi k (k - 1) / K`` (low
        crest factor, deterministic); flat amplitude over the lines in both cases.
    n_experiments : int, optional
        ``>= q``; default ``q``.
    detection_every : int, optional
        Leave every ``m``-th line of the band unexcited (see :func:`excited_lines`).
    seed : int, optional
        Seed of the random phases.

    Returns
    -------
    Excitation

    Raises
    ------
    OptionError
        Bad sizes, band, amplitude or kind.

    Examples
    --------
    >>> ex = multisine(1e-3, 2, 1000, 3, band=(1.0, 100.0))
    >>> ex.u.shape, ex.lines[:3].tolist(), ex.T_kind
    ((2, 3000, 2), [1, 2, 3], 'hadamard')
    >>> bool(np.allclose(np.sqrt(np.mean(ex.u[0] ** 2, axis=0)), 1.0))
    True
    """
    q = _validate.integer(channels, "channels", minimum=1)
    period = _validate.integer(period, "period", minimum=4)
    n_periods = _validate.integer(n_periods, "periods", minimum=1)
    kind = _validate.choice(kind, ("random", "schroeder"), "kind")
    n_exp = q if n_experiments is None else _validate.integer(n_experiments, "experiments",
                                                              minimum=1)
    _validate.require_memory(8.0 * n_exp * n_periods * period * q, "the excitation signals")
    amp = np.atleast_1d(_validate.finite_array(amplitude, "amplitude"))
    if amp.ndim != 1 or amp.size not in (1, q):
        raise ShapeError(f"amplitude needs 1 or {q} values, got {amp.size}")
    if np.any(amp <= 0):
        raise OptionError("amplitude (RMS per channel) must be > 0")
    amp = np.broadcast_to(amp, (q,)).astype(float)
    lines, det = excited_lines(period, Ts, band, detection_every)
    T, T_kind = orthogonal_matrix(q, n_exp)
    K = lines.size
    if kind == "schroeder":
        idx = np.arange(1, K + 1)
        base = np.exp(-1j * np.pi * idx * (idx - 1) / K)
        phases = np.broadcast_to(base, (q, K)).copy()
    else:
        rng = np.random.default_rng(seed)
        phases = np.exp(2j * np.pi * rng.random((q, K)))
    # one-sided line coefficients X_k of a period; x[n] = (1/N) sum_k X_k e^{2 pi j k n / N}
    # (both halves): RMS^2 = (2 / N^2) sum_k |X_k|^2 for lines 0 < k < N/2
    mag = amp * period / np.sqrt(2.0 * K)                          # (q,)
    D = mag[:, None] * phases                                      # (q, K)
    spectrum = D.T[:, :, None] * T[None, :, :]                     # (K, q, n_exp)
    X = np.zeros((n_exp, period // 2 + 1, q), dtype=complex)
    X[:, lines, :] = np.transpose(spectrum, (2, 0, 1))
    one = np.fft.irfft(X, n=period, axis=1)                        # (n_exp, N, q)
    u = np.tile(one, (1, n_periods, 1))
    rms = np.sqrt(np.mean(one[0] ** 2, axis=0))
    return Excitation(u, lines, det, spectrum, T, T_kind, period, n_periods, float(Ts), kind,
                      rms)
