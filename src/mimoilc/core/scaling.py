"""Unit-free numerics: a common scale of the plant taken out before a design, put back after.

Every design in mimoilc is invariant to a common scale of the plant: for ``SP -> k SP`` the
learning filter becomes ``L / k`` and every criterion (E3-E8) is unchanged. Floating point makes
that true only if the design sees the same numbers, so each design calls :func:`normalise`
first: the realisation is brought to ``B, C`` of unit size by **powers of two** (exact in binary
floating point) and ``SP`` to unit peak gain (a power of two times a mantissa in ``[0.7, 1.42)``,
so ``SP`` and ``k SP`` give the same normalised model up to rounding for any ``k``, and
bit-identical ones for ``k = 2^e``), the design runs on that, and the filter is scaled back with
:func:`rescale_filter`. A scale that does not fit in double precision (or a filter that would
underflow) is refused with :class:`~mimoilc.errors.DesignError`, never rounded silently.

Per-channel scaling ``SP -> Do SP Di`` (other units per channel) is another matter, see the
README section "Units and scaling": ``sigma_max(I - L SP)`` changes under it unless ``L``
inverts ``SP`` exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mimoilc.core.systems import StateSpaceModel, as_model
from mimoilc.errors import DesignError, ShapeError

__all__ = ["Normalised", "normalise", "rescale_filter", "scaled_model"]

def _pow2(x: float) -> int:
    """``e`` with ``2^e`` closest (in log) to ``x > 0``."""
    m, e = np.frexp(x)  # x = m 2^e, m in [0.5, 1)
    return int(e - 1 if m < np.sqrt(0.5) else e)


def _max_abs(M: np.ndarray) -> float:
    return float(np.max(np.abs(M))) if M.size else 0.0


@dataclass(frozen=True, eq=False)
class Normalised:
    """A model normalised for a design: ``model = 2^exponent * normalised``.

    Attributes
    ----------
    normalised : StateSpaceModel
        ``B``, ``C`` of unit size (a power-of-two state scaling) and unit peak gain.
    exponent : int
        ``SP = mantissa 2^exponent SP_n``: the filter designed for ``SP_n`` is divided by that.
    mantissa : float
        In ``[0.5, 2)``: the peak gain is divided out exactly (not rounded to a power of two), so
        that ``SP`` and ``k SP`` give the same ``SP_n`` to rounding for every ``k`` (a design
        whose optimum is not unique, such as H-infinity, then returns the same filter).

    Examples
    --------
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> n = normalise(StateSpaceModel.from_zpk([], [0.5], 1000.0, 1e-3))   # DC gain 2000
    >>> n.exponent, n.mantissa, n.scale   # 2000 = 0.9765625 * 2^11
    (11, 0.9765625, 2000.0)
    """

    normalised: StateSpaceModel
    exponent: int
    mantissa: float = 1.0

    @property
    def scale(self) -> float:
        """``mantissa 2^exponent`` (may overflow to ``inf`` for a plant near the double range)."""
        return float(np.ldexp(self.mantissa, self.exponent))


def normalise(model) -> Normalised:
    """Scale ``model`` by powers of two to unit size (see the module docstring).

    Parameters
    ----------
    model : model, p x q

    Returns
    -------
    Normalised

    Raises
    ------
    ShapeError
        The model is identically zero.

    Examples
    --------
    >>> g = StateSpaceModel.from_zpk([], [0.5], 3e9, 1e-3)
    >>> n = normalise(g)
    >>> bool(np.allclose(n.scale * n.normalised.freqresp([0.1]), g.freqresp([0.1])))
    True
    """
    g = as_model(model)
    bmax, cmax, dmax = _max_abs(g.B), _max_abs(g.C), _max_abs(g.D)
    if (bmax == 0 or cmax == 0) and dmax == 0:
        raise ShapeError("the system is identically zero: nothing to design for")
    eb = _pow2(bmax) if bmax > 0 else 0
    ec = _pow2(cmax) if cmax > 0 else 0
    # x' = 2^-eb x: B' = 2^-eb B, C' = C 2^eb; then a common 2^-(eb + ec) on C and D
    B = np.ldexp(g.B, -eb)
    C = np.ldexp(g.C, -ec)
    D = np.ldexp(g.D, -(eb + ec))
    n1 = StateSpaceModel(g.A, B, C, D, g.Ts)
    w = np.linspace(0.0, np.pi, 129)
    peak = float(np.max(np.abs(n1.freqresp(w)))) if n1.n_states else _max_abs(D)
    if not np.isfinite(peak) or peak == 0:
        peak = max(_max_abs(D), 1.0)
    ek = _pow2(peak)
    mant = float(np.ldexp(peak, -ek))  # in [0.7, 1.42)
    n2 = StateSpaceModel(g.A, B, np.ldexp(C, -ek) / mant, np.ldexp(D, -ek) / mant, g.Ts)
    return Normalised(n2, eb + ec + ek, mant)


def rescale_filter(filt, exponent: int, mantissa: float = 1.0):
    """``L / (mantissa 2^exponent)`` for a :class:`~mimoilc.core.preview.PreviewFilter`.

    Parameters
    ----------
    filt : PreviewFilter
        Designed for the normalised plant (its running sums, if any, are kept).
    exponent : int
    mantissa : float
        As in :class:`Normalised`.

    Returns
    -------
    PreviewFilter

    Raises
    ------
    DesignError
        When the scaled filter is not representable in double precision (overflow to inf or
        underflow of its largest coefficients below the normal range).

    Examples
    --------
    >>> from mimoilc.core.filters import PreviewFilter
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> L = rescale_filter(PreviewFilter(StateSpaceModel.gain(8.0, 1e-3), 2), 2)   # 8 / 2^2
    >>> float(L.lbar.D[0, 0]), L.preview
    (2.0, 2)
    """
    from mimoilc.core.filters import PreviewFilter

    if exponent == 0 and mantissa == 1.0:
        return filt

    def sc(m: StateSpaceModel) -> StateSpaceModel:
        C, D = np.ldexp(m.C / mantissa, -exponent), np.ldexp(m.D / mantissa, -exponent)
        for new, old in ((C, m.C), (D, m.D)):
            lost = _max_abs(old) > 0 and _max_abs(new) < np.finfo(float).tiny
            if not np.all(np.isfinite(new)) or lost:
                raise DesignError(
                    f"the learning filter of a plant scaled by 2^{exponent} (about "
                    f"1e{exponent * np.log10(2):.0f}) is not representable in double precision"
                )
        return StateSpaceModel(m.A, m.B, C, D, m.Ts)

    tilde = None if filt.lbar_tilde is None else sc(filt.lbar_tilde)
    return PreviewFilter(sc(filt.lbar), filt.preview, filt.integrators, tilde)


def scaled_model(model: StateSpaceModel, exponent: int, mantissa: float = 1.0
                 ) -> StateSpaceModel:
    """``mantissa 2^exponent * model`` (``C`` and ``D`` scaled).

    Parameters
    ----------
    model : StateSpaceModel
    exponent : int
    mantissa : float

    Returns
    -------
    StateSpaceModel

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> P = StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3)   # DC gain 1
    >>> complex(scaled_model(P, 3, 1.5).freqresp([0.0])[0, 0, 0])   # 1.5 * 2^3
    (12+0j)
    """
    if exponent == 0 and mantissa == 1.0:
        return model
    return StateSpaceModel(model.A, model.B, np.ldexp(model.C * mantissa, exponent),
                           np.ldexp(model.D * mantissa, exponent), model.Ts)
