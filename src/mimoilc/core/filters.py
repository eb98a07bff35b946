"""Non-causal ILC filters on finite trials: preview filters ``L`` and zero-phase filters ``Q``.

Both are applied between trials to stored signals (E2; theory pages: The ILC loop):

* :class:`PreviewFilter` ``L(z) = z^p Lbar(z)`` with a causal, proper ``Lbar`` and integer preview
  ``p >= 0``. Applied to a trial: run ``Lbar`` from zero state, then shift the output ``p``
  samples earlier; the last ``p`` samples, for which the future input is unknown, are padded with
  **zeros**.
* :class:`ZeroPhaseFilter` ``Q(z) = q_c(z) q_c(1/z) I``: a causal SISO filter ``q_c = b/a``
  applied forward, then backward over the trial (``passes="forward-backward"``, the default and
  ``scipy.signal.filtfilt``'s order), per channel, each pass from zero initial state and **without
  signal extension** (unlike ``filtfilt``'s default padding). With this edge handling the
  finite-trial operator is exactly ``T_qc^T T_qc`` (``T_qc`` the lower-triangular Toeplitz matrix
  of ``q_c``): symmetric positive semi-definite, the finite-N counterpart of
  ``Q(e^{jw}) = |q_c(e^{jw})|^2``. ``passes="backward-forward"`` gives ``T_qc T_qc^T`` instead:
  the same frequency response, the edge correction at the other end of the trial. With learning
  filters of large gain where ``Q`` is small (MIMO ZPETC for zeros near ``z = 1``, H-infinity
  filters) the order decides whether the finite-trial map converges
  (:func:`mimoilc.qtuning.limit_for_finite_trials` tries both).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mimoilc import _validate
from mimoilc.core.evaluate import unit_points
from mimoilc.core.preview import PreviewFilter  # L has its own module; importable from here too
from mimoilc.core.recursions import iir_filter, sos_filter
from mimoilc.core.sections import butter_sos, sos2tf, sos_ss, tf2ss
from mimoilc.core.systems import StateSpaceModel, check_signal
from mimoilc.errors import DesignError, NonFiniteError, OptionError, ShapeError

__all__ = ["PreviewFilter", "ZeroPhaseFilter", "DiagonalZeroPhaseFilter", "butterworth_gain"]


def butterworth_gain(order: int, cutoff, w) -> np.ndarray:
    """``|q_c(e^{jw})|^2`` of ``scipy.signal.butter(order, cutoff / pi)`` in closed form.

    The digital Butterworth is the bilinear transform of the analogue one with the cut-off
    prewarped, so ``|q_c|^2 = 1 / (1 + (tan(w/2) / tan(cutoff/2))^(2 order))``. Broadcasts over
    ``cutoff`` and ``w`` (both [rad/sample]); used to scan many cut-offs at once.

    Parameters
    ----------
    order : int
        Butterworth order.
    cutoff : array_like
        Cut-off [rad/sample].
    w : array_like
        Frequencies [rad/sample].

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import butter, freqz
    >>> w = np.array([0.0, 0.2 * np.pi, 1.0])
    >>> g = butterworth_gain(2, 0.2 * np.pi, w)   # 1 at DC, 1/2 at the cut-off
    >>> b, a = butter(2, 0.2)
    >>> bool(np.allclose(g, np.abs(freqz(b, a, w)[1]) ** 2)), float(g[1])
    (True, 0.5)
    """
    w = np.asarray(w, dtype=float)
    cutoff = np.asarray(cutoff, dtype=float)
    with np.errstate(divide="ignore", over="ignore"):
        ratio = np.tan(np.minimum(w, np.pi) / 2) / np.tan(cutoff / 2)
        return 1.0 / (1.0 + ratio ** (2 * int(order)))


def _poly_gain(c: np.ndarray, zc: np.ndarray) -> np.ndarray:
    """``|sum_k c[k] zc^k|^2`` by Horner's rule in place (the operations of
    ``numpy.polyval``), ``zc = e^{-jw}``."""
    if c.size < 2:
        return np.full(zc.size, float(c[0]) ** 2 if c.size else 0.0)
    y = np.multiply(zc, c[-1])
    for k in range(c.size - 2, 0, -1):
        y += c[k]
        y *= zc
    y += c[0]
    v = y.view(float)
    v *= v
    return v[0::2] + v[1::2]


def _poly_response(c: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``sum_k c[k] e^{-jwk}``: a polynomial in ``z^-1`` on the unit circle."""
    return np.polyval(c[::-1], np.exp(-1j * w))


@dataclass(frozen=True, eq=False)
class ZeroPhaseFilter:
    """Zero-phase robustness filter ``Q(z) = q_c(z) q_c(1/z) I_n``, ``q_c = b(z^-1)/a(z^-1)``.

    Butterworth filters (and their squares) are stored and applied as second-order sections
    (``sos``): a low cut-off puts the poles close to ``z = 1``, where the expanded polynomial
    ``a`` loses accuracy; ``b, a`` are then derived from ``sos`` for information.

    Parameters
    ----------
    b, a : array_like
        Coefficients of the causal ``q_c`` in powers of ``z^-1`` (``scipy.signal`` convention);
        ignored (pass ``None``) when ``sos`` is given.
    n_channels : int
        Size of the identity ``I_n``.
    Ts : float
        Sampling time [s].
    order, cutoff : optional
        Order and cut-off [rad/sample] of the Butterworth *prototype* when built by
        :meth:`butterworth` (informational; the filter is defined by ``sos`` or ``b, a``).
    sos : array_like, shape (n_sections, 6), optional
        Second-order sections of ``q_c`` (``scipy.signal`` convention).
    passes : {"forward-backward", "backward-forward"}
        Order of the two passes on a finite trial: trial operator ``T^T T`` or ``T T^T``.
    is_squared : bool
        True when the causal part is the *square* of the Butterworth prototype of ``order``
        and ``cutoff`` (``q_c = butter^2``, so ``Q = (q_c~ q_c)`` has magnitude ``|butter|^4``;
        :meth:`squared`, ``butterworth(..., squared=True)``). ``order`` stays the prototype's.

    Examples
    --------
    >>> import numpy as np
    >>> Q = ZeroPhaseFilter.butterworth(2, n_channels=2, Ts=1e-3, cutoff_hz=25.0)
    >>> H = Q.freqresp([0.0, Q.cutoff])   # zero phase: real, 1 at DC, 1/2 at the cut-off
    >>> H.shape, bool(np.allclose(H[:, 0, 0], [1.0, 0.5])), bool(np.allclose(H[:, 0, 1], 0))
    ((2, 2, 2), True, True)
    """

    b: np.ndarray
    a: np.ndarray
    n_channels: int
    Ts: float
    order: int | None = None
    cutoff: float | None = None
    sos: np.ndarray | None = None
    passes: str = "forward-backward"
    is_squared: bool = False

    def __post_init__(self) -> None:
        if self.sos is not None:
            sos = np.atleast_2d(np.asarray(self.sos, dtype=float))
            if sos.ndim != 2 or sos.shape[1] != 6:
                raise ShapeError(f"sos must be shaped (n_sections, 6), got {sos.shape}")
            if not np.all(np.isfinite(sos)):
                raise NonFiniteError("filter coefficients contain NaN or inf")
            poles = np.concatenate([np.roots(sec[3:]) for sec in sos])
            if poles.size and np.max(np.abs(poles)) >= 1.0:
                raise DesignError("q_c must be stable (poles inside the unit circle)")
            sos = sos.copy()
            sos.setflags(write=False)
            object.__setattr__(self, "sos", sos)
            b, a = sos2tf(sos)
            object.__setattr__(self, "b", b)
            object.__setattr__(self, "a", a)
        b = np.atleast_1d(np.asarray(self.b, dtype=float))
        a = np.atleast_1d(np.asarray(self.a, dtype=float))
        if not (np.all(np.isfinite(b)) and np.all(np.isfinite(a))):
            raise NonFiniteError("filter coefficients contain NaN or inf")
        if a[0] == 0:
            raise ShapeError("a[0] must be nonzero")
        if self.sos is None and a.size > 1 and np.any(np.abs(np.roots(a)) >= 1.0):
            raise DesignError("q_c must be stable (roots of a inside the unit circle)")
        b, a = b / a[0], a / a[0]
        b.setflags(write=False)
        a.setflags(write=False)
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "a", a)
        if self.n_channels < 1:
            raise ShapeError("n_channels must be >= 1")
        object.__setattr__(self, "n_channels", int(self.n_channels))
        if self.passes not in ("forward-backward", "backward-forward"):
            raise ShapeError(
                f"passes must be 'forward-backward' or 'backward-forward', got {self.passes!r}"
            )
        StateSpaceModel.gain(1.0, self.Ts)  # validates Ts

    # --------------------------------------------------------- constructors
    @staticmethod
    def butterworth(order: int, cutoff: float | None = None, n_channels: int | None = None,
                    Ts: float | None = None, passes: str = "forward-backward",
                    squared: bool = False, *, cutoff_hz: float | None = None) -> ZeroPhaseFilter:
        """Butterworth ``q_c = scipy.signal.butter(order, cutoff / pi)``.

        Parameters
        ----------
        order : int
            Order of the causal ``q_c`` (``>= 1``); ``Q`` has magnitude ``|q_c|^2`` and so is
            -6 dB at the cut-off.
        cutoff : float
            Cut-off of ``q_c`` [rad/sample], in ``(0, pi)``; give it or ``cutoff_hz``.
        n_channels : int
            Size of the identity (required).
        Ts : float
            Sampling time [s] (required).
        passes : {"forward-backward", "backward-forward"}
            Order of the passes on a finite trial (see the class).
        squared : bool
            Use the square of the prototype as the causal part (``Q = (q_c~ q_c)^2``); the
            returned filter keeps ``order`` and ``cutoff`` of the prototype and says
            ``is_squared``, so that it can be rebuilt exactly from these four properties.
        cutoff_hz : float, optional
            The cut-off in Hz instead (``cutoff = 2 pi cutoff_hz Ts``), below ``1 / (2 Ts)``.

        Raises
        ------
        OptionError
            Bad order or cut-off (also one so low that the sections' DC gain is off 1 by more
            than 1e-6 in double precision: about 1e-5 rad/sample), both or neither of
            ``cutoff`` and ``cutoff_hz``, or ``n_channels`` / ``Ts`` missing.

        Examples
        --------
        >>> Q = ZeroPhaseFilter.butterworth(2, n_channels=2, Ts=1e-3, cutoff_hz=25.0)
        >>> round(Q.cutoff, 6), round(Q.cutoff_hz, 6)
        (0.15708, 25.0)
        """
        if n_channels is None or Ts is None:
            raise OptionError("ZeroPhaseFilter.butterworth needs n_channels and Ts")
        if (cutoff is None) == (cutoff_hz is None):
            raise OptionError("give the Butterworth cut-off as cutoff [rad/sample] or cutoff_hz "
                              f"[Hz], exactly one of them (got {cutoff!r}, {cutoff_hz!r})")
        if cutoff is None:
            cutoff = 2 * np.pi * _validate.positive(cutoff_hz, "cutoff_hz") * \
                _validate.positive(Ts, "Ts")
        order = _validate.integer(order, "Butterworth order", minimum=1)
        cutoff = _validate.positive(cutoff, "cutoff")
        if not cutoff < np.pi:
            raise OptionError(f"cut-off must be in (0, pi) rad/sample (below the Nyquist "
                              f"frequency), got {cutoff!r}")
        sos = butter_sos(int(order), cutoff / np.pi)  # = scipy.signal.butter(..., output="sos")
        with np.errstate(divide="ignore", invalid="ignore"):  # poles rounded onto z = 1
            dc = float(np.prod(sos[:, :3].sum(axis=1) / sos[:, 3:].sum(axis=1)))
        if not abs(dc - 1.0) <= 1e-6:  # the sections cannot hold poles this close to z = 1
            raise OptionError(f"cut-off {cutoff:.3g} rad/sample is too low for a Butterworth Q "
                              f"of order {order} in double precision (its DC gain computes as "
                              f"{dc:.7g}, not 1); use a cut-off of at least about 1e-4 "
                              "rad/sample (or sample the signals more slowly)")
        if squared:
            sos = np.vstack([sos, sos])
        return ZeroPhaseFilter(None, None, n_channels, Ts, int(order), float(cutoff), sos, passes,
                               bool(squared))

    @staticmethod
    def identity(n_channels: int, Ts: float) -> ZeroPhaseFilter:
        """``Q = I``."""
        return ZeroPhaseFilter([1.0], [1.0], n_channels, Ts, 0, np.pi)

    def squared(self) -> ZeroPhaseFilter:
        """``Q^2``: the causal part ``q_c^2`` (used by the source for the MIMO design, ``Q = q^2 I``).

        The result keeps the prototype's ``order`` and ``cutoff`` and has ``is_squared`` set
        (squaring a squared filter gives a filter described by its coefficients only).
        """
        again = self.is_squared
        order = None if again else self.order
        cutoff = None if again else self.cutoff
        if self.sos is not None:
            return ZeroPhaseFilter(None, None, self.n_channels, self.Ts, order, cutoff,
                                   np.vstack([self.sos, self.sos]), self.passes, not again)
        return ZeroPhaseFilter(np.convolve(self.b, self.b), np.convolve(self.a, self.a),
                               self.n_channels, self.Ts, order, cutoff, None, self.passes,
                               not again)

    def with_passes(self, passes: str) -> ZeroPhaseFilter:
        """The same ``Q`` with the other (or a given) order of the two passes."""
        return ZeroPhaseFilter(None if self.sos is not None else self.b,
                               None if self.sos is not None else self.a, self.n_channels,
                               self.Ts, self.order, self.cutoff, self.sos, passes, self.is_squared)

    @property
    def cutoff_hz(self) -> float | None:
        """Cut-off [Hz], ``cutoff / (2 pi Ts)``."""
        return None if self.cutoff is None else self.cutoff / (2 * np.pi * self.Ts)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.n_channels, self.n_channels)

    # --------------------------------------------------------- responses
    def scalar_response(self, w) -> np.ndarray:
        """``|q_c(e^{jw})|^2`` (real, non-negative), shape ``(n_freq,)``."""
        return self.gain_on_circle(unit_points(np.atleast_1d(np.asarray(w, dtype=float))))

    def gain_on_circle(self, z) -> np.ndarray:
        """``|q_c(z)|^2`` at points ``z = e^{jw}`` of the unit circle, shape ``(n,)``.

        Each second-order section (or the polynomials ``b, a``) is evaluated in ``conj(z) =
        z^-1`` by Horner's rule in place (the operations of ``numpy.polyval``); the squared
        magnitudes are divided, no complex division.

        Parameters
        ----------
        z : ndarray of complex, shape (n,)
            Points with ``|z| = 1`` (e.g. :func:`mimoilc.core.evaluate.unit_points`).

        Returns
        -------
        ndarray of float, shape (n,)

        Examples
        --------
        >>> import numpy as np
        >>> Q = ZeroPhaseFilter.butterworth(3, 0.4, 1, 1.0)
        >>> w = np.array([0.0, 0.4, 2.0])
        >>> import scipy.signal
        >>> ref = np.abs(scipy.signal.sosfreqz(Q.sos, w)[1]) ** 2
        >>> bool(np.allclose(Q.gain_on_circle(np.exp(1j * w)), ref, rtol=1e-12, atol=0))
        True
        """
        zc = np.conj(np.asarray(z, dtype=complex).ravel())
        if self.sos is None:
            return _poly_gain(self.b, zc) / _poly_gain(self.a, zc)
        out = np.ones(zc.size)
        for sec in self.sos:
            out *= _poly_gain(np.trim_zeros(sec[:3], "b"), zc)
            out /= _poly_gain(np.trim_zeros(sec[3:], "b"), zc)
        return out

    def causal_response(self, w) -> np.ndarray:
        """``q_c(e^{jw})`` (complex), shape ``(n_freq,)``."""
        w = np.atleast_1d(np.asarray(w, dtype=float))
        if self.sos is not None:
            out = np.ones(w.size, dtype=complex)
            for sec in self.sos:
                out *= _poly_response(sec[:3], w) / _poly_response(sec[3:], w)
            return out
        return _poly_response(self.b, w) / _poly_response(self.a, w)

    def freqresp(self, w) -> np.ndarray:
        """``Q(e^{jw}) = |q_c|^2 I``, shape ``(n_freq, n, n)`` (real-valued complex array)."""
        return self.scalar_response(w)[:, None, None] * np.eye(self.n_channels)

    def apply(self, x) -> np.ndarray:
        """Forward-backward (or backward-forward) filtering of every channel, zero initial
        states, no extension.

        Parameters
        ----------
        x : array_like, shape (N, n_channels)

        Returns
        -------
        ndarray, shape (N, n_channels)
        """
        x = check_signal(x, self.n_channels, "signal")
        if self.b.size == 1 and self.a.size == 1:
            return x * self.b[0] ** 2
        if self.passes == "backward-forward":
            return self.causal_filter(self._backward(x))
        return self._backward(self.causal_filter(x))

    def causal_filter(self, x: np.ndarray) -> np.ndarray:
        """One forward pass of ``q_c`` from zero state along axis 0 (second-order sections).

        Each section (or ``b, a``) is a banded triangular solve (:mod:`mimoilc.core.recursions`),
        equal to ``scipy.signal.sosfilt``/``lfilter`` to rounding.
        """
        if self.sos is not None:
            return sos_filter(self.sos, x, axis=0)
        return iir_filter(self.b, self.a, x, axis=0)

    def _backward(self, y: np.ndarray) -> np.ndarray:
        return self.causal_filter(y[::-1])[::-1]

    def to_model(self) -> StateSpaceModel:
        """The causal ``q_c I`` as a state-space model (the weight ``W`` of E11 is ``q_c^2 I``).

        Second-order sections are realised one by one and connected in series
        (:func:`mimoilc.core.sections.sos_ss`); ``b, a`` by the controllable canonical form,
        made minimal.
        """
        if self.sos is not None:
            siso = StateSpaceModel(*sos_ss(self.sos), self.Ts)
        elif self.a.size == 1 and self.b.size == 1:
            siso = StateSpaceModel.gain(self.b[0] / self.a[0], self.Ts)
        else:
            n = max(self.a.size, self.b.size)
            siso = StateSpaceModel(*tf2ss(np.r_[self.b, np.zeros(n - self.b.size)],
                                          np.r_[self.a, np.zeros(n - self.a.size)]),
                                   self.Ts).minimal()
        out = siso
        for _ in range(self.n_channels - 1):
            out = out.append(siso)
        return out


@dataclass(frozen=True, eq=False)
class DiagonalZeroPhaseFilter:
    """Diagonal zero-phase filter ``Q = diag(q_1~ q_1, ..., q_n~ q_n)``.

    One SISO :class:`ZeroPhaseFilter` per channel (for instance one Butterworth order and
    cut-off per channel). It has the interface of :class:`ZeroPhaseFilter` that the trial simulation, the
    criteria E3/E6/E7 and the lifted operators use; E8 and Q tuning need a scalar ``Q = q I``.

    Parameters
    ----------
    channels : tuple of ZeroPhaseFilter
        One single-channel filter per channel, same ``Ts`` and ``passes``.

    Examples
    --------
    >>> import numpy as np
    >>> Q = DiagonalZeroPhaseFilter.butterworth([2, 4], [0.3, 0.6], Ts=1e-3)
    >>> H = Q.freqresp([0.0, 0.3, 0.6])   # each channel: 1 at DC, 1/2 at its own cut-off
    >>> H.shape, bool(np.allclose(H[:, 0, 0], [1.0, 0.5, butterworth_gain(2, 0.3, 0.6)]))
    ((3, 2, 2), True)
    >>> bool(np.allclose(H[:, 1, 1], [1.0, butterworth_gain(4, 0.6, 0.3), 0.5]))
    True
    """

    channels: tuple

    def __post_init__(self) -> None:
        ch = tuple(self.channels)
        if not ch or not all(isinstance(c, ZeroPhaseFilter) and c.n_channels == 1 for c in ch):
            raise ShapeError("a diagonal Q needs one single-channel ZeroPhaseFilter per channel")
        if len({c.Ts for c in ch}) != 1 or len({c.passes for c in ch}) != 1:
            raise ShapeError("the channels of a diagonal Q must share Ts and the pass order")
        object.__setattr__(self, "channels", ch)

    @staticmethod
    def butterworth(orders, cutoffs, Ts: float, passes: str = "forward-backward",
                    squared: bool = False) -> DiagonalZeroPhaseFilter:
        """One Butterworth prototype per channel (``orders[i]``, ``cutoffs[i]`` [rad/sample])."""
        orders, cutoffs = list(np.atleast_1d(orders)), list(np.atleast_1d(cutoffs))
        if len(orders) != len(cutoffs):
            raise ShapeError(f"{len(orders)} orders for {len(cutoffs)} cut-offs")
        return DiagonalZeroPhaseFilter(tuple(
            ZeroPhaseFilter.butterworth(o, c, 1, Ts, passes, squared)
            for o, c in zip(orders, cutoffs, strict=True)))

    @property
    def n_channels(self) -> int:
        return len(self.channels)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.n_channels, self.n_channels)

    @property
    def Ts(self) -> float:
        return self.channels[0].Ts

    @property
    def passes(self) -> str:
        return self.channels[0].passes

    @property
    def is_squared(self) -> bool:
        return all(c.is_squared for c in self.channels)

    def with_passes(self, passes: str) -> DiagonalZeroPhaseFilter:
        """The same ``Q`` with the given order of the two passes."""
        return DiagonalZeroPhaseFilter(tuple(c.with_passes(passes) for c in self.channels))

    def freqresp(self, w) -> np.ndarray:
        """``diag(|q_i|^2)``, shape ``(n_freq, n, n)``."""
        g = np.stack([c.scalar_response(w) for c in self.channels], axis=1)
        return g[:, :, None] * np.eye(self.n_channels)

    def apply(self, x) -> np.ndarray:
        """Each channel through its own zero-phase filter (see :meth:`ZeroPhaseFilter.apply`)."""
        x = check_signal(x, self.n_channels, "signal")
        return np.concatenate([c.apply(x[:, i:i + 1]) for i, c in enumerate(self.channels)],
                              axis=1)
