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
    """Base class of every error mimoilc raises on bad input or an impossible design."""


class ContinuousTimeError(MimoIlcError):
    """A continuous-time (or time-base-less) model where a discrete-time one is needed."""


class SamplingTimeError(MimoIlcError):
    """A non-positive sampling time, or two objects with different sampling times."""


class ShapeError(MimoIlcError):
    """Arrays or systems of inconsistent dimensions."""


class NonFiniteError(MimoIlcError):
    """NaN or inf in data that must be finite."""


class UnstableSystemError(MimoIlcError):
    """An unstable system (or closed loop) where a stable one is required."""


class NotSquareError(MimoIlcError):
    """A non-square system given to a method that needs p == q."""


class ImproperSystemError(MimoIlcError):
    """An improper transfer function where a proper one is required."""


class FileFormatError(MimoIlcError):
    """A file that cannot be read or lacks required fields."""


class DesignError(MimoIlcError):
    """A design that cannot be carried out (for instance no cut-off satisfies the criterion)."""


class DivergenceError(MimoIlcError):
    """An ILC design that does not converge, where convergence was required.

    Raised where a caller asked for convergence and a checked verdict says no: the command line
    (``mimoilc design`` refuses to write a non-converging design unless ``--allow-nonconvergent``).
    Functions that *report* convergence do not raise it: :func:`mimoilc.run_trials` stops a
    diverging run and says so in its :class:`~mimoilc.TrialHistory` (``diverged``,
    ``message``); the criteria return ``holds`` / ``converges`` verdicts.
    """


class OptionError(MimoIlcError):
    """An option value out of its range or not one of its choices (not a shape problem)."""


class ResourceError(MimoIlcError):
    """Work that would need more memory or time than allowed; the message gives the estimate."""


class CampaignError(MimoIlcError):
    """A campaign operation refused: no campaign, nothing handed out, a trial that does not exist."""


class CampaignBusyError(CampaignError):
    """Another process holds a campaign's write lock; nothing was changed (try again)."""
