"""Integral action in the loop: the factor ``D`` of ``SP = D G~`` and its exact inverse.

With a diagonal controller that integrates in some loops, ``C = C0 D^-1`` with
``D = diag(d_i)``, ``d_i = (1 - z^-1)^{k_i}`` (``k_i = 1`` for a PI/PID loop, ``0`` for a loop
without integral action), the process sensitivity factors as

    SP = (I + P C0 D^-1)^-1 P = D (D + P C0)^-1 P = D G~,

``G~`` stable (the loop is). Row ``i`` of ``SP`` vanishes at ``z = 1`` to order ``k_i``. The
learning filters of :mod:`mimoilc.inversion` and :mod:`mimoilc.hinf` invert this factor exactly
instead of zero-phase compensating it: they design ``L~`` for ``G~`` and return
``L = L~ D^-1``, where ``D^-1 = diag(1 / (1 - z^-1)^{k_i})`` is a running sum of the error of each
integrating loop over the trial. ``L SP = L~ G~``: criteria evaluate this product in the
factored form (:func:`deflate`), never as ``inf * 0`` at ``w = 0``.

The running sum is harmless on a finite trial without noise (it sums a finite signal); with
measurement noise the feedforward random-walks: :meth:`IntegratorFactor.noise_gain` is the
standard deviation at the end of an ``N``-sample trial of ``D^-1`` applied to unit white noise.

The factor is found from ``SP`` alone (:func:`split_integrators`): a row ``i`` with
``SP_i(1) = 0`` (to a relative tolerance) is divided by ``1 - z^-1`` with an exact state-space
identity (same ``A``, no new states), repeated while the row still vanishes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from mimoilc.core.systems import StateSpaceModel, as_model
from mimoilc.errors import DesignError, ShapeError

__all__ = ["IntegratorFactor", "split_integrators", "deflate", "deflate_response",
           "running_sum_noise_gain", "zero_report"]

#: A row counts as vanishing at ``z = 1`` when ``|SP_i(1)| <= ZERO_AT_ONE_RTOL * max_w |SP_i|``.
ZERO_AT_ONE_RTOL = 1e-9


def running_sum_noise_gain(n_samples: int, order: int = 1) -> float:
    """Standard deviation at sample ``N - 1`` of ``(1 - z^-1)^-order`` on unit white noise.

    From zero state it is ``sqrt(sum_{j < N} C(j + order - 1, order - 1)^2)``.

    ``sqrt(N)`` for a single running sum (a random walk).

    Parameters
    ----------
    n_samples : int
        Trial length ``N`` [samples], ``>= 1``.
    order : int
        Number of cascaded running sums (``k`` of ``(1 - z^-1)^-k``), ``>= 0``.

    Returns
    -------
    float

    Examples
    --------
    >>> running_sum_noise_gain(100)
    10.0
    """
    n = int(n_samples)
    if n < 1 or int(order) < 0:
        raise ShapeError("n_samples must be >= 1 and order >= 0")
    if order == 0:
        return 1.0
    if n > _DIRECT_MAX:  # the sum is a polynomial of degree 2 order - 1 in N: no N-sized array
        return _noise_gain_polynomial(n, int(order))
    h = np.ones(n)
    for _ in range(int(order) - 1):
        h = np.cumsum(h)
    return float(np.sqrt(np.sum(h ** 2)))


#: Longest trial whose running-sum noise gain is summed over an array (beyond: exact integers).
_DIRECT_MAX = 1_000_000


def _noise_gain_polynomial(n: int, order: int) -> float:
    """``sqrt(sum_{j < n} C(j + order - 1, order - 1)^2)`` by exact Lagrange interpolation of
    the sum (a polynomial of degree ``2 order - 1`` in ``n``) through ``n = 1 .. 2 order``."""
    pts = range(1, 2 * order + 1)
    vals = [sum(math.comb(j + order - 1, order - 1) ** 2 for j in range(m)) for m in pts]
    total = Fraction(0)
    for i, xi in enumerate(pts):
        term = Fraction(vals[i])
        for xj in pts:
            if xj != xi:
                term *= Fraction(n - xj, xi - xj)
        total += term
    s = int(total)  # an integer: a sum of squared binomials
    return math.sqrt(s) if s < 2 ** 1000 else math.exp(0.5 * math.log(s))


@dataclass(frozen=True, eq=False)
class IntegratorFactor:
    """``D = diag((1 - z^-1)^{k_i})``: the integrators of the loop, per output channel of ``SP``.

    Attributes
    ----------
    multiplicity : tuple of int
        ``k_i >= 0`` per channel (length ``p``); ``0`` for a loop without integral action.
    Ts : float
        Sampling time [s].

    Examples
    --------
    >>> import numpy as np
    >>> F = IntegratorFactor((1, 0), Ts=1e-3)   # a running sum in loop 1, none in loop 2
    >>> F.response([np.pi]).real   # d_1 = 1 - e^{-j pi} = 2, d_2 = 1
    array([[2., 1.]])
    >>> F.is_trivial, F.noise_gain(100)   # sqrt(100) for one running sum
    (False, 10.0)
    """

    multiplicity: tuple
    Ts: float

    def __post_init__(self) -> None:
        k = tuple(int(x) for x in self.multiplicity)
        if not k or min(k) < 0:
            raise ShapeError("multiplicities must be integers >= 0, one per channel")
        object.__setattr__(self, "multiplicity", k)

    @property
    def n_channels(self) -> int:
        return len(self.multiplicity)

    @property
    def channels(self) -> tuple:
        """Channels with integral action (``k_i > 0``)."""
        return tuple(i for i, k in enumerate(self.multiplicity) if k)

    @property
    def is_trivial(self) -> bool:
        """True when no channel integrates (``D = I``)."""
        return not any(self.multiplicity)

    def response(self, w) -> np.ndarray:
        """``d_i(e^{jw})`` per channel, shape ``(n_freq, p)`` (complex)."""
        w = np.atleast_1d(np.asarray(w, dtype=float))
        d = 1.0 - np.exp(-1j * w)
        return d[:, None] ** np.asarray(self.multiplicity)[None, :]

    def inverse_model(self) -> StateSpaceModel:
        """``D^-1 = diag(1 / (1 - z^-1)^{k_i})``: causal running sums, one state per integrator."""
        out = None
        for k in self.multiplicity:
            blk = StateSpaceModel.gain(np.eye(1), self.Ts)
            one = StateSpaceModel(np.eye(1), np.eye(1), np.eye(1), np.eye(1), self.Ts)
            for _ in range(k):
                blk = one @ blk
            out = blk if out is None else out.append(blk)
        return out

    def noise_gain(self, n_samples: int) -> float:
        """Largest :func:`running_sum_noise_gain` over the channels (1 if none integrates)."""
        return max(running_sum_noise_gain(n_samples, k) for k in self.multiplicity)

    def as_dict(self) -> dict:
        """JSON fields: the integrating channels and their multiplicities."""
        return {"integrating_channels": list(self.channels),
                "multiplicity": list(self.multiplicity)}

    @staticmethod
    def join(factors) -> IntegratorFactor:
        """``diag(D_1, D_2, ...)`` of per-block factors (same ``Ts``)."""
        factors = list(factors)
        return IntegratorFactor(sum((f.multiplicity for f in factors), ()), factors[0].Ts)


def _row_scale(model: StateSpaceModel, n_grid: int = 257) -> np.ndarray:
    """``max_w |row i|`` on a coarse grid, shape ``(p,)`` (the reference for 'vanishes')."""
    w = np.linspace(0.0, np.pi, n_grid)
    R = np.abs(model.freqresp(w))
    return np.max(R, axis=(0, 2))


def _divide_rows(model: StateSpaceModel, rows) -> StateSpaceModel:
    """Rows ``rows`` of ``model`` divided by ``1 - z^-1``, assuming they vanish at ``z = 1``.

    With ``B' = (I - A)^-1 B``: ``G_i(z) = (1 - z) C_i (zI - A)^-1 B'`` when ``G_i(1) = 0``, so
    ``G_i / (1 - z^-1) = -C_i A (zI - A)^-1 B' + D_i``; the other rows are
    ``C_j (I - A) (zI - A)^-1 B' + D_j``. Same ``A``: no new states, no cancellation to find.
    """
    A, B, C, D = model.A, model.B, model.C.copy(), model.D.copy()
    n = model.n_states
    rows = list(rows)
    if n == 0:  # a static gain that vanishes is zero: nothing to divide
        raise DesignError("a static row of SP vanishes identically: nothing to invert")
    Bp = np.linalg.solve(np.eye(n) - A, B)
    Cn = C @ (np.eye(n) - A)
    Cn[rows] = -C[rows] @ A
    # the feedthrough -C_i B' equals D_i exactly when G_i(1) = C_i B' + D_i = 0 (d_i(inf) = 1):
    # keep D_i, so that rounding in G_i(1) cannot turn a strictly proper row biproper
    return StateSpaceModel(A, Bp, Cn, D, model.Ts)


def split_integrators(model, *, rtol: float = ZERO_AT_ONE_RTOL,
                      max_order: int = 3) -> tuple[StateSpaceModel, IntegratorFactor]:
    """Factor ``SP = D G~`` with ``D = diag((1 - z^-1)^{k_i})`` (see the module docstring).

    Parameters
    ----------
    model : model, p x q, stable
        Process sensitivity ``SP``.
    rtol : float
        Row ``i`` vanishes at ``z = 1`` when ``|SP_i(1)| <= rtol max_w |SP_i(e^{jw})|``.
    max_order : int
        Largest ``k_i`` looked for.

    Returns
    -------
    (G~, factor) : StateSpaceModel (p x q, same states as ``model``), IntegratorFactor
        ``G~ = model`` and a trivial factor when no row vanishes at ``z = 1``.

    Examples
    --------
    >>> g = StateSpaceModel.from_zpk([1.0], [0.5, 0.2], 1.0, 1e-3)   # (z - 1)/((z-.5)(z-.2))
    >>> gt, f = split_integrators(g)
    >>> f.multiplicity
    (1,)
    >>> bool(np.allclose(gt.freqresp([0.3])[0] * (1 - np.exp(-0.3j)), g.freqresp([0.3])[0]))
    True
    """
    g = as_model(model)
    p = g.n_outputs
    k = np.zeros(p, dtype=int)
    if g.n_states == 0:
        return g, IntegratorFactor(tuple(k), g.Ts)
    scale = _row_scale(g)
    scale = np.where(scale > 0, scale, 1.0)
    for _ in range(int(max_order)):
        at1 = np.abs(g.evaluate(1.0)[0])
        rows = [i for i in range(p) if np.max(at1[i]) <= rtol * scale[i]]
        if not rows:
            break
        if not np.all(np.isfinite(at1)):  # a pole at z = 1 (unstable model): not our case
            break
        g = _divide_rows(g, rows)
        k[rows] += 1
    return g, IntegratorFactor(tuple(int(x) for x in k), g.Ts)


def deflate(model, factor: IntegratorFactor, *, rtol: float = 1e-6) -> StateSpaceModel | None:
    """``D^-1 M`` for a model ``M`` whose rows vanish at ``z = 1`` as ``D`` says.

    Used to evaluate ``L M`` in factored form for a learning filter ``L = L~ D^-1`` on any plant
    of the same loop structure (true plant, sensitivity ``S``). Returns ``None`` when a row that
    ``D`` divides does not vanish at ``z = 1`` (then ``L M`` is unbounded at ``w = 0``).

    Parameters
    ----------
    model : model, p x k
        ``M`` (any model with ``p`` outputs).
    factor : IntegratorFactor
        ``D``, ``p`` channels.
    rtol : float
        A row vanishes at ``z = 1`` when ``|M_i(1)| <= rtol max_w |M_i|``.

    Returns
    -------
    StateSpaceModel or None

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> M = StateSpaceModel.from_zpk([1.0], [0.5], 1.0, 1e-3)   # (z - 1) / (z - 0.5)
    >>> F = IntegratorFactor((1,), Ts=1e-3)
    >>> g = deflate(M, F)   # (z - 1) / (z - 0.5) / (1 - z^-1) = z / (z - 0.5): 2 at z = 1
    >>> complex(g.freqresp([0.0])[0, 0, 0])
    (2+0j)
    >>> w = 0.3
    >>> bool(np.isclose(g.freqresp([w])[0, 0, 0], M.freqresp([w])[0, 0, 0] / (1 - np.exp(-1j * w))))
    True
    >>> deflate(StateSpaceModel.from_zpk([], [0.5], 1.0, 1e-3), F) is None   # no zero at z = 1
    True
    """
    g = as_model(model)
    if factor.n_channels != g.n_outputs:
        raise ShapeError(f"integrator factor has {factor.n_channels} channels, the model "
                         f"{g.n_outputs} outputs")
    if factor.is_trivial:
        return g
    if g.n_states == 0:
        return None
    scale = _row_scale(g)
    scale = np.where(scale > 0, scale, 1.0)
    remaining = np.array(factor.multiplicity)
    while np.any(remaining):
        rows = [i for i in range(g.n_outputs) if remaining[i]]
        at1 = np.abs(g.evaluate(1.0)[0])
        if not np.all(np.isfinite(at1)) or any(np.max(at1[i]) > rtol * scale[i] for i in rows):
            return None
        g = _divide_rows(g, rows)
        remaining[rows] -= 1
    return g


def deflate_response(data: np.ndarray, w: np.ndarray, factor: IntegratorFactor) -> np.ndarray:
    """``D^-1 M`` on a grid for frequency data ``M`` (``(n_freq, p, k)``), ``w = 0`` refused.

    Row ``i`` is divided by ``d_i(e^{jw})``; ``w = 0`` has no value from data alone.

    Parameters
    ----------
    data : ndarray, shape (n_freq, p, k)
        Frequency response of ``M``.
    w : ndarray, shape (n_freq,)
        Grid [rad/sample].
    factor : IntegratorFactor

    Returns
    -------
    ndarray, shape (n_freq, p, k)

    Raises
    ------
    DesignError
        ``w = 0`` on the grid while ``D`` is not trivial.

    Examples
    --------
    >>> import numpy as np
    >>> F = IntegratorFactor((1, 0), Ts=1e-3)
    >>> deflate_response(np.ones((1, 2, 1)), np.array([np.pi]), F)[0, :, 0].real   # rows / (2, 1)
    array([0.5, 1. ])
    >>> deflate_response(np.ones((1, 2, 1)), np.array([0.0]), F)
    Traceback (most recent call last):
    ...
    mimoilc.errors.DesignError: ...
    """
    if factor.is_trivial:
        return data
    w = np.asarray(w, dtype=float)
    if np.any(w == 0.0):
        raise DesignError(
            "the learning filter integrates (L = L~ D^-1 has a pole at z = 1) and the frequency "
            "data has a point at w = 0, where L SP is a limit that data cannot give: drop the "
            "w = 0 point"
        )
    return data / factor.response(w)[:, :, None]


def zero_report(factor: IntegratorFactor | None, compensated, how: str) -> dict:
    """The ``inverted_zeros`` / ``compensated_zeros`` fields of a design's JSON.

    Parameters
    ----------
    factor : IntegratorFactor or None
        The zeros at ``z = 1`` inverted exactly (running sums in ``L``).
    compensated : array_like of complex
        Zeros on or outside the unit circle that the design compensates.
    how : str
        How they are compensated (e.g. ``"zero phase (E10)"``).

    Examples
    --------
    >>> r = zero_report(IntegratorFactor((1, 0), Ts=1e-3), [-1.0], "zero phase (E10)")
    >>> r["inverted_zeros"]["at_z_1_per_channel"], r["compensated_zeros"]["zeros"]
    ([1, 0], [(-1+0j)])
    """
    k = (0,) if factor is None else factor.multiplicity
    return {
        "inverted_zeros": {
            "at_z_1_per_channel": list(k),
            "how": "exactly: SP = D G~, L = L~ D^-1 with D^-1 = 1/(1 - z^-1) per zero at z = 1 "
                   "(a running sum of that channel's error)",
        },
        "compensated_zeros": {"zeros": [complex(z) for z in np.atleast_1d(compensated)],
                              "how": how},
    }
