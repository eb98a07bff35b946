"""Unit-free numerics: a common scale of the plant taken out before a design, put back after.

Every design in mimoilc is invariant to a common scale of the plant: for ``SP -> k SP`` the
learning filter becomes ``L / k`` and every criterion (E3-E8) is unchanged. Floating point makes
that true only if the design sees the same numbers, so each design calls :func:`normalise`
first: the realisation is brought to ``B, C`` of unit size and ``SP`` to unit peak gain by
multiplying with **powers of two** (exact in binary floating point: ``SP`` and ``2^e SP`` give
bit-identical designs), the design runs on that, and the filter is scaled back with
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
        ``SP = 2^exponent SP_n``: the filter designed for ``SP_n`` is divided by ``2^exponent``.
    """

    normalised: StateSpaceModel
    exponent: int

    @property
    def scale(self) -> float:
        """``2^exponent`` (may overflow to ``inf`` for a plant near the double range)."""
        return float(np.ldexp(1.0, self.exponent))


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
    n2 = StateSpaceModel(g.A, B, np.ldexp(C, -ek), np.ldexp(D, -ek), g.Ts)
    return Normalised(n2, eb + ec + ek)


def rescale_filter(filt, exponent: int):
    """``L / 2^exponent`` for a :class:`~mimoilc.core.filters.PreviewFilter` (exact).

    Raises
    ------
    DesignError
        When the scaled filter is not representable in double precision (overflow to inf or
        underflow of its largest coefficients below the normal range).
    """
    from mimoilc.core.filters import PreviewFilter

    if exponent == 0:
        return filt

    def sc(m: StateSpaceModel) -> StateSpaceModel:
        C, D = np.ldexp(m.C, -exponent), np.ldexp(m.D, -exponent)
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


def scaled_model(model: StateSpaceModel, exponent: int) -> StateSpaceModel:
    """``2^exponent * model`` (exact; ``C`` and ``D`` scaled)."""
    if exponent == 0:
        return model
    return StateSpaceModel(model.A, model.B, np.ldexp(model.C, exponent),
                           np.ldexp(model.D, exponent), model.Ts)
