"""Limits of the H-infinity synthesis: one BLAS thread around it, its size limit, and what
E11 cannot solve.

The generalised plant's matrices are small (tens of states), and on a loaded machine
multi-threaded BLAS on such matrices oversubscribes the cores (measured: several times slower
than one thread), so the design runs under :func:`blas_one_thread`; SB10DD costs ``O(n^3)``
per iteration, so :func:`require_hinf_size` refuses plants that cannot finish before any work.
A transmission zero of ``SP`` on the unit circle leaves E11 without a regular solution:
:func:`circle_zero_note` says so when SB10DD fails or stops at a level near its bound.
"""

from __future__ import annotations

import numpy as np

from mimoilc import _validate
from mimoilc.core.systems import StateSpaceModel
from mimoilc.core.threads import one_blas_thread
from mimoilc.hinf.plant import poly_fr

__all__ = ["blas_one_thread", "require_hinf_size"]

def blas_one_thread():
    """Context limiting every loaded BLAS (numpy's, scipy's, slycot's) to one thread.

    The shared limiter :func:`mimoilc.core.threads.one_blas_thread`: the libraries are
    inspected again after new extension modules were imported (so slycot's BLAS is limited
    too), entering it otherwise costs microseconds.

    Examples
    --------
    >>> from threadpoolctl import threadpool_info
    >>> with blas_one_thread():
    ...     print(all(i["num_threads"] == 1 for i in threadpool_info() if i["user_api"] == "blas"))
    True
    """
    return one_blas_thread()


def require_hinf_size(sp, preview: int, Q) -> None:
    """Refuse a generalised plant too large for the synthesis, before any work.

    Raises :class:`~mimoilc.errors.ResourceError` above :data:`mimoilc._validate.MAX_HINF_STATES`
    states.

    Parameters
    ----------
    sp : StateSpaceModel, p x q
    preview : int
        Preview [samples].
    Q : ZeroPhaseFilter or None
        Robustness filter.

    Raises
    ------
    ResourceError
        The generalised plant would have more than ``MAX_HINF_STATES`` states.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> sp = StateSpaceModel(0.5 * np.eye(200), np.ones((200, 1)), np.ones((1, 200)),
    ...                      np.zeros((1, 1)), 1e-3)
    >>> require_hinf_size(sp, 3, None)
    Traceback (most recent call last):
    ...
    mimoilc.errors.ResourceError: hinf: the generalised plant for preview 3 on a 200-state 1x1 SP...
    """
    q_states = 0 if Q is None else 2 * (len(getattr(Q, "a", [1])) - 1) * sp.shape[1]
    _validate.require_size(
        int(sp.n_states + preview * sp.shape[0] + q_states), _validate.MAX_HINF_STATES,
        f"hinf: the generalised plant for preview {preview} on a {sp.n_states}-state "
        f"{sp.shape[0]}x{sp.shape[1]} SP has about n = n_SP + preview p + n_Q states "
        "(SB10DD costs O(n^3) per iteration: minutes at 130)",
        "use a shorter --preview or reduce the model")


#: A transmission zero with ``| |z| - 1 | <=`` this counts as on the unit circle.
CIRCLE_ZERO_TOL = 1e-6


def circle_zero_note(sp1: StateSpaceModel, b: np.ndarray, a: np.ndarray,
                     is_identity: bool = False) -> str:
    """Why E11 has no regular solution when ``SP1`` has a zero on the unit circle ('' if none).

    At a transmission zero ``z0 = e^{j w0}`` of a square ``SP1``, ``SP1(z0) x = 0`` for a unit
    vector ``x``, so ``(z0^-p I - Lbar SP1) x = z0^-p x`` and ``|| W (z0^-p I - Lbar SP1) || >=
    |W(z0)|`` for every filter: the level cannot go below ``|W(z0)|``, and SB10DD's assumption
    A4 (``[A - z I, B1; C2, D21]`` of full row rank on the whole circle) fails there. SB10DD
    checks A4 at ``w = pi/2`` only; elsewhere its Riccati equations fail (info 6, 7) or it
    returns a controller at a level near the bound.

    Parameters
    ----------
    sp1 : StateSpaceModel
        The (delay-absorbed) plant handed to SB10DD.
    b, a : ndarray
        ``W = (b / a)^2``, coefficients in ascending powers of ``z^-1``.
    is_identity : bool
        ``Q = I`` (then ``L = 0`` attains the bound, ``|W| = 1``).

    Returns
    -------
    str
        One sentence for an error message, naming the zero where ``|W|`` is largest, its
        frequency, the bound and what the user can do; ``''`` without such a zero.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> sp = StateSpaceModel([[0.0]], [[1.0]], [[1.0]], [[1.0]], 1e-3)  # 1 + z^-1: zero at -1
    >>> circle_zero_note(sp, np.array([1.0]), np.array([1.0]), True)[:58]
    'SP has a transmission zero on the unit circle at z = -1 (w'
    """
    z = sp1.zeros() if sp1.shape[0] == sp1.shape[1] else np.zeros(0, complex)
    on = z[np.abs(np.abs(z) - 1.0) <= CIRCLE_ZERO_TOL]
    if on.size == 0:
        return ""
    w0 = np.abs(np.angle(on))
    mag = np.abs(poly_fr(b, w0) / poly_fr(a, w0)) ** 2
    i = int(np.argmax(mag))
    z0 = on[i]
    zs = f"{z0.real:.6g}" if abs(z0.imag) <= CIRCLE_ZERO_TOL else f"{z0:.6g}"
    more = f"; {on.size - 1} more on the circle" if on.size > 1 else ""
    bound = ("E11's cost is at least |Q| = 1 for every filter (L = 0 attains it)" if is_identity
             else f"the solved cost is at least |W| = {mag[i]:.6g} for every filter")
    return (f"SP has a transmission zero on the unit circle at z = {zs} (w = {w0[i]:.6g} "
            f"rad/sample{more}), where {bound}, so the problem has no regular solution; give a "
            "Q that vanishes there (a Butterworth q_c has Q(-1) = 0: --q-order N --q-cutoff WC; "
            "--q-tune starts Q from the ZPETC inverse) or model the actuator so that the hold's "
            "sampling zero moves off the circle")
