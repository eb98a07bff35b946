"""Resource limits of the H-infinity synthesis: one BLAS thread around it, and its size limit.

The generalised plant's matrices are small (tens of states), and on a loaded machine
multi-threaded BLAS on such matrices oversubscribes the cores (measured: several times slower
than one thread), so the design runs under :func:`blas_one_thread`; SB10DD costs ``O(n^3)``
per iteration, so :func:`require_hinf_size` refuses plants that cannot finish before any work.
"""

from __future__ import annotations

from mimoilc import _validate
from mimoilc.core.threads import one_blas_thread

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
