"""Trial-varying disturbances and measurement noise at the error level, and the error floor
they leave under learning (theory pages: Measurements, uncertainty and noise).

Model: in trial ``j`` the true error is ``e_j = S r - SP f_j + d_j`` and the law learns from the
measured ``e_j + v_j``; ``d_j`` (a trial-varying part of the true error, e.g. a load disturbance
through ``S`` or ``SP``) and ``v_j`` (measurement noise) are stationary, zero-mean, Gaussian and
independent between trials and of each other. Each is a :class:`NoiseSource`: white with a
standard deviation per channel, or that white noise through a stable shaping filter ``H``.
:class:`TrialNoise` draws ``(v_j, d_j)`` reproducibly: trial ``j`` of seed ``s`` always gets
the same samples (``numpy.random.SeedSequence([s, j])``), whatever was drawn before.

Spectra are two-sided DTFTs of the autocovariance, ``Phi(w) = sum_k R(k) e^{-jwk}``
[unit^2 per rad/sample, with ``var = (1/pi) int_0^pi Phi dw`` for a real signal]; white noise of
standard deviation ``s`` has ``Phi = s^2``, and ``E |X(w_k)|^2 / N -> Phi(w_k)`` for the DFT
``X`` of ``N`` samples (the periodogram).

Prediction for the LTI law (per frequency, long trials; ``A = Q (I - L SP)``, ``B = Q L``):
``f_{j+1} = A f_j + B (S r + v_j + d_j)``, so the noise part of ``f`` has the stationary
covariance ``Phi_f = A Phi_f A^H + B (Phi_v + Phi_d) B^H`` (a Stein equation, solved per
frequency: ``vec(Phi_f) = (I - A (x) conj(A))^-1 vec(B Phi_n B^H)``), provided the spectral radius
of ``A(w)`` is below 1. Since ``d_j`` is independent of ``f_j`` (which depends on ``d_0 ..
d_{j-1}``), the noise part of the true error has ``Phi_e = SP Phi_f SP^H + Phi_d`` and the
measured one ``Phi_e + Phi_v``. Without learning it is ``Phi_d`` (measured: ``Phi_d + Phi_v``):
learning never lowers the noise part, it adds ``SP Phi_f SP^H``, most where ``|A|`` is close to 1
and ``|B|`` is large. The mean converges separately to the noise-free fixed point.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mimoilc import _validate
from mimoilc.analysis.spectra import band_edges, periodogram  # importable from here too
from mimoilc.core.systems import StateSpaceModel, as_model
from mimoilc.errors import OptionError, ShapeError

__all__ = ["NoiseSource", "TrialNoise", "white_noise", "coloured_noise", "NoiseFloor",
           "stationary_floor", "lti_maps", "periodogram", "band_edges", "noise_from_options"]


@dataclass(frozen=True, eq=False)
class NoiseSource:
    """Stationary Gaussian noise on ``p`` error channels: ``H w`` with ``w`` white.

    Parameters
    ----------
    std : ndarray, shape (m,)
        Standard deviation of each white input channel [error unit, or the filter's input unit].
    shaping : StateSpaceModel, optional
        Stable ``H`` (``p x m``) that colours the white noise (e.g. ``S`` or ``SP`` of the loop
        for a disturbance entering at the plant output or input); ``None``: white, ``p = m``.

    Examples
    --------
    >>> src = NoiseSource(np.array([0.1, 0.2]))
    >>> src.n_channels, src.spectrum([0.0]).real.round(12).tolist()
    (2, [[[0.01, 0.0], [0.0, 0.04]]])

    A negative standard deviation is refused:

    >>> from mimoilc.errors import MimoIlcError, OptionError
    >>> try:
    ...     NoiseSource(np.array([-1.0]))
    ... except OptionError as exc:
    ...     print(exc, isinstance(exc, MimoIlcError))
    noise std must be >= 0, got [-1.0] True
    """

    std: np.ndarray
    shaping: StateSpaceModel | None = None

    def __post_init__(self) -> None:
        s = np.atleast_1d(_validate.finite_array(self.std, "noise std")).ravel()
        if np.any(s < 0):
            raise OptionError(f"noise std must be >= 0, got {s.tolist()}")
        if self.shaping is not None:
            h = as_model(self.shaping)
            _validate.require_stable(h, "noise shaping filter")
            if s.size == 1:
                s = np.full(h.n_inputs, s[0])
            if s.size != h.n_inputs:
                raise ShapeError(f"noise std has {s.size} values for a filter with "
                                 f"{h.n_inputs} inputs")
            object.__setattr__(self, "shaping", h)
        object.__setattr__(self, "std", s)

    @property
    def n_channels(self) -> int:
        """``p``, error channels."""
        return self.std.size if self.shaping is None else self.shaping.n_outputs

    def spectrum(self, w: np.ndarray) -> np.ndarray:
        """``Phi(w) = H diag(std^2) H^H``, shape ``(n_freq, p, p)`` (complex Hermitian)."""
        w = np.atleast_1d(np.asarray(w, float))
        if self.shaping is None:
            return np.broadcast_to(np.diag(self.std ** 2).astype(complex),
                                   (w.size, self.n_channels, self.n_channels)).copy()
        H = self.shaping.freqresp(w)
        return np.einsum("kpm,m,kqm->kpq", H, self.std ** 2, H.conj())

    def burn_in(self) -> int:
        """Samples simulated and dropped before a trial so that coloured noise is stationary."""
        if self.shaping is None or self.shaping.n_states == 0:
            return 0
        rho = self.shaping.spectral_radius()
        return int(min(max(np.ceil(np.log(1e-10) / np.log(max(rho, 1e-3))), 1), 10**6))

    def sample(self, rng: np.random.Generator, n_samples: int) -> np.ndarray:
        """One realisation of ``n_samples`` samples, shape ``(N, p)``, stationary from sample 0."""
        if self.shaping is None:
            return rng.standard_normal((n_samples, self.n_channels)) * self.std
        nb = self.burn_in()
        _validate.require_memory(8.0 * (n_samples + nb) * (self.std.size + self.n_channels),
                                 "noise samples")
        white = rng.standard_normal((n_samples + nb, self.std.size)) * self.std
        return self.shaping.simulate(white)[nb:]


def white_noise(std: Any, n_channels: int | None = None) -> NoiseSource:
    """White noise with standard deviation ``std`` (scalar or one per channel).

    Parameters
    ----------
    std : float or sequence
        Standard deviation per channel [error unit].
    n_channels : int, optional
        Number of channels (a scalar ``std`` is repeated).

    Returns
    -------
    NoiseSource

    Examples
    --------
    >>> white_noise(1e-6, 2).spectrum([0.0, 1.0]).shape
    (2, 2, 2)
    """
    s = np.atleast_1d(np.asarray(std, dtype=float)).ravel()
    if n_channels is not None:
        n = _validate.integer(n_channels, "n_channels", minimum=1)
        if s.size == 1:
            s = np.full(n, s[0])
        elif s.size != n:
            raise ShapeError(f"{s.size} noise std values for {n} channels")
    return NoiseSource(s)


def coloured_noise(shaping: Any, std: Any = 1.0) -> NoiseSource:
    """White noise of ``std`` (per input of ``shaping``) through the stable filter ``shaping``.

    Parameters
    ----------
    shaping : StateSpaceModel
        Stable ``H`` (p x m), e.g. ``S`` (output load) or ``SP`` (input load) of the loop.
    std : float or sequence of m floats
        Standard deviation of the white input(s).

    Returns
    -------
    NoiseSource

    Examples
    --------
    ``H = 0.5 / (z - 0.5)`` has ``H(1) = 1``, so the spectrum at DC is ``std^2``:

    >>> from mimoilc import StateSpaceModel
    >>> c = coloured_noise(StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0), 2.0)
    >>> c.n_channels, round(float(c.spectrum([0.0])[0, 0, 0].real), 12)
    (1, 4.0)
    """
    return NoiseSource(np.atleast_1d(np.asarray(std, float)), as_model(shaping))


@dataclass(frozen=True, eq=False)
class TrialNoise:
    """Measurement noise ``v_j`` and trial-varying disturbance ``d_j`` with a seed.

    Parameters
    ----------
    measurement, disturbance : NoiseSource, optional
        ``v`` and ``d``; ``None`` means zero.
    seed : int
        Trial ``j`` uses ``SeedSequence([seed, j])`` (spawned into one stream each for ``v`` and
        ``d``): runs are reproducible and independent repetitions use different seeds.

    Examples
    --------
    >>> tn = TrialNoise(white_noise(0.1, 1), None, seed=3)
    >>> v, d = tn.trial(5, 4, 1)
    >>> bool(np.array_equal(v, tn.trial(5, 4, 1)[0])) and not d.any()
    True
    """

    measurement: NoiseSource | None = None
    disturbance: NoiseSource | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "seed", _validate.integer(self.seed, "seed", minimum=0))

    def trial(self, j: int, n_samples: int, n_channels: int) -> tuple[np.ndarray, np.ndarray]:
        """``(v_j, d_j)``, each ``(n_samples, n_channels)``."""
        out = []
        for src, ss in zip((self.measurement, self.disturbance),
                           np.random.SeedSequence([self.seed, int(j)]).spawn(2), strict=True):
            if src is None:
                out.append(np.zeros((n_samples, n_channels)))
                continue
            if src.n_channels != n_channels:
                raise ShapeError(f"noise has {src.n_channels} channels, the error {n_channels}")
            out.append(src.sample(np.random.default_rng(ss), n_samples))
        return out[0], out[1]

    def spectra(self, w: np.ndarray, n_channels: int) -> tuple[np.ndarray, np.ndarray]:
        """``(Phi_v, Phi_d)`` on ``w``, each ``(n_freq, p, p)``."""
        w = np.atleast_1d(np.asarray(w, float))
        z = np.zeros((w.size, n_channels, n_channels), complex)
        return (z if self.measurement is None else self.measurement.spectrum(w),
                z if self.disturbance is None else self.disturbance.spectrum(w))


def noise_from_options(measurement_std: Any, disturbance_std: Any, through: str, sp: Any,
                       s: Any, seed: int) -> TrialNoise | None:
    """The :class:`TrialNoise` of the CLI options (``None`` when both standard deviations are).

    Parameters
    ----------
    measurement_std : float, sequence or None
        White measurement noise ``v`` per error channel [error unit].
    disturbance_std : float, sequence or None
        ``d``: white per error channel (``through="white"``), or a white load per input
        channel through ``SP`` (``"SP"``) or per output through ``S`` (``"S"``).
    through : {"white", "S", "SP"}
    sp, s : StateSpaceModel
        The loop's ``SP`` and ``S`` (``s`` may be ``None`` for an SP file: then ``"S"`` is
        refused).
    seed : int

    Returns
    -------
    TrialNoise or None

    Examples
    --------
    >>> from mimoilc import StateSpaceModel
    >>> sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0)
    >>> tn = noise_from_options(0.1, None, "white", sp, None, 0)
    >>> tn.measurement.std.tolist(), tn.disturbance is None
    ([0.1], True)
    >>> noise_from_options(None, None, "white", sp, None, 0) is None
    True

    A disturbance through ``S`` without ``S`` is refused:

    >>> from mimoilc.errors import MimoIlcError, OptionError
    >>> try:
    ...     noise_from_options(None, 1.0, "S", sp, None, 0)
    ... except OptionError as exc:
    ...     print(isinstance(exc, MimoIlcError))
    True
    """
    _validate.choice(through, ("white", "S", "SP"), "disturbance filter")
    sp = as_model(sp)
    p, q = sp.shape
    v = None if measurement_std is None else white_noise(measurement_std, p)
    d = None
    if disturbance_std is not None:
        if through == "white":
            d = white_noise(disturbance_std, p)
        elif through == "SP":
            d = coloured_noise(sp, np.broadcast_to(np.asarray(disturbance_std, float).ravel(),
                                                   (q,)) if np.size(disturbance_std) == 1
                               else disturbance_std)
        else:
            if s is None:
                raise OptionError("a disturbance through S needs a loop file (P and C); an SP "
                                  "file has no S")
            d = coloured_noise(s, disturbance_std)
    if v is None and d is None:
        return None
    return TrialNoise(v, d, seed)


def lti_maps(sp: Any, L: Any, Q: Any, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``A = Q (I - L SP)`` (q x q) and ``B = Q L`` (q x p) of E2 on ``w`` [rad/sample].

    Parameters
    ----------
    sp : StateSpaceModel
        (True) ``SP``, p x q.
    L : PreviewFilter
        Learning filter, q x p.
    Q : ZeroPhaseFilter or None
        Robustness filter (``None``: ``Q = I``).
    w : ndarray, shape (n_freq,)

    Returns
    -------
    A : ndarray, shape (n_freq, q, q)
    B : ndarray, shape (n_freq, q, p)

    Examples
    --------
    ``L = z`` inverts ``SP = 0.5 / (z - 0.5)`` at DC (``SP(1) = 1``), so ``A(0) = 0``:

    >>> from mimoilc import PreviewFilter, StateSpaceModel
    >>> sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0)
    >>> A, B = lti_maps(sp, PreviewFilter(StateSpaceModel.gain(1.0, 1.0), 1), None,
    ...                 np.array([0.0, 1.0]))
    >>> A.shape, B.shape, bool(abs(A[0, 0, 0]) < 1e-12)
    ((2, 1, 1), (2, 1, 1), True)
    """
    G = as_model(sp).freqresp(w)
    Lw = L.freqresp(w)
    A = np.eye(G.shape[2])[None] - Lw @ G
    if Q is None:
        return A, Lw
    Qw = Q.freqresp(w)
    return Qw @ A, Qw @ Lw


@dataclass(frozen=True, eq=False)
class NoiseFloor:
    """The predicted stationary noise part of the error under learning (see module doc).

    Parameters
    ----------
    w : ndarray, shape (n_freq,)
        Frequencies [rad/sample].
    hz : ndarray, shape (n_freq,)
        The same in Hz.
    true, measured : ndarray, shape (n_freq, p)
        Diagonal of ``Phi_e`` (true error) and ``Phi_e + Phi_v`` (measured), per channel.
    no_learning_true, no_learning_measured : ndarray, shape (n_freq, p)
        ``Phi_d`` and ``Phi_d + Phi_v`` (feedback only).
    spectral_radius : ndarray, shape (n_freq,)
        Of ``A(w)``; where ``>= 1`` there is no stationary floor and ``true`` is ``inf``.
    rms_true, rms_no_learning : ndarray, shape (p,)
        RMS of the noise part of the true error with and without learning (integral of the
        spectrum over the grid, trapezoidal; ``w`` should cover ``[0, pi]``).

    Examples
    --------
    ``SP = 1``, ``L = 0.5``, white measurement noise of variance 1: ``A = 0.5`` and the true
    error's floor is ``|B|^2 / (1 - |A|^2) = 1/3`` at every frequency:

    >>> from mimoilc import PreviewFilter, StateSpaceModel
    >>> sp = StateSpaceModel.gain(1.0, 1e-3)
    >>> L = PreviewFilter(StateSpaceModel.gain(0.5, 1e-3))
    >>> w = np.linspace(0, np.pi, 5)
    >>> fl = stationary_floor(sp, *lti_maps(sp, L, None, w), TrialNoise(white_noise(1.0, 1)), w)
    >>> fl.true.shape, bool(np.allclose(fl.true, 1 / 3)), fl.as_dict()["stationary"]
    ((5, 1), True, True)
    """

    w: np.ndarray
    hz: np.ndarray
    true: np.ndarray
    measured: np.ndarray
    no_learning_true: np.ndarray
    no_learning_measured: np.ndarray
    spectral_radius: np.ndarray
    rms_true: np.ndarray
    rms_no_learning: np.ndarray

    def amplification(self) -> np.ndarray:
        """``tr Phi_e / tr Phi_d`` per frequency (``inf`` where ``Phi_d = 0`` but not ``Phi_e``)."""
        num, den = self.true.sum(axis=1), self.no_learning_true.sum(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(den > 0, num / np.where(den > 0, den, 1.0),
                         np.where(num > 0, np.inf, 1.0))
        return r

    def amplified_bands(self, factor: float = 2.0) -> list[tuple[float, float]]:
        """Frequency intervals [Hz] where learning raises the noise part of the true error
        above ``factor`` times the feedback-only level (default 2, +3 dB)."""
        mask = self.amplification() > factor
        return [(float(self.hz[a]), float(self.hz[b - 1])) for a, b in _runs(mask)]

    def as_dict(self) -> dict:
        """Summary (JSON-safe via :func:`mimoilc.core.result.jsonable`)."""
        amp = self.amplification()
        k = int(np.argmax(np.where(np.isfinite(amp), amp, -1.0)))
        return {"rms_true": self.rms_true, "rms_no_learning": self.rms_no_learning,
                "max_amplification": float(amp[k]), "max_amplification_hz": float(self.hz[k]),
                "amplified_bands_hz": self.amplified_bands(),
                "stationary": bool(np.all(self.spectral_radius < 1))}


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    d = np.diff(np.r_[0, mask.astype(int), 0])
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True))


def stationary_floor(sp: Any, A: np.ndarray, B: np.ndarray, noise: TrialNoise,
                     w: np.ndarray) -> NoiseFloor:
    """Stationary spectra of the error's noise part for the trial map ``f+ = A f + B (e + v)``.

    Parameters
    ----------
    sp : StateSpaceModel
        True ``SP`` (p x q).
    A : ndarray, shape (n_freq, q, q)
        Trial map per frequency (:func:`lti_maps` for E2; any law that is LTI per frequency).
    B : ndarray, shape (n_freq, q, p)
        Map from the measured error to ``f_{j+1}``.
    noise : TrialNoise
    w : ndarray, shape (n_freq,)
        Frequencies [rad/sample].

    Returns
    -------
    NoiseFloor

    Examples
    --------
    >>> from mimoilc import StateSpaceModel, PreviewFilter
    >>> sp = StateSpaceModel.gain(1.0, 1e-3)
    >>> L = PreviewFilter(StateSpaceModel.gain(0.5, 1e-3))
    >>> w = np.linspace(0, np.pi, 5)
    >>> fl = stationary_floor(sp, *lti_maps(sp, L, None, w), TrialNoise(white_noise(1.0, 1)), w)
    >>> round(float(fl.measured[0, 0]), 6)   # 1 + 0.25 / (1 - 0.25)
    1.333333
    """
    sp = as_model(sp)
    w = np.atleast_1d(np.asarray(w, float))
    p, q = sp.shape
    if A.shape != (w.size, q, q) or B.shape != (w.size, q, p):
        raise ShapeError(f"A must be ({w.size}, {q}, {q}) and B ({w.size}, {q}, {p}); got "
                         f"{A.shape} and {B.shape}")
    Pv, Pd = noise.spectra(w, p)
    rhs = B @ (Pv + Pd) @ np.conj(np.swapaxes(B, 1, 2))
    K = np.einsum("wij,wkl->wikjl", A, A.conj()).reshape(w.size, q * q, q * q)
    rho = np.max(np.abs(np.linalg.eigvals(A)), axis=1)
    ok = rho < 1.0
    Pf = np.full((w.size, q, q), np.nan, complex)
    if np.any(ok):
        sol = np.linalg.solve(np.eye(q * q)[None] - K[ok], rhs[ok].reshape(-1, q * q, 1))
        Pf[ok] = sol.reshape(-1, q, q)
    G = sp.freqresp(w)
    Pe = G @ Pf @ np.conj(np.swapaxes(G, 1, 2)) + Pd
    true = np.real(np.einsum("wii->wi", Pe))
    true[~ok] = np.inf
    nl = np.real(np.einsum("wii->wi", Pd))
    pv = np.real(np.einsum("wii->wi", Pv))
    span = w[-1] - w[0] if w.size > 1 else 1.0

    def rms(x):
        if w.size < 2:
            return np.sqrt(x[0])
        return np.sqrt(np.trapezoid(x, w, axis=0) / span)

    return NoiseFloor(w, w / (2 * np.pi * sp.Ts), true, true + pv, nl, nl + pv, rho,
                      rms(true), rms(nl))
