"""The printer's reference: out-and-back fourth-order moves in x and phi (the source's published facts)."""

from __future__ import annotations

import numpy as np

from mimoilc.core.reference import design_fourth_order, fourth_order_profile
from mimoilc.errors import DesignError

__all__ = ["printer_reference", "PRINTER_MOVES"]


#: The printer's reference moves: per axis the distance, the bounds and the start times of the
#: forward move and of the return move (x in m, phi in rad; times in s).
PRINTER_MOVES = {
    "x": dict(distance=0.30, v_max=0.5, a_max=3.0, j_max=100.0, s_max=5.0e3,
              t_out=0.10, t_back=1.05),
    "phi": dict(distance=2.0e-3, v_max=5.0e-3, a_max=0.05, j_max=2.0, s_max=100.0,
                t_out=0.10, t_back=1.05),
}


def printer_reference(Ts: float = 1e-3, n_samples: int = 2001) -> np.ndarray:
    """The printer's reference: out-and-back fourth-order moves in ``x`` and ``phi``.

    ``x``: 0.30 m out at ``t = 0.10 s`` and back at ``t = 1.05 s`` (``v_max`` 0.5 m/s,
    ``a_max`` 3 m/s^2, ``j_max`` 100 m/s^3, ``s_max`` 5000 m/s^4); ``phi``: 2 mrad out and back at
    the same times (5 mrad/s, 0.05 rad/s^2, 2 rad/s^3, 100 rad/s^4). Both axes are at rest at the
    start and at the end of the trial, so consecutive trials start from the same state.
    The values are in :data:`PRINTER_MOVES`.

    Parameters
    ----------
    Ts : float
        Sampling time [s].
    n_samples : int
        Trial length; the source's N = 2001 at 1 ms (2 s).

    Returns
    -------
    ndarray, shape (n_samples, 2)
        Columns ``[x [m], phi [rad]]``.

    Raises
    ------
    DesignError
        A trial too short for both moves.

    Examples
    --------
    >>> r = printer_reference()
    >>> r.shape, r[0].tolist(), r[-1].tolist()
    ((2001, 2), [0.0, 0.0], [0.0, 0.0])
    >>> from mimoilc.errors import DesignError, MimoIlcError
    >>> try:
    ...     printer_reference(n_samples=101)
    ... except DesignError as exc:
    ...     print(issubclass(DesignError, MimoIlcError), "lengthen the trial" in str(exc))
    True True
    """
    cols = []
    for axis in ("x", "phi"):
        m = PRINTER_MOVES[axis]
        bounds = (m["v_max"], m["a_max"], m["j_max"], m["s_max"])
        out = fourth_order_profile(m["distance"], *bounds, Ts, n_samples, m["t_out"])
        back = fourth_order_profile(-m["distance"], *bounds, Ts, n_samples, m["t_back"])
        prof = design_fourth_order(m["distance"], *bounds)
        if m["t_out"] + prof.duration > m["t_back"]:
            raise DesignError(f"{axis}: the return move starts before the forward move ends")
        cols.append(out + back)
    return np.column_stack(cols)
