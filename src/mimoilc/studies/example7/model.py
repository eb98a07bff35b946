"""The source's 2x2 numerical example (tutorial: Studies): interaction that multi-loop ILC misses.

    G(z) = [ k1 (z - 0.73) / (z (z - 0.97))    k2 (z - 0.97) / (z (z - 0.73)) ]
           [ k2 (z - 0.97) / (z (z - 0.73))    k1 (z - 0.73) / (z (z - 0.97)) ]

with ``G11(1) = 1`` and ``G12(-1) = 1``, so ``k1 = 0.03 / 0.27 = 1/9`` and
``k2 = -1.73 / 1.97``. ``G`` plays the role of ``SP`` (``S = I``: the reference is the trial-0
error). It has one unstable transmission zero near ``z = 1.10``, invisible in every element.
"""

from __future__ import annotations

import numpy as np

from mimoilc.core.systems import StateSpaceModel

__all__ = ["K1", "K2", "example7_plant", "example7_reference", "PUBLISHED_CUTOFF"]

#: ``G11(1) = k1 (1 - 0.73) / (1 - 0.97) = 1``
K1 = (1 - 0.97) / (1 - 0.73)
#: ``G12(-1) = k2 (-1 - 0.97) / ((-1) (-1 - 0.73)) = 1``
K2 = (-1.0) * (-1 - 0.73) / (-1 - 0.97)

#: Cut-off of the source's Butterworth Q as printed in our copy [rad/sample]; likely a misprint
#: of 0.02 pi (tutorial: Studies). Shown beside the derived value, never used.
PUBLISHED_CUTOFF = 0.2 * np.pi


def example7_plant(Ts: float = 1.0) -> StateSpaceModel:
    """``G`` of the example as a minimal discrete state-space model.

    Parameters
    ----------
    Ts : float
        Sample time [s] (1 s in the source).

    Returns
    -------
    StateSpaceModel
        ``2 x 2``, four states.

    Examples
    --------
    >>> from mimoilc.studies.example7.model import example7_plant
    >>> G = example7_plant()
    >>> G.shape, round(float(G.freqresp([0.0])[0, 0, 0].real), 12)
    ((2, 2), 1.0)
    """
    def elem(k, zero, pole):
        return StateSpaceModel.from_zpk([zero], [0.0, pole], k, Ts)

    g11 = elem(K1, 0.73, 0.97)
    g12 = elem(K2, 0.97, 0.73)
    return StateSpaceModel.from_blocks([[g11, g12], [g12, g11]])


def example7_reference(n_samples: int = 1000) -> np.ndarray:
    """A smooth repeated reference for both channels, shape ``(n_samples, 2)``.

    Channel 1 is a raised-cosine rise to 1 and back; channel 2 the same move, half as large and
    later, so that both the sum and the difference directions of ``G`` are excited.

    Parameters
    ----------
    n_samples : int
        Samples per trial.

    Returns
    -------
    ndarray, shape (n_samples, 2)

    Examples
    --------
    >>> from mimoilc.studies.example7.model import example7_reference
    >>> r = example7_reference(1000)
    >>> r.shape, round(float(r[:, 0].max()), 6), round(float(r[:, 1].max()), 6)
    ((1000, 2), 1.0, 0.5)
    """
    t = np.arange(n_samples) / n_samples

    def bump(t0, t1):
        x = np.clip((t - t0) / (t1 - t0), 0, 1)
        return 0.5 * (1 - np.cos(2 * np.pi * x))

    return np.column_stack([bump(0.1, 0.7), 0.5 * bump(0.3, 0.9)])
