"""Where E6 is a verdict: for a diagonal (multi-loop) learning filter ``L`` only.

E6, ``sigma_max(Q (I - L diag(SP)))``, ignores the interaction of ``SP``; for a diagonal ``L``
it is the multi-loop criterion of the theory pages (Multi-loop ILC), for a non-diagonal (MIMO)
``L`` it is the condition of nothing: E3 (= E7) is. ``check``, ``frf check``, ``sweep`` and
:func:`mimoilc.fleet.robust_q` use these to refuse E6 as the verdict of a non-diagonal ``L``
and to print it as informative only beside another verdict.
"""

from __future__ import annotations

import numpy as np

from mimoilc.errors import OptionError

__all__ = ["E6_NOT_DIAGONAL", "is_diagonal_law", "require_criterion_applies"]

#: Why E6 is no verdict for a non-diagonal L (text and JSON ``E6_note``).
E6_NOT_DIAGONAL = ("E6 ignores interaction: it is the multi-loop criterion of a diagonal L; "
                   "this L is not diagonal, so E3 is its condition")


def _magnitudes(L) -> np.ndarray:
    """``|L|`` on 17 frequencies spread over ``(0, pi)``, or on a measured law's own grid."""
    data = getattr(L, "data", None)
    if data is not None and getattr(L, "w", None) is not None:  # an FRF (frf-inverse law)
        return np.abs(np.asarray(data))
    w = np.pi * (np.arange(1, 18) / 18.0) ** 1.3  # irregular: no accidental symmetry
    return np.abs(L.freqresp(w))


def is_diagonal_law(L, rtol: float = 1e-9) -> bool:
    """Whether ``L`` is diagonal (a multi-loop law): its off-diagonal responses vanish.

    A filter is checked on 17 frequencies spread over ``(0, pi)`` (a non-zero rational entry of
    the filter's order cannot vanish at all of them), an FRF (a law known on a grid, e.g. the
    frf-inverse law) on its own grid, relative to the largest ``|L|`` there.

    Parameters
    ----------
    L : PreviewFilter or FRF, q x p
        The learning filter.
    rtol : float
        Off-diagonal entries at most ``rtol max |L|`` count as zero.

    Returns
    -------
    bool
        False for a non-square ``L``.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.core.preview import PreviewFilter
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> diag = StateSpaceModel(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)),
    ...                        np.diag([2.0, 3.0]), 1.0)
    >>> full = StateSpaceModel(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)),
    ...                        np.array([[2.0, 0.1], [0.0, 3.0]]), 1.0)
    >>> is_diagonal_law(PreviewFilter(diag, 1)), is_diagonal_law(PreviewFilter(full, 1))
    (True, False)
    """
    n_out, n_in = L.shape
    if n_out != n_in:
        return False
    if n_out == 1:
        return True
    H = _magnitudes(L)
    off = H * (1.0 - np.eye(n_out))
    return bool(np.max(off) <= rtol * max(float(np.max(H)), np.finfo(float).tiny))


def require_criterion_applies(criterion: str, L) -> None:
    """Refuse E6 as the verdict of a non-diagonal ``L`` (:data:`E6_NOT_DIAGONAL`), before work.

    Parameters
    ----------
    criterion : str
        ``"E3"``, ``"E6"``, ``"E7"`` or ``"E8"``.
    L : PreviewFilter or FRF

    Raises
    ------
    OptionError
        ``criterion`` is E6 and ``L`` is not diagonal.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.core.preview import PreviewFilter
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> full = StateSpaceModel(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)),
    ...                        np.array([[2.0, 0.1], [0.0, 3.0]]), 1.0)
    >>> require_criterion_applies("E6", PreviewFilter(full, 1))
    Traceback (most recent call last):
    ...
    mimoilc.errors.OptionError: --criterion E6 is not a verdict for this L: E6 ignores interaction...
    """
    if str(criterion).upper() == "E6" and not is_diagonal_law(L):
        raise OptionError(f"--criterion E6 is not a verdict for this L: {E6_NOT_DIAGONAL}; "
                          "use E3 (or E7, the same condition)")
