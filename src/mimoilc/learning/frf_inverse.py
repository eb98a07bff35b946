"""A learning law from the measured FRF alone: a regularised inverse of ``SP``, applied by FFT.

Filter
------
At every measured line ``w_k`` (rad/sample) with ``G = SP^(w_k)`` (``p x q``),

    L(w_k) = alpha (G^H G + lambda(w_k)^2 I)^-1 G^H,
    lambda(w_k)^2 = (rel sigma_max(G))^2 + abs^2,

a Tikhonov-regularised inverse (``q x p``). ``rel`` (default 1e-2) bounds the amplification of
weak directions: a singular value ``s`` of ``G`` is inverted as ``s / (s^2 + lambda^2)``, so
directions weaker than ``rel sigma_max`` are not inverted. ``abs`` (default 0, in the unit of
``SP``) bounds ``sigma_max(L) <= alpha / (2 abs)`` on every line, i.e. the feedforward per unit
of error (and of measurement noise). ``alpha`` in ``(0, 1]`` is the learning gain. On the
measured FRF the nominal E3 without ``Q`` is ``sigma_max(I - L G) = max_i |1 - alpha s_i^2 /
(s_i^2 + lambda^2)| < 1`` on every line; robustness to the error of the measurement is ``Q``'s
job (check it with :func:`mimoilc.analysis.robust.robust_criterion`).

Band
----
``L`` is known on the measured lines only. Between lines it is interpolated linearly (real and
imaginary parts, entry by entry); outside the measured band ``[w_1, w_n]`` it is **zero** (no
extrapolation: not learning there is the safe choice, and the high-frequency roll-off is Q's
task).

Applying it to a trial (edge handling)
--------------------------------------
The error of a trial ``e`` (``N x p``) is extended with ``pad`` zeros on both sides (default
``pad = N``, so ``n_fft >= 3 N`` rounded up to a fast FFT length), transformed, multiplied by
``L`` on the FFT bins (Hermitian extension for negative frequencies, so the result is real) and
transformed back; the ``N`` samples of the trial are returned. The result is the linear,
two-sided convolution of the zero-extended trial with the impulse response of ``L`` sampled on
the FFT grid, which is exact up to the time-aliasing of that impulse response beyond
``+-(n_fft - N) / 2`` samples. It is not the periodic convolution: the trial is *not* assumed to
repeat. It is an approximation of any finite-trial law, and finite-trial convergence of this law
is not checked by the design (its E3 verdict is the long-trial, per-line one).

The update is ``f_{j+1} = Q (f_j + L e_j)`` (E2) with an optional zero-phase ``Q``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mimoilc import _validate
from mimoilc.core.fftlen import next_fast_len
from mimoilc.core.frf import FRF, as_frf, is_frd
from mimoilc.core.linalg import sigma_max
from mimoilc.core.result import DesignResult
from mimoilc.core.systems import check_signal
from mimoilc.errors import FileFormatError, MimoIlcError, OptionError, ShapeError
from mimoilc.io import text_field
from mimoilc.learning.law import LearningLaw, json_fields, read_json_fields, register_law
from mimoilc.learning.lti import q_fields, q_from_fields

__all__ = ["FrfInverseLaw", "FrfInverseDesign", "regularised_inverse", "design_frf_inverse"]


def regularised_inverse(G: np.ndarray, *, rel: float = 1e-2, abs_: float = 0.0,
                        alpha: float = 1.0) -> np.ndarray:
    """``alpha (G^H G + lambda^2 I)^-1 G^H`` per line (see the module notes).

    Parameters
    ----------
    G : ndarray, shape (n, p, q)
    rel, abs_ : float
        Relative and absolute regularisation.
    alpha : float
        Learning gain.

    Returns
    -------
    ndarray, shape (n, q, p)

    Examples
    --------
    >>> import numpy as np
    >>> complex(regularised_inverse(np.array([[[2.0]]]), rel=0.0)[0, 0, 0])
    (0.5+0j)
    """
    G = np.asarray(G, dtype=complex)
    q = G.shape[2]
    s = sigma_max(G)
    lam2 = (rel * s) ** 2 + abs_ ** 2
    GH = np.conj(np.swapaxes(G, 1, 2))
    M = GH @ G + lam2[:, None, None] * np.eye(q)
    return alpha * np.linalg.solve(M, GH)


@register_law
@dataclass(frozen=True, eq=False)
class FrfInverseLaw(LearningLaw):
    """``f_{j+1} = Q (f_j + L e_j)`` with ``L`` given on measured lines and applied by FFT.

    Parameters
    ----------
    w : ndarray, shape (n,)
        Measured lines [rad/sample], strictly increasing.
    L : ndarray, shape (n, q, p)
        The learning filter's response on them.
    ts : float
        Sampling time [s] (also as the property ``Ts``).
    Q : ZeroPhaseFilter or None
    pad : int or None
        Zeros added on each side of a trial; ``None`` means the trial length.
    method : str
    provenance : dict
        Design options (``rel``, ``abs``, ``alpha``) and the FRF's origin.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.core.frf import FRF
    >>> w = np.linspace(0.1, 3.0, 8)
    >>> law = design_frf_inverse(FRF(w, np.full((8, 1, 1), 2.0 + 0j), 0.001)).law
    >>> isinstance(law, FrfInverseLaw), law.n_inputs, law.n_outputs, law.Ts
    (True, 1, 1, 0.001)
    >>> law.update(np.zeros((16, 1)), np.ones((16, 1)), 0).shape
    (16, 1)
    """

    w: np.ndarray
    L: np.ndarray
    ts: float
    Q: Any = None
    pad: int | None = None
    method: str = "frf-inverse"
    provenance: dict = field(default_factory=dict)

    law_type = "frf-inverse"

    def __post_init__(self) -> None:
        f = FRF(self.w, self.L, self.ts)          # validates the grid and finiteness
        object.__setattr__(self, "w", f.w)
        object.__setattr__(self, "L", f.data)
        if self.pad is not None:
            object.__setattr__(self, "pad", _validate.integer(self.pad, "pad", minimum=0))
        if self.Q is not None and self.Q.shape[0] != f.data.shape[1]:
            raise ShapeError(f"Q must be {f.data.shape[1]} x {f.data.shape[1]}, got "
                             f"{self.Q.shape}")

    @property
    def n_inputs(self) -> int:
        return int(self.L.shape[1])

    @property
    def n_outputs(self) -> int:
        return int(self.L.shape[2])

    @property
    def Ts(self) -> float:
        return float(self.ts)

    def filter_frf(self) -> FRF:
        """``L`` on its measured lines, as an FRF (``q x p``) for the criteria."""
        return FRF(self.w, self.L, self.ts)

    def response(self, w: np.ndarray) -> np.ndarray:
        """``L`` on an arbitrary grid in ``[0, pi]``: interpolated inside the band, 0 outside."""
        w = np.asarray(w, dtype=float)
        n, q, p = self.L.shape
        out = np.zeros((w.size, q, p), dtype=complex)
        inside = (w >= self.w[0]) & (w <= self.w[-1])
        if np.any(inside):
            flat = self.L.reshape(n, q * p)
            wi = w[inside]
            re = np.stack([np.interp(wi, self.w, flat[:, k].real) for k in range(q * p)], 1)
            im = np.stack([np.interp(wi, self.w, flat[:, k].imag) for k in range(q * p)], 1)
            out[inside] = (re + 1j * im).reshape(-1, q, p)
        return out

    def apply_l(self, e: np.ndarray) -> np.ndarray:
        """``L e`` for one trial by FFT of the zero-padded signal (module notes), (N, q)."""
        e = check_signal(e, self.n_outputs, "error")
        N = e.shape[0]
        pad = N if self.pad is None else self.pad
        _validate.require_memory(16.0 * (N + 2 * pad) * (self.n_inputs + self.n_outputs),
                                 "the FFT of the padded trial")
        n_fft = next_fast_len(N + 2 * pad)
        x = np.zeros((n_fft, self.n_outputs))
        x[pad:pad + N] = e
        X = np.fft.rfft(x, axis=0)                          # (n_fft//2 + 1, p)
        wk = 2 * np.pi * np.arange(X.shape[0]) / n_fft
        Lk = self.response(wk)                              # (nb, q, p)
        Yk = np.einsum("kqp,kp->kq", Lk, X)
        if n_fft % 2 == 0:
            Yk[-1] = Yk[-1].real                            # Nyquist bin of a real signal
        Yk[0] = Yk[0].real
        y = np.fft.irfft(Yk, n=n_fft, axis=0)
        return y[pad:pad + N]

    def update(self, f: np.ndarray, e: np.ndarray, trial: int) -> np.ndarray:
        """``f_{j+1} = Q (f_j + L e_j)`` (E2) with ``L`` applied by :meth:`apply_l`."""
        f = check_signal(f, self.n_inputs, "feedforward")
        e = check_signal(e, self.n_outputs, "error")
        if f.shape[0] != e.shape[0]:
            raise ShapeError(f"feedforward has {f.shape[0]} samples, error {e.shape[0]}")
        x = f + self.apply_l(e)
        return x if self.Q is None else self.Q.apply(x)

    def to_fields(self) -> dict[str, Any]:
        """``law_type, Ts, w, L_re, L_im, pad, method, provenance`` and the ``q_*`` fields."""
        out: dict[str, Any] = {"law_type": self.law_type, "Ts": self.Ts, "w": self.w,
                               "L_re": self.L.real, "L_im": self.L.imag,
                               "pad": -1.0 if self.pad is None else float(self.pad),
                               "method": self.method}
        out.update(json_fields(self, names=False))
        out.update(q_fields(self.Q))
        return out

    @classmethod
    def from_fields(cls, fields: dict[str, Any]) -> FrfInverseLaw:
        """Inverse of :meth:`to_fields`.

        Raises
        ------
        FileFormatError
            Missing or malformed fields.
        """
        need = ("Ts", "w", "L_re", "L_im")
        missing = [k for k in need if k not in fields]
        if missing:
            raise FileFormatError(f"frf-inverse law: missing field(s) {', '.join(missing)}")
        try:
            Ts = float(np.asarray(fields["Ts"], dtype=float).ravel()[0])
            L = np.asarray(fields["L_re"], dtype=float) + 1j * np.asarray(fields["L_im"],
                                                                           dtype=float)
            w = np.asarray(fields["w"], dtype=float).ravel()
            pad = float(np.asarray(fields.get("pad", -1.0), dtype=float).ravel()[0])
            Q = q_from_fields(fields, L.shape[1], Ts, "frf-inverse law")
            prov = read_json_fields(fields, "frf-inverse law", names=False)["provenance"]
            method = text_field(fields, "method", "frf-inverse")
            return cls(w, L, Ts, Q, None if pad < 0 else int(pad), method, prov)
        except FileFormatError:
            raise
        except (MimoIlcError, TypeError, ValueError, KeyError, IndexError) as exc:
            raise FileFormatError(f"frf-inverse law: malformed field ({exc})") from None

    def __repr__(self) -> str:
        return (f"FrfInverseLaw({self.n_inputs}x{self.n_outputs}, {self.w.size} lines, "
                f"Q={'I' if self.Q is None else 'butterworth'})")


@dataclass(frozen=True, eq=False, repr=False)
class FrfInverseDesign(DesignResult):
    """Result of :func:`design_frf_inverse`.

    Attributes
    ----------
    law : FrfInverseLaw
    filter : None
        No LTI state-space filter (the law is applied by FFT).
    e3_max, e3_worst_hz : float
        Nominal E3 on the measured FRF with the design's ``Q`` (long-trial, per line).
    l_gain_max, l_gain_worst_hz : float
        ``sup sigma_max(Q L)``: feedforward per unit of error/measurement noise.
    finite_trial_checked : bool
        Always False: the FFT application is an approximation of a finite-trial law and its
        finite-trial convergence is not checked here.
    method : str
        ``"frf-inverse"``.

    Examples
    --------
    A measured gain of 2 on every line: the regularised inverse is close to ``1 / 2``, so the
    nominal E3 is close to 0; the finite-trial check is never claimed.

    >>> import numpy as np
    >>> from mimoilc.core.frf import FRF
    >>> w = np.linspace(0.1, 3.0, 8)
    >>> res = design_frf_inverse(FRF(w, np.full((8, 1, 1), 2.0 + 0j), 0.001))
    >>> isinstance(res, FrfInverseDesign), res.e3_max < 1e-3, round(res.l_gain_max, 3)
    (True, True, 0.5)
    >>> res.finite_trial_checked, res.filter is None
    (False, True)
    """

    law: FrfInverseLaw
    filter: None
    e3_max: float
    e3_worst_hz: float
    l_gain_max: float
    l_gain_worst_hz: float
    finite_trial_checked: bool = False
    method: str = "frf-inverse"


def design_frf_inverse(frf, Q=None, *, rel: float = 1e-2, abs_: float = 0.0,
                       alpha: float = 1.0, pad: int | None = None) -> FrfInverseDesign:
    """The ``frf-inverse`` learning law of a measured ``SP`` (see the module notes).

    Parameters
    ----------
    frf : FRF or control.FrequencyResponseData, p x q
        Measured process sensitivity (map from the feedforward to the plant output ``y``).
    Q : ZeroPhaseFilter, optional
    rel, abs_ : float
        Relative and absolute Tikhonov regularisation (``>= 0``).
    alpha : float
        Learning gain in ``(0, 1]``.
    pad : int, optional
        Zero padding of a trial on each side (default: the trial length).

    Returns
    -------
    FrfInverseDesign

    Raises
    ------
    OptionError
        Bad weights, or ``rel = abs = 0`` with a singular ``G`` on some line.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc import FRF
    >>> f = FRF(np.linspace(0.1, 3.0, 30), np.full(30, 2.0), 1e-3)
    >>> d = design_frf_inverse(f, rel=0.0)
    >>> float(np.round(d.e3_max, 12))
    0.0
    """
    if is_frd(frf):
        frf = as_frf(frf)
    if not isinstance(frf, FRF):
        raise OptionError("frf-inverse designs from measured data: give an FRF")
    rel = _validate.nonnegative(rel, "rel")
    abs_ = _validate.nonnegative(abs_, "abs")
    alpha = _validate.positive(alpha, "alpha")
    if alpha > 1:
        raise OptionError(f"alpha (learning gain) must be in (0, 1], got {alpha!r}")
    G = frf.data
    if rel == 0 and abs_ == 0:
        s = np.linalg.svd(G, compute_uv=False)
        if np.any(s[:, -1] <= 1e-14 * s[:, 0]) or s.shape[1] < G.shape[2]:
            raise OptionError("SP is singular on some line: give rel > 0 or abs > 0")
    Ld = regularised_inverse(G, rel=rel, abs_=abs_, alpha=alpha)
    prov = {"rel": rel, "abs": abs_, "alpha": alpha, "n_lines": int(frf.w.size),
            "band_hz": [float(frf.freq_hz[0]), float(frf.freq_hz[-1])]}
    law = FrfInverseLaw(frf.w, Ld, frf.Ts, Q, pad, "frf-inverse", prov)
    q = G.shape[2]
    Qd = np.broadcast_to(np.eye(q), Ld.shape[:1] + (q, q)) if Q is None else Q.freqresp(frf.w)
    e3 = sigma_max(Qd @ (np.eye(q) - Ld @ G))
    lg = sigma_max(Qd @ Ld)
    f = frf.freq_hz
    return FrfInverseDesign(law, None, float(e3.max()), float(f[np.argmax(e3)]),
                            float(lg.max()), float(f[np.argmax(lg)]))
