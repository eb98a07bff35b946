"""Deprecated spellings of public arguments, kept working with a :class:`DeprecationWarning`."""

from __future__ import annotations

import warnings
from typing import Any

from mimoilc.errors import OptionError

__all__ = ["renamed", "UNSET"]


class _Unset:
    def __repr__(self) -> str:
        return "<unset>"


#: Default of a deprecated keyword, distinct from every value a caller may pass (even ``None``).
UNSET: Any = _Unset()


def renamed(new: Any, old: Any, *, new_name: str, old_name: str, where: str,
            default: Any = None) -> Any:
    """The value of an argument that has an old spelling (``old``) and a new one (``new``).

    Returns ``new`` unless only the old keyword was given; then warns (``DeprecationWarning``)
    and returns ``old``. Giving both raises :class:`~mimoilc.errors.OptionError`.

    Parameters
    ----------
    new : object
        The value of the new keyword (``default`` or :data:`UNSET` when not given).
    old : object
        The value of the old keyword; :data:`UNSET` (its default) when not given.
    new_name, old_name : str
        The two spellings, for the messages.
    where : str
        The function's name, for the messages.
    default : object
        The new keyword's default (``new is default`` means "not given").

    Returns
    -------
    object
        The value to use.

    Raises
    ------
    OptionError
        Both keywords given.

    Examples
    --------
    >>> import warnings
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     renamed(None, 0.5, new_name="Q", old_name="q", where="f")
    0.5
    >>> caught[0].category.__name__
    'DeprecationWarning'
    """
    if old is UNSET:
        return new
    if new is not default and new is not UNSET:
        raise OptionError(f"{where}: give {new_name}= only ({old_name}= is its old spelling)")
    warnings.warn(f"{where}: the keyword {old_name}= is deprecated, use {new_name}=",
                  DeprecationWarning, stacklevel=3)
    return old
