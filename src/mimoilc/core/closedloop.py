"""The feedback loop that ILC acts on: sensitivity ``S`` and process sensitivity ``SP`` (E1).

With plant ``P`` (p x q) and feedback ``C`` (q x p) in negative feedback, feedforward ``f`` added
at the plant input and error ``e = r - y``::

        r --->(+)--e--> C --->(+)---> P ---+---> y
               ^ -               ^ f       |
               +-------------------------- +

    e = S r - SP f,   S = (I + P C)^-1,   SP = S P.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mimoilc.core.systems import StateSpaceModel, as_model, check_same_ts
from mimoilc.errors import ShapeError, UnstableSystemError

__all__ = ["ClosedLoop", "closed_loop"]


@dataclass(frozen=True, eq=False)
class ClosedLoop:
    """A stabilised feedback loop.

    Attributes
    ----------
    P, C : StateSpaceModel
        Plant (p x q) and controller (q x p).
    S : StateSpaceModel
        Sensitivity ``(I + P C)^-1``, p x p, minimal.
    SP : StateSpaceModel
        Process sensitivity ``(I + P C)^-1 P``, p x q, minimal.
    closed_loop_poles : ndarray
        Poles of the full interconnection (internal stability).

    Examples
    --------
    >>> import numpy as np
    >>> import mimoilc as mi
    >>> P = mi.StateSpaceModel.from_zpk([], [0.9], 0.1, 1e-3)   # 0.1 / (z - 0.9)
    >>> loop = mi.closed_loop(P, mi.StateSpaceModel.gain(2.0, 1e-3))
    >>> np.round(loop.closed_loop_poles.real, 9)   # z - 0.9 + 2 * 0.1 = 0
    array([0.7])
    >>> round(float(loop.S.freqresp([0.0])[0, 0, 0].real), 9)   # S(1) = 1 / (1 + 2 P(1)) = 1/3
    0.333333333
    """

    P: StateSpaceModel
    C: StateSpaceModel
    S: StateSpaceModel
    SP: StateSpaceModel
    closed_loop_poles: np.ndarray

    @property
    def Ts(self) -> float:
        return self.P.Ts


def closed_loop(P, C, *, stability_tol: float = 1e-9) -> ClosedLoop:
    """Close the loop of ``P`` and ``C`` and return ``S`` and ``SP`` (E1).

    Parameters
    ----------
    P : model, p x q, discrete time
    C : model, q x p, same ``Ts``
    stability_tol : float
        The loop counts as stable when every closed-loop pole has ``|z| < 1 - stability_tol``.

    Raises
    ------
    SamplingTimeError, ShapeError
        Mismatched ``Ts`` or dimensions; ``I + D_P D_C`` singular (algebraic loop).
    UnstableSystemError
        The closed loop is not (internally) stable; the message gives the largest pole modulus.

    Examples
    --------
    >>> import numpy as np
    >>> import mimoilc as mi
    >>> P = mi.StateSpaceModel.from_zpk([], [0.9], 0.1, 1e-3)
    >>> loop = mi.closed_loop(P, mi.StateSpaceModel.gain(2.0, 1e-3))
    >>> round(float(loop.SP.freqresp(np.array([0.0]))[0, 0, 0].real), 6)  # P(1) / (1 + 2 P(1))
    0.333333
    """
    P = as_model(P)
    C = as_model(C)
    check_same_ts(P.Ts, C.Ts)
    p, q = P.shape
    if C.shape != (q, p):
        raise ShapeError(f"controller must be {q} x {p} for a {p} x {q} plant, got {C.shape}")
    nP, nC = P.n_states, C.n_states
    M = np.eye(p) + P.D @ C.D
    if np.linalg.cond(M) > 1e12:
        raise ShapeError("I + D_P D_C is singular: the loop has an algebraic loop")
    Mi = np.linalg.inv(M)
    # e = Mi (r - Cp xP - Dp Cc xC - Dp f);  u = Cc xC + Dc e + f
    Ce = np.hstack([-Mi @ P.C, -Mi @ P.D @ C.C])  # e from states
    Dre, Dfe = Mi, -Mi @ P.D  # e from r and f
    Cu = np.hstack([np.zeros((q, nP)), C.C]) + C.D @ Ce
    Dru, Dfu = C.D @ Dre, np.eye(q) + C.D @ Dfe
    A = np.block([[P.A, np.zeros((nP, nC))], [np.zeros((nC, nP)), C.A]])
    A = A + np.vstack([P.B @ Cu, C.B @ Ce])
    Br = np.vstack([P.B @ Dru, C.B @ Dre])
    Bf = np.vstack([P.B @ Dfu, C.B @ Dfe])
    poles = np.linalg.eigvals(A) if A.size else np.zeros(0, complex)
    rho = float(np.max(np.abs(poles))) if poles.size else 0.0
    if rho >= 1.0 - stability_tol:
        raise UnstableSystemError(
            f"closed loop of P and C is unstable: largest pole modulus {rho:.6g} >= 1"
        )
    S = StateSpaceModel(A, Br, Ce, Dre, P.Ts).minimal()
    SP = StateSpaceModel(A, -Bf, Ce, -Dfe, P.Ts).minimal()
    return ClosedLoop(P, C, S, SP, poles)
