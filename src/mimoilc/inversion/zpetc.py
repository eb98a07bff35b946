"""SISO ZPETC (E9) and multi-loop SISO ILC (theory pages: Multi-loop ILC, SISO ZPETC).

Reference: M. Tomizuka, "Zero phase error tracking algorithm for digital control",
J. Dyn. Sys., Meas., Control 109 (1987) 65-68.

For a stable SISO ``G(z) = K B_s(z) B_u(z) / A(z)`` (``B_s`` monic with the zeros strictly inside
the unit circle, ``B_u`` monic of degree ``m`` with the zeros on or outside it, relative degree
``d + m`` above ``deg B_s``)::

    (E9)  L(z) = A(z) B_u(1/z) / (beta K B_s(z)),   L G = B_u(1/z) B_u(z) / beta >= 0

with ``beta = B_u(1)^2`` (``L G = 1`` at ``w = 0``) and preview ``d + m``. The causal part is
realised as a cascade of real sections directly from the roots (no polynomial expansion).

Zeros on the unit circle:

* **At** ``z = 1`` (integral action in the loop, ``G = (1 - z^-1)^k G~``): inverted exactly, not
  compensated. E9 is applied to ``G~`` and ``L = L~ / (1 - z^-1)^k`` carries ``k`` running sums
  of the error (:mod:`mimoilc.core.integrators`): ``L G = L~ G~``, equal to 1 at ``w = 0``.
  Zero-phase compensating them instead would give ``L G -> 0`` at low frequency, so nothing would
  be learnt where the tracking error of a point-to-point move lives. The price is the noise gain
  of the running sum (:meth:`ZpetcDesign.noise_gain`, ``sqrt(N)`` for ``k = 1``).
* **Elsewhere on the circle** (``|z| = 1``, ``z != 1``, e.g. ``z = -1``): compensated like an
  unstable zero (they are in ``B_u``): ``L G`` is real, ``>= 0`` and vanishes at the zero's
  frequency, where nothing is learnt; E3 there reduces to ``|Q| < 1``.

Units: the design is invariant to a common scale of ``G`` (``k G`` gives ``L / k``), computed on
a normalised model (:mod:`mimoilc.core.scaling`), so that ``1e-300 G`` and
``1e300 G`` give the same ``L G``. Multi-loop ZPETC inverts each loop exactly where it inverts,
so it is also invariant to per-channel scaling ``G -> Do G Di`` with diagonal ``Do, Di`` up to the
same diagonal similarity of ``L G`` (``L G -> Di^-1 L G Di``; ``sigma_max(I - L G)`` is not
invariant where ``L G`` is not diagonal).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mimoilc import _validate
from mimoilc.core.filters import PreviewFilter
from mimoilc.core.integrators import IntegratorFactor, running_sum_noise_gain, split_integrators
from mimoilc.core.result import DesignResult
from mimoilc.core.scaling import normalise, rescale_filter
from mimoilc.core.systems import StateSpaceModel, as_model
from mimoilc.errors import NotSquareError, ShapeError

__all__ = ["ZpetcDesign", "MultiloopZpetcDesign", "design_zpetc", "design_multiloop_zpetc",
           "require_stable"]


#: Alias of :func:`mimoilc._validate.require_stable`, kept importable from here.
require_stable = _validate.require_stable


@dataclass(frozen=True, eq=False, repr=False)
class ZpetcDesign(DesignResult):
    """A SISO ZPETC learning filter and how it was made.

    Attributes
    ----------
    filter : PreviewFilter
        ``L = z^preview Lbar``.
    preview : int
        ``d + m`` [samples].
    delay : int
        ``d = deg A - deg B_s - deg B_u`` [samples].
    gain : float
        ``K``, the first nonzero Markov parameter of ``G``.
    stable_zeros, unstable_zeros : ndarray of complex
        Roots of ``B_s`` and ``B_u``.
    beta : float
        Normalisation so that ``L G = 1`` at ``normalised_at_w``.
    normalised_at_w : float
        ``0`` normally; another frequency [rad/sample] if ``B_u(1) = 0``.
    integrators : int
        ``k``: zeros at ``z = 1`` inverted exactly (``L`` carries ``k`` running sums).

    Examples
    --------
    The unstable zero at 2 adds one sample of preview to the delay; ``L G`` is real (zero
    phase) and 1 at DC:

    >>> import numpy as np
    >>> from mimoilc import StateSpaceModel
    >>> g = StateSpaceModel.from_zpk([2.0], [0.5, 0.3], 1.0, 1e-3)
    >>> d = design_zpetc(g)
    >>> d.delay, d.preview, d.unstable_zeros.real.round(9).tolist()
    (1, 2, [2.0])
    >>> w = np.linspace(0, np.pi, 9)
    >>> lg = (d.filter.freqresp(w) @ g.freqresp(w))[:, 0, 0]
    >>> bool(np.allclose(lg.imag, 0.0)), bool(np.isclose(lg[0].real, 1.0))
    (True, True)
    """

    method_name = "zpetc"

    filter: PreviewFilter
    preview: int
    delay: int
    gain: float
    stable_zeros: np.ndarray
    unstable_zeros: np.ndarray
    beta: float
    normalised_at_w: float
    integrators: int = 0

    def noise_gain(self, n_samples: int) -> float:
        """Standard deviation at the end of an ``n_samples`` trial of the running sums of ``L``
        applied to unit white noise (1 without integrators; ``sqrt(N)`` for one)."""
        return running_sum_noise_gain(n_samples, self.integrators)

    def zero_report(self) -> dict:
        """Which zeros were inverted and which compensated, and how (JSON-ready)."""
        return {"inverted_zeros": {"at_z_1": self.integrators,
                                   "how": "exactly: L carries 1/(1 - z^-1) per zero at z = 1",
                                   "stable": [complex(z) for z in self.stable_zeros]},
                "compensated_zeros": {"zeros": [complex(z) for z in self.unstable_zeros],
                                      "how": "zero phase (E9): L G = |B_u|^2 / beta"}}

    def lg(self, w) -> np.ndarray:
        """The designed ``L G = |B_u(e^{jw})|^2 / beta`` (real, ``>= 0``), shape ``(n_freq,)``."""
        w = np.atleast_1d(np.asarray(w, dtype=float))
        z = np.exp(1j * w)
        bu = np.prod(z[:, None] - self.unstable_zeros[None, :], axis=1)
        return np.abs(bu) ** 2 / self.beta


def design_zpetc(model, *, unstable_tol: float = 1e-9) -> ZpetcDesign:
    """ZPETC learning filter (E9) for a stable, proper, discrete SISO system.

    Parameters
    ----------
    model : SISO model (anything :func:`~mimoilc.systems.as_model` accepts)
    unstable_tol : float
        Zeros with ``|z| >= 1 - unstable_tol`` count as unstable (on-circle zeros included).

    Returns
    -------
    ZpetcDesign

    Raises
    ------
    ShapeError
        Not SISO, or identically zero.
    UnstableSystemError
        Unstable ``G``.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc import StateSpaceModel
    >>> sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3)
    >>> d = design_zpetc(sp)
    >>> d.filter.preview
    1
    >>> w = np.array([0.3])
    >>> bool(np.allclose(d.filter.freqresp(w)[0] @ sp.freqresp(w)[0], 1.0))  # no unstable zeros
    True
    """
    g = as_model(model)
    if g.shape != (1, 1):
        raise ShapeError(f"ZPETC needs a SISO system, got {g.shape[0]} x {g.shape[1]}")
    require_stable(g)
    nrm = normalise(g)
    g, factor = split_integrators(nrm.normalised)
    d = _zpetc_core(g.minimal(), unstable_tol)
    filt = rescale_filter(PreviewFilter.with_integrators(d.filter, factor), nrm.exponent,
                          nrm.mantissa)
    return ZpetcDesign(filt, d.preview, d.delay, d.gain * nrm.scale, d.stable_zeros,
                       d.unstable_zeros, d.beta, d.normalised_at_w, factor.multiplicity[0])


def _zpetc_core(g: StateSpaceModel, unstable_tol: float) -> ZpetcDesign:
    """E9 for a minimal, stable SISO ``g`` (no integrator split, no scaling)."""
    n = g.n_states
    zeros = g.zeros()
    rel_deg = n - zeros.size
    h = g.markov(rel_deg + 1)[:, 0, 0]
    K = float(h[rel_deg])
    if K == 0 or not np.isfinite(K):
        raise ShapeError("the system is identically zero: nothing to invert")
    unstable = np.abs(zeros) >= 1.0 - unstable_tol
    zu, zs = zeros[unstable], zeros[~unstable]
    m = zu.size
    d = n - zs.size - m
    preview = d + m
    # beta = B_u(1)^2, or |B_u|^2 at the frequency where it is largest if B_u(1) = 0
    bu1 = float(np.real(np.prod(1.0 - zu))) if m else 1.0
    w_norm = 0.0
    if m and abs(bu1) < 1e-8 * max(1.0, float(np.prod(1.0 + np.abs(zu)))):
        wg = np.linspace(0, np.pi, 2049)
        mag2 = np.abs(np.prod(np.exp(1j * wg)[:, None] - zu[None, :], axis=1)) ** 2
        w_norm = float(wg[np.argmax(mag2)])
        beta = float(np.max(mag2))
    else:
        beta = bu1 ** 2
    # Lbar = z^-(d+m) A B_u^rev / (beta K B_s z^m),  B_u^rev(z) = prod(-u) prod(z - 1/u)
    poles = g.poles()
    num_roots = np.r_[poles, 1.0 / zu] if m else poles
    den_roots = np.r_[zs, np.zeros(m + preview)]
    k = float(np.real(np.prod(-zu))) / (beta * K) if m else 1.0 / K
    lbar = StateSpaceModel.from_zpk(num_roots, den_roots, k, g.Ts)
    return ZpetcDesign(PreviewFilter(lbar, preview), preview, d, K, zs, zu, beta, w_norm)


@dataclass(frozen=True, eq=False, repr=False)
class MultiloopZpetcDesign(DesignResult):
    """Multi-loop (decentralised) SISO ZPETC: ``L = diag(L_1, ..., L_p)`` (theory pages: Multi-loop ILC).

    Attributes
    ----------
    filter : PreviewFilter
        Diagonal ``L`` with the common preview ``max_i p_i`` (loops with a smaller preview carry
        the difference as a delay in their causal part, so each ``L_i`` is unchanged).
    loops : tuple of ZpetcDesign
        The per-loop designs on ``SP_ii``.

    Examples
    --------
    The second loop has an unstable zero (one more sample of preview); ``L`` carries the
    largest:

    >>> from mimoilc import StateSpaceModel
    >>> g1 = StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3)
    >>> g2 = StateSpaceModel.from_zpk([2.0], [0.5, 0.3], 1.0, 1e-3)
    >>> d = design_multiloop_zpetc(g1.append(g2))
    >>> d.loop_previews, d.preview, len(d.loops)
    ((1, 2), 2, 2)
    """

    method_name = "multiloop-zpetc"

    filter: PreviewFilter
    loops: tuple

    @property
    def preview(self) -> int:
        return self.filter.preview

    @property
    def loop_previews(self) -> tuple:
        return tuple(d.preview for d in self.loops)

    @property
    def integrators(self) -> IntegratorFactor:
        """The running sums of ``L`` per loop (``L = L~ D^-1``)."""
        return IntegratorFactor(tuple(d.integrators for d in self.loops), self.filter.Ts)

    def noise_gain(self, n_samples: int) -> float:
        """Largest :meth:`ZpetcDesign.noise_gain` over the loops."""
        return max(d.noise_gain(n_samples) for d in self.loops)

    def zero_report(self) -> dict:
        """Per loop: which zeros were inverted, which compensated and how (JSON-ready)."""
        return {"loops": [d.zero_report() for d in self.loops],
                "integrating_loops": list(self.integrators.channels)}


def design_multiloop_zpetc(model) -> MultiloopZpetcDesign:
    """ZPETC (E9) of each diagonal element of a square model, as one diagonal filter.

    Parameters
    ----------
    model : model, p x p
        Stable, square process sensitivity; loops with integral action (rows vanishing at
        ``z = 1``) get their zero at ``z = 1`` inverted exactly (module docstring).

    Raises
    ------
    NotSquareError
        ``p != q``.
    UnstableSystemError
        Unstable model.

    Examples
    --------
    >>> from mimoilc import StateSpaceModel, design_multiloop_zpetc
    >>> g = StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3)    # one sample of delay per loop
    >>> d = design_multiloop_zpetc(g.append(g))
    >>> d.loop_previews
    (1, 1)
    """
    g = as_model(model)
    p, q = g.shape
    if p != q:
        raise NotSquareError(f"multi-loop ZPETC needs a square system, got {p} x {q}")
    require_stable(g)
    gn = normalise(g)  # a common scale: the loops see the same numbers for k SP
    loops = tuple(design_zpetc(gn.normalised.subsystem(i, i)) for i in range(p))
    filt = rescale_filter(PreviewFilter.diagonal([d.filter for d in loops]), gn.exponent,
                          gn.mantissa)
    loops = tuple(_rescaled(d, gn.exponent, gn.mantissa) for d in loops)
    return MultiloopZpetcDesign(filt, loops)


def _rescaled(d: ZpetcDesign, exponent: int, mantissa: float) -> ZpetcDesign:
    return ZpetcDesign(rescale_filter(d.filter, exponent, mantissa), d.preview, d.delay,
                       float(np.ldexp(d.gain * mantissa, exponent)), d.stable_zeros,
                       d.unstable_zeros, d.beta, d.normalised_at_w, d.integrators)
