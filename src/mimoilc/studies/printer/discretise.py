"""Exact zero-order-hold discretisation with an input delay (the printer's loop delay)."""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg

from mimoilc.core.systems import StateSpaceModel
from mimoilc.errors import DesignError, SamplingTimeError, ShapeError

__all__ = ["zoh_with_input_delay"]


def zoh_with_input_delay(A: Any, B: Any, C: Any, D: Any, Ts: float,
                         delay: float) -> StateSpaceModel:
    """Exact zero-order-hold discretisation of a continuous system with an input delay.

    With ``delay = d Ts + tau``, ``0 <= tau < Ts``, the input ``u[k]`` held over
    ``[k Ts, (k+1) Ts)`` reaches the plant during ``[k Ts + tau, (k+1) Ts + tau)``. Then
    ``x[k+1] = Phi x[k] + Gamma_0 u[k - d] + Gamma_1 u[k - d - 1]`` with ``Phi = e^{A Ts}``,
    ``Gamma_0 = int_0^{Ts - tau} e^{A s} ds B`` and
    ``Gamma_1 = e^{A (Ts - tau)} int_0^{tau} e^{A s} ds B``, each integral read off the matrix
    exponential of the augmented matrix ``[[A, B], [0, 0]]`` (Van Loan). The previous input is
    an extra state per input when ``tau > 0``, and ``d`` samples of pure delay add ``d`` states
    per input.

    Parameters
    ----------
    A, B, C, D : array_like
        Continuous-time model, shapes (n, n), (n, q), (p, n), (p, q).
    Ts : float
        Sampling time [s], ``> 0``.
    delay : float
        Input delay [s], ``>= 0``.

    Returns
    -------
    StateSpaceModel
        ``n + q (d + [tau > 0])`` states. The feedthrough ``D`` acts on ``u[k]`` only when
        ``delay = 0``; with a delay it acts on the delayed input and is not allowed (use a
        strictly proper model).

    Raises
    ------
    SamplingTimeError
        ``Ts <= 0``.
    DesignError
        Negative delay, or nonzero ``D`` together with a delay.

    Examples
    --------
    An integrator with half a sample of delay: the held previous input is one extra state and the
    input splits evenly, ``Gamma_0 = Gamma_1 = Ts / 2``:

    >>> g = zoh_with_input_delay([[0.0]], [[1.0]], [[1.0]], [[0.0]], 1.0, 0.5)
    >>> g.A.tolist(), g.B.tolist()
    ([[1.0, 0.5], [0.0, 0.0]], [[0.5], [1.0]])
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.atleast_2d(np.asarray(B, dtype=float))
    C = np.atleast_2d(np.asarray(C, dtype=float))
    D = np.atleast_2d(np.asarray(D, dtype=float))
    n, q = B.shape
    p = C.shape[0]
    if A.shape != (n, n) or C.shape != (p, n) or D.shape != (p, q):
        raise ShapeError(f"inconsistent shapes A {A.shape}, B {B.shape}, C {C.shape}, D {D.shape}")
    Ts = float(Ts)
    if not np.isfinite(Ts) or Ts <= 0:
        raise SamplingTimeError(f"sampling time must be a positive number of seconds, got {Ts!r}")
    delay = float(delay)
    if not np.isfinite(delay) or delay < 0:
        raise DesignError(f"input delay must be >= 0 s, got {delay!r}")
    d = int(np.floor(delay / Ts + 1e-12))
    tau = delay - d * Ts
    if tau < 1e-12 * Ts:
        tau = 0.0
    if (d > 0 or tau > 0) and np.any(D != 0):
        raise DesignError("a delayed input with direct feedthrough D != 0 is not supported")

    def integrals(t: float):
        Z = np.zeros((n + q, n + q))
        Z[:n, :n] = A
        Z[:n, n:] = B
        E = scipy.linalg.expm(Z * t)
        return E[:n, :n], E[:n, n:]

    Phi, Gam = integrals(Ts)
    if tau == 0.0:
        model = StateSpaceModel(Phi, Gam, C, D, Ts)
    else:
        E_h, Gam0 = integrals(Ts - tau)
        _, Gam_tau = integrals(tau)
        Gam1 = E_h @ Gam_tau
        Ad = np.block([[Phi, Gam1], [np.zeros((q, n)), np.zeros((q, q))]])
        Bd = np.vstack([Gam0, np.eye(q)])
        Cd = np.hstack([C, np.zeros((p, q))])
        model = StateSpaceModel(Ad, Bd, Cd, D, Ts)
    if d > 0:
        model = model @ StateSpaceModel.delay(d, q, Ts)
    return model
