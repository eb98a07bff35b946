"""Typed errors raised by mimoilc.

Every error derives from :class:`MimoIlcError` (itself a ``ValueError``), so a caller can catch
the whole family, and the CLI turns any of them into a one-line message and a non-zero exit.
"""

from __future__ import annotations

__all__ = [
    "MimoIlcError",
    "ContinuousTimeError",
    "SamplingTimeError",
    "ShapeError",
    "NonFiniteError",
    "UnstableSystemError",
    "NotSquareError",
    "ImproperSystemError",
    "FileFormatError",
    "DesignError",
    "DivergenceError",
    "OptionError",
    "ResourceError",
    "CampaignError",
    "CampaignBusyError",
]


class MimoIlcError(ValueError):
    """Base class of every error mimoilc raises on bad input or an impossible design.

    Examples
    --------
    Catch the whole family (each error is also a ``ValueError``):

    >>> from mimoilc._validate import positive
    >>> try:
    ...     positive(0.0, "Ts")
    ... except MimoIlcError as exc:
    ...     print(type(exc).__name__, "-", exc)
    OptionError - Ts must be > 0, got 0.0
    >>> issubclass(MimoIlcError, ValueError)
    True
    """


class ContinuousTimeError(MimoIlcError):
    """A continuous-time (or time-base-less) model where a discrete-time one is needed.

    Examples
    --------
    >>> import control
    >>> from mimoilc.core.systems import as_model
    >>> as_model(control.tf([1.0], [1.0, 1.0]))   # no sampling time
    Traceback (most recent call last):
    ...
    mimoilc.errors.ContinuousTimeError: model has dt=0: mimoilc needs a discrete-time model ...
    >>> issubclass(ContinuousTimeError, MimoIlcError)
    True
    """


class SamplingTimeError(MimoIlcError):
    """A non-positive sampling time, or two objects with different sampling times.

    Examples
    --------
    >>> from mimoilc._validate import check_same_ts
    >>> check_same_ts(1e-3, 2e-3)
    Traceback (most recent call last):
    ...
    mimoilc.errors.SamplingTimeError: Sampling time mismatch: 0.001 s vs 0.002 s
    >>> issubclass(SamplingTimeError, MimoIlcError)
    True
    """


class ShapeError(MimoIlcError):
    """Arrays or systems of inconsistent dimensions.

    Examples
    --------
    >>> from mimoilc._validate import check_signal
    >>> check_signal([[1.0, 2.0]], 3, "u")   # two channels where three are expected
    Traceback (most recent call last):
    ...
    mimoilc.errors.ShapeError: u must be shaped (n_samples, 3); got (1, 2)
    >>> issubclass(ShapeError, MimoIlcError)
    True
    """


class NonFiniteError(MimoIlcError):
    """NaN or inf in data that must be finite.

    Examples
    --------
    >>> from mimoilc._validate import finite_array
    >>> finite_array([1.0, float("inf")], "w")
    Traceback (most recent call last):
    ...
    mimoilc.errors.NonFiniteError: w contains NaN or inf
    >>> issubclass(NonFiniteError, MimoIlcError)
    True
    """


class UnstableSystemError(MimoIlcError):
    """An unstable system (or closed loop) where a stable one is required.

    Examples
    --------
    >>> from mimoilc._validate import require_stable
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> require_stable(StateSpaceModel.from_zpk([], [1.5], 1.0, 1e-3), "SP")   # pole at z = 1.5
    Traceback (most recent call last):
    ...
    mimoilc.errors.UnstableSystemError: SP is unstable (largest pole modulus 1.5 >= 1): ...
    >>> issubclass(UnstableSystemError, MimoIlcError)
    True
    """


class NotSquareError(MimoIlcError):
    """A non-square system given to a method that needs p == q.

    Examples
    --------
    >>> import mimoilc as mi
    >>> P = mi.StateSpaceModel.from_zpk([], [0.5], 1.0, 1e-3)
    >>> mi.design_mimo_zpetc(mi.StateSpaceModel.from_blocks([[P, P]]))   # 1 output, 2 inputs
    Traceback (most recent call last):
    ...
    mimoilc.errors.NotSquareError: MIMO ZPETC (E10) needs a square system ...; got 1 x 2. ...
    >>> issubclass(NotSquareError, MimoIlcError)
    True
    """


class ImproperSystemError(MimoIlcError):
    """An improper transfer function where a proper one is required.

    Examples
    --------
    >>> from mimoilc.core.convert import zpk_sections
    >>> zpk_sections([0.1, 0.2], [0.5], 1.0)   # two zeros, one pole
    Traceback (most recent call last):
    ...
    mimoilc.errors.ImproperSystemError: 2 zeros and 1 poles: the transfer function is improper
    >>> issubclass(ImproperSystemError, MimoIlcError)
    True
    """


class FileFormatError(MimoIlcError):
    """A file that cannot be read or lacks required fields.

    Examples
    --------
    >>> import mimoilc as mi
    >>> mi.load_plant("no-such-plant.json")
    Traceback (most recent call last):
    ...
    mimoilc.errors.FileFormatError: no-such-plant.json: no such file
    >>> issubclass(FileFormatError, MimoIlcError)
    True
    """


class DesignError(MimoIlcError):
    """A design that cannot be carried out (for instance no cut-off satisfies the criterion).

    Examples
    --------
    A 2 x 2 plant with two equal rows (its determinant vanishes at every z) cannot be inverted
    by the MIMO ZPETC (E10):

    >>> import mimoilc as mi
    >>> P = mi.StateSpaceModel.from_zpk([], [0.5], 1.0, 1e-3)
    >>> mi.design_mimo_zpetc(mi.StateSpaceModel.from_blocks([[P, P], [P, P]]))
    Traceback (most recent call last):
    ...
    mimoilc.errors.DesignError: G has normal rank < 2 ...
    >>> issubclass(DesignError, MimoIlcError)
    True
    """


class DivergenceError(MimoIlcError):
    """An ILC design that does not converge, where convergence was required.

    Raised where a caller asked for convergence and a checked verdict says no: the command line
    (``mimoilc design`` refuses to write a non-converging design unless ``--allow-nonconvergent``).
    Functions that *report* convergence do not raise it: :func:`mimoilc.run_trials` stops a
    diverging run and says so in its :class:`~mimoilc.TrialHistory` (``diverged``,
    ``message``); the criteria return ``holds`` / ``converges`` verdicts.

    Examples
    --------
    >>> issubclass(DivergenceError, MimoIlcError)
    True
    """


class OptionError(MimoIlcError):
    """An option value out of its range or not one of its choices (not a shape problem).

    Examples
    --------
    >>> from mimoilc._validate import integer
    >>> integer(0, "order", minimum=1)
    Traceback (most recent call last):
    ...
    mimoilc.errors.OptionError: order must be >= 1, got 0
    >>> issubclass(OptionError, MimoIlcError)
    True
    """


class ResourceError(MimoIlcError):
    """Work that would need more memory or time than allowed; the message gives the estimate.

    Examples
    --------
    >>> from mimoilc._validate import require_memory
    >>> require_memory(1e12, "the lifted matrix", limit=2**30)
    Traceback (most recent call last):
    ...
    mimoilc.errors.ResourceError: the lifted matrix would need about 931 GiB of memory ...
    >>> issubclass(ResourceError, MimoIlcError)
    True
    """


class CampaignError(MimoIlcError):
    """A campaign operation refused: no campaign, nothing handed out, a trial that does not exist.

    Examples
    --------
    >>> import tempfile
    >>> import mimoilc as mi
    >>> with tempfile.TemporaryDirectory() as empty:
    ...     mi.Campaign.open(empty)
    Traceback (most recent call last):
    ...
    mimoilc.errors.CampaignError: ...: no campaign here (no campaign.sqlite; ...)
    >>> issubclass(CampaignError, MimoIlcError)
    True
    """


class CampaignBusyError(CampaignError):
    """Another process holds a campaign's write lock; nothing was changed (try again).

    Examples
    --------
    Catching :class:`CampaignError` catches it too:

    >>> issubclass(CampaignBusyError, CampaignError), issubclass(CampaignBusyError, MimoIlcError)
    (True, True)
    """
