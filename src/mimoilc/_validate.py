"""One validation layer: every check of a user-supplied value lives here.

Each validator returns the cleaned value or raises a typed :class:`~mimoilc.errors.MimoIlcError`
subclass with a message that names the argument, the value and what was expected:
:class:`~mimoilc.errors.OptionError` for bad option values, :class:`~mimoilc.errors.ShapeError`
for dimensions, :class:`~mimoilc.errors.NonFiniteError` for NaN/inf,
:class:`~mimoilc.errors.UnstableSystemError` for unstable systems and
:class:`~mimoilc.errors.ResourceError` for work that would not fit.
"""

from __future__ import annotations

import numbers
import os
from collections.abc import Iterable
from typing import Any

import numpy as np

from mimoilc.errors import (
    NonFiniteError,
    OptionError,
    ResourceError,
    SamplingTimeError,
    ShapeError,
    UnstableSystemError,
)

__all__ = [
    "positive",
    "nonnegative",
    "integer",
    "preview",
    "choice",
    "finite_array",
    "require_stable",
    "require_memory",
    "require_size",
    "check_same_ts",
    "check_signal",
    "MEMORY_LIMIT_BYTES",
    "MEMORY_LIMIT_VARIABLE",
    "memory_limit",
    "require_exact_states",
    "MAX_EXACT_STATES",
    "MAX_HINF_STATES",
    "MAX_CONVEX_FREQUENCIES",
]

#: Largest single allocation mimoilc plans before refusing (bytes); 8 GiB. The environment
#: variable :data:`MEMORY_LIMIT_VARIABLE` (in GiB) raises or lowers it (:func:`memory_limit`).
MEMORY_LIMIT_BYTES = 8 * 2**30
#: Name of the environment variable that sets the memory limit [GiB].
MEMORY_LIMIT_VARIABLE = "MIMOILC_MEMORY_LIMIT_GIB"


def memory_limit() -> float:
    """The memory limit [bytes]: ``$MIMOILC_MEMORY_LIMIT_GIB`` GiB if set, else 8 GiB.

    Raises
    ------
    OptionError
        The variable is set but is not a positive number.

    Examples
    --------
    >>> import os
    >>> memory_limit() == float(os.environ.get("MIMOILC_MEMORY_LIMIT_GIB", 8)) * 2**30
    True
    """
    text = os.environ.get(MEMORY_LIMIT_VARIABLE, "").strip()
    if not text:
        return float(MEMORY_LIMIT_BYTES)
    try:
        gib = float(text)
    except ValueError:
        gib = float("nan")
    if not (np.isfinite(gib) and gib > 0):
        raise OptionError(f"{MEMORY_LIMIT_VARIABLE} must be a positive number of GiB, "
                          f"got {text!r}")
    return gib * 2**30


def _number(x: Any, name: str, *, integral: bool = False) -> float | int:
    """The one parsing path of a scalar option: a finite real (``integral``: an integer, exact
    for Python and numpy integers, else a float with no fractional part)."""
    if isinstance(x, (bool, np.bool_, str, bytes)):
        raise OptionError(f"{name} must be {'an integer' if integral else 'a number'}, got {x!r}")
    if integral and isinstance(x, numbers.Integral):
        return int(x)
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise OptionError(f"{name} must be a number, got {x!r}") from None
    if not np.isfinite(v):
        raise NonFiniteError(f"{name} must be finite, got {x!r}")
    if integral:
        if v != int(v):
            raise OptionError(f"{name} must be an integer, got {x!r}")
        return int(v)
    return v


def _bounded(v, x: Any, name: str, low=None, high=None, *, strict: bool = False):
    """``v`` (parsed from ``x``) if ``low <= v <= high`` (``low < v`` with ``strict``)."""
    if low is not None and (v <= low if strict else v < low):
        raise OptionError(f"{name} must be {'>' if strict else '>='} {low}, got {x!r}")
    if high is not None and v > high:
        raise OptionError(f"{name} must be <= {high}, got {x!r}")
    return v


def positive(x: Any, name: str) -> float:
    """``float(x)`` if a finite number ``> 0``.

    Parameters
    ----------
    x : object
        The value.
    name : str
        Its name in the message.

    Examples
    --------
    >>> positive(1e-3, "Ts")
    0.001
    """
    return _bounded(_number(x, name), x, name, 0, strict=True)


def nonnegative(x: Any, name: str) -> float:
    """``float(x)`` if a finite number ``>= 0``.

    Parameters
    ----------
    x : object
        The value.
    name : str
        Its name in the message.

    Examples
    --------
    >>> nonnegative(0, "damping")
    0.0
    >>> nonnegative(-1, "damping")
    Traceback (most recent call last):
    ...
    mimoilc.errors.OptionError: damping must be >= 0, got -1
    """
    return _bounded(_number(x, name), x, name, 0)


def integer(x: Any, name: str, *, minimum: int | None = None,
            maximum: int | None = None) -> int:
    """``int(x)`` if ``x`` is an integral number within ``[minimum, maximum]``.

    Parameters
    ----------
    x : object
        The value.
    name : str
        Its name in the message.
    minimum, maximum : int, optional
        Inclusive bounds.

    Examples
    --------
    >>> integer(3.0, "order", minimum=1)
    3
    """
    return _bounded(_number(x, name, integral=True), x, name, minimum, maximum)


def preview(x: Any, name: str = "preview") -> int:
    """A preview in samples: an integer ``>= 0``.

    Parameters
    ----------
    x : object
        The preview [samples].
    name : str
        Its name in the message.

    Examples
    --------
    >>> preview(4.0)
    4
    >>> preview(2.5)
    Traceback (most recent call last):
    ...
    mimoilc.errors.OptionError: preview must be an integer, got 2.5
    """
    return integer(x, name, minimum=0)


def choice(x: Any, choices: Iterable[str], name: str) -> str:
    """``x`` if it is one of ``choices`` (case-sensitive), else :class:`OptionError`.

    Parameters
    ----------
    x : object
        The value.
    choices : iterable of str
        The allowed values.
    name : str
        Its name in the message.

    Examples
    --------
    >>> choice("zoh", ["zoh", "tustin"], "method")
    'zoh'
    >>> choice("ZOH", ["zoh", "tustin"], "method")
    Traceback (most recent call last):
    ...
    mimoilc.errors.OptionError: method must be one of 'zoh', 'tustin'; got 'ZOH'
    """
    choices = tuple(choices)
    if x not in choices:
        raise OptionError(f"{name} must be one of {', '.join(map(repr, choices))}; got {x!r}")
    return x


def finite_array(x: Any, name: str, *, dtype=float) -> np.ndarray:
    """``np.asarray(x, dtype)`` refusing strings, objects, complex (for real dtype) and NaN/inf.

    Parameters
    ----------
    x : array_like
        The values.
    name : str
        Its name in the message.
    dtype : numpy dtype
        Target type (float by default).

    Examples
    --------
    >>> finite_array([1, 2], "w")
    array([1., 2.])
    >>> finite_array([1.0, float("nan")], "w")
    Traceback (most recent call last):
    ...
    mimoilc.errors.NonFiniteError: w contains NaN or inf
    """
    a = np.asarray(x)
    if a.dtype.kind in "USOV":
        raise OptionError(f"{name} must be numeric, got an array of {a.dtype}")
    if np.dtype(dtype).kind == "f" and a.dtype.kind == "c":
        if np.any(np.imag(a) != 0):
            raise OptionError(f"{name} must be real, got complex values")
        a = np.real(a)
    try:
        a = a.astype(dtype)
    except (TypeError, ValueError):
        raise OptionError(f"{name} must be numeric") from None
    if not np.all(np.isfinite(a)):
        raise NonFiniteError(f"{name} contains NaN or inf")
    return a


#: Hidden (uncontrollable or unobservable) modes up to this far outside the unit circle are
#: taken as rounding of a cancelled integrator: the minimal realisation is offered instead.
HIDDEN_ON_CIRCLE = 1e-6


def require_stable(model: Any, what: str = "system") -> None:
    """Raise :class:`UnstableSystemError` unless ``model`` (a ``StateSpaceModel``) is Schur stable.

    Parameters
    ----------
    model : StateSpaceModel
        The system.
    what : str
        What it is, for the message.

    Examples
    --------
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> require_stable(StateSpaceModel.from_zpk([], [0.5], 1.0, 1e-3), "P")
    >>> require_stable(StateSpaceModel.from_zpk([], [1.5], 1.0, 1e-3), "P")
    Traceback (most recent call last):
    ...
    mimoilc.errors.UnstableSystemError: P is unstable (largest pole modulus 1.5 >= 1): ...
    """
    if not model.is_stable():
        r = model.spectral_radius()
        where = (f"largest pole modulus {r:.6g} >= 1" if r >= 1.0 + HIDDEN_ON_CIRCLE else
                 f"largest pole modulus {r!r}, not below 1 - 1e-10")
        hidden = model.minimal() if r < 1.0 + HIDDEN_ON_CIRCLE else None
        if hidden is not None and hidden.n_states < model.n_states and hidden.is_stable():
            raise UnstableSystemError(
                f"{what} is not stable as realised ({where}), but its minimal realisation "
                f"({hidden.n_states} of {model.n_states} states) is: the other modes are "
                "uncontrollable or unobservable (a controller's integrator left uncancelled?); "
                "pass the minimal realisation (StateSpaceModel.minimal())")
        state = "is unstable" if r >= 1.0 else "is not stable with a margin"
        raise UnstableSystemError(
            f"{what} {state} ({where}): "
            "design the learning filter for the process sensitivity of a stabilised loop"
        )


def require_size(size: float, limit: float, what: str, advice: str = "") -> None:
    """Refuse, before starting, work whose size exceeds ``limit`` (:class:`ResourceError`).

    Work bigger than ``limit`` (states, frequencies...) would not finish in reasonable time;
    the message gives the size and the limit.

    Parameters
    ----------
    size : float
        The size of the work (states, frequencies...).
    limit : float
        The largest size that finishes in reasonable time.
    what : str
        What is measured, for the message.
    advice : str
        What the user can do instead.

    Examples
    --------
    >>> require_size(100, 160, "generalised plant states")
    >>> require_size(200, 160, "generalised plant states", "reduce the model")
    Traceback (most recent call last):
    ...
    mimoilc.errors.ResourceError: generalised plant states: 200 exceeds the limit of 160; reduce the model
    """
    if size > limit:
        raise ResourceError(f"{what}: {size:g} exceeds the limit of {limit:g}"
                            + (f"; {advice}" if advice else ""))


#: Bounded work: sizes beyond which a design would run for many minutes or hours; the design
#: functions refuse them up front (:class:`~mimoilc.errors.ResourceError`, limit in the message).
MAX_EXACT_STATES = 150  # MIMO ZPETC/ZMETC: exact polynomial (Smith) form, coefficient growth
MAX_HINF_STATES = 160  # generalised plant of SB10DD: O(n^3) per gamma iteration
MAX_CONVEX_FREQUENCIES = 4000  # hinf-convex: one conic constraint block per frequency


def require_exact_states(model: Any, what: str) -> None:
    """Refuse a system the exact (Smith-form) MIMO inversions cannot take.

    That is a system with no states (a static gain needs no design), no inputs or outputs, or
    more than :data:`MAX_EXACT_STATES` states.

    Parameters
    ----------
    model : StateSpaceModel
        ``SP``.
    what : str
        The design, for the message.

    Raises
    ------
    OptionError
        ``SP`` has no states or no inputs/outputs.
    ResourceError
        More states than :data:`MAX_EXACT_STATES`.

    Examples
    --------
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> require_exact_states(StateSpaceModel.from_zpk([], [0.5], 1.0, 1e-3), "MIMO ZPETC")
    >>> require_exact_states(StateSpaceModel.gain(2.0, 1e-3), "MIMO ZPETC")
    Traceback (most recent call last):
    ...
    mimoilc.errors.OptionError: MIMO ZPETC: SP has no states (a static gain); ...
    """
    if 0 in tuple(model.shape):
        raise OptionError(f"{what}: SP is empty ({model.shape[0]} outputs, {model.shape[1]} "
                          "inputs)")
    if model.n_states == 0:
        raise OptionError(f"{what}: SP has no states (a static gain); a static L = SP^-1 "
                          "needs no design")
    require_size(model.n_states, MAX_EXACT_STATES, f"{what}: states of SP",
                 "reduce the model (balanced truncation) before the design")


def require_memory(n_bytes: float, what: str, limit: float | None = None) -> None:
    """Refuse, before allocating, work whose largest array would need ``n_bytes``.

    The message states the estimate, the limit and how to raise the limit.

    Parameters
    ----------
    n_bytes : float
        Estimated size of the largest allocation [bytes].
    what : str
        What would be allocated, for the message.
    limit : float, optional
        Largest allowed [bytes]; default :func:`memory_limit` (8 GiB, or
        ``$MIMOILC_MEMORY_LIMIT_GIB``).

    Raises
    ------
    ResourceError
        ``n_bytes > limit``.

    Examples
    --------
    >>> require_memory(1e6, "a small matrix")
    >>> require_memory(1e12, "a big matrix", limit=2**30)
    Traceback (most recent call last):
    ...
    mimoilc.errors.ResourceError: a big matrix would need about 931 GiB of memory (estimate), more than the limit of 1 GiB (set the environment variable MIMOILC_MEMORY_LIMIT_GIB to raise it on a machine with more memory)
    """
    if limit is None:
        limit = memory_limit()
    if n_bytes > limit:
        raise ResourceError(
            f"{what} would need about {n_bytes / 2**30:.3g} GiB of memory (estimate), more "
            f"than the limit of {limit / 2**30:.3g} GiB (set the environment variable "
            f"{MEMORY_LIMIT_VARIABLE} to raise it on a machine with more memory)"
        )


def check_same_ts(*ts: float, rtol: float = 1e-9) -> float:
    """Return the common sampling time of ``ts``, or raise :class:`SamplingTimeError`.

    Parameters
    ----------
    *ts : float
        Sampling times [s]; ``None`` entries are ignored.
    rtol : float
        Relative tolerance of "equal".

    Returns
    -------
    float
        The common sampling time [s].

    Raises
    ------
    SamplingTimeError
        No sampling time given, or two that differ by more than ``rtol``.

    Examples
    --------
    >>> check_same_ts(1e-3, None, 1e-3)
    0.001
    >>> check_same_ts(1e-3, 2e-3)
    Traceback (most recent call last):
    ...
    mimoilc.errors.SamplingTimeError: Sampling time mismatch: 0.001 s vs 0.002 s
    """
    vals = [float(t) for t in ts if t is not None]
    if not vals:
        raise SamplingTimeError("no sampling time given")
    for t in vals[1:]:
        if abs(t - vals[0]) > rtol * max(abs(t), abs(vals[0])):
            raise SamplingTimeError(f"Sampling time mismatch: {vals[0]:g} s vs {t:g} s")
    return vals[0]


def check_signal(u: Any, n_channels: int, name: str = "signal") -> np.ndarray:
    """Validate a trial signal and return it as a float array shaped ``(n_samples, n_channels)``.

    A 1-D array is accepted only when ``n_channels == 1``.

    Parameters
    ----------
    u : array_like, shape (n_samples, n_channels)
    n_channels : int
        Expected number of channels.
    name : str
        What the signal is, for the error message.

    Returns
    -------
    ndarray, shape (n_samples, n_channels)

    Raises
    ------
    ShapeError
        Wrong number of channels or dimensions, or no samples.
    NonFiniteError
        NaN or inf in the signal.

    Examples
    --------
    >>> check_signal([1.0, 2.0, 3.0], 1).shape
    (3, 1)
    >>> check_signal([[1.0, 2.0]], 3, "u")
    Traceback (most recent call last):
    ...
    mimoilc.errors.ShapeError: u must be shaped (n_samples, 3); got (1, 2)
    """
    u = np.asarray(u, dtype=float)
    if u.ndim == 1 and n_channels == 1:
        u = u[:, None]
    if u.ndim != 2 or u.shape[1] != n_channels:
        raise ShapeError(
            f"{name} must be shaped (n_samples, {n_channels}); got {u.shape}"
        )
    if u.shape[0] == 0:
        raise ShapeError(f"{name} has no samples")
    if not np.all(np.isfinite(u)):
        raise NonFiniteError(f"{name} contains NaN or inf")
    return u
