"""PLANT and FILTER files: the system a learning filter inverts, and the filter itself.

PLANT file
    Either ``A, B, C, D, Ts``: the system the learning filter inverts (usually ``SP``);
    or a plant and a controller, ``P_A, P_B, P_C, P_D, C_A, C_B, C_C, C_D, Ts``: the loop is
    closed here (:func:`mimoilc.core.closedloop.closed_loop`) and its ``SP`` is returned.
    ``.mat`` files saved from MATLAB with ``save('plant.mat', 'A', 'B', 'C', 'D', 'Ts')`` work
    as they are. A static part may be given with an empty ``A``.
FILTER file
    ``A, B, C, D, Ts, preview`` with ``L(z) = z^preview (C (zI - A)^-1 B + D)``.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from mimoilc._validate import HIDDEN_ON_CIRCLE
from mimoilc.core.closedloop import closed_loop
from mimoilc.core.filters import PreviewFilter
from mimoilc.core.systems import StateSpaceModel
from mimoilc.errors import FileFormatError, MimoIlcError, ShapeError
from mimoilc.io.fields import (
    _real_array,
    _sampling_time,
    _scalar,
    load_fields,
    save_fields,
    warn_unknown_fields,
)

__all__ = ["load_plant", "load_loop", "load_filter", "save_filter", "filter_from_fields",
           "PLANT_FIELDS", "FILTER_FIELDS"]

#: Fields a PLANT file may hold (others are ignored with a warning).
PLANT_FIELDS = frozenset(["A", "B", "C", "D", "Ts"] + [p + k for p in ("P_", "C_")
                                                        for k in "ABCD"])
#: Fields of the old FILTER file (``L`` only).
FILTER_FIELDS = frozenset(["A", "B", "C", "D", "Ts", "preview"])


def _model(fields: dict, prefix: str, Ts: float, path) -> StateSpaceModel:
    names = [prefix + k for k in "ABCD"]
    missing = [n for n in names if n not in fields]
    if missing:
        raise FileFormatError(f"{path}: missing field(s) {', '.join(missing)}")
    mats = [_real_array(fields, n, path) for n in names]
    try:
        m = StateSpaceModel(*mats, Ts=Ts)
    except MimoIlcError as exc:
        raise type(exc)(f"{path}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise FileFormatError(f"{path}: {exc}") from None
    if 0 in tuple(m.shape):  # an empty D (and B, C): nothing to design for or to apply
        raise ShapeError(f"{path}: the system is empty ({prefix}D is {m.shape[0]} x "
                         f"{m.shape[1]}); it needs at least one output and one input")
    return m


def load_loop(path):
    """``(SP, S)`` from a PLANT file, with ``S`` the loop's sensitivity or ``None``.

    ``S`` is the loop's sensitivity for a loop file (plant and controller) and ``None`` for a
    file that holds ``SP`` itself.

    Use it where the reference matters: with a loop file a reference ``r`` gives the trial-0
    error ``S r``; with an ``SP`` file the reference *is* the trial-0 error (``S = I``), as in
    :class:`mimoilc.IlcProblem`.

    Parameters
    ----------
    path : str or Path
        A PLANT file (see the module docstring).

    Returns
    -------
    (StateSpaceModel, StateSpaceModel or None)
        ``SP`` (p x q) and ``S`` (p x p) or ``None``.

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> path = os.path.join(tempfile.mkdtemp(), "sp.npz")
    >>> np.savez(path, A=[[0.5]], B=[[1.0]], C=[[1.0]], D=[[0.0]], Ts=1e-3)
    >>> sp, s = load_loop(path)
    >>> sp.shape, s is None
    ((1, 1), True)
    """
    fields = load_fields(path)
    if "P_A" in fields or "C_A" in fields:
        Ts = _sampling_time(fields, path)
        warn_unknown_fields(fields, PLANT_FIELDS, path)
        loop = closed_loop(_model(fields, "P_", Ts, path), _model(fields, "C_", Ts, path))
        return loop.SP, loop.S
    return load_plant(path), None


def load_plant(path) -> StateSpaceModel:
    """The system a learning filter is designed for, from a PLANT file (see module docstring).

    Fields other than those of :data:`PLANT_FIELDS` are ignored with a warning naming them. A
    realisation that is not stable only through hidden modes on the unit circle
    (uncontrollable or unobservable, e.g. a controller's integrator left uncancelled) is
    replaced by its stable minimal realisation, with a :class:`HiddenModesWarning`: the
    learning filter depends on the transfer matrix alone.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.npz``, ``.mat`` or ``.json`` PLANT file.

    Returns
    -------
    StateSpaceModel

    Raises
    ------
    FileFormatError
        Missing or non-numeric fields (text, MATLAB structs, complex matrices), unreadable file.
    ContinuousTimeError, SamplingTimeError, ShapeError, NonFiniteError, UnstableSystemError
        Invalid content (``Ts <= 0``, inconsistent shapes, NaN/inf, unstable closed loop).

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> path = os.path.join(tempfile.mkdtemp(), "sp.npz")
    >>> np.savez(path, A=[[0.5]], B=[[1.0]], C=[[0.5]], D=[[0.0]], Ts=1e-3)
    >>> load_plant(path)
    StateSpaceModel(p=1, q=1, n=1, Ts=0.001)
    """
    fields = load_fields(path)
    Ts = _sampling_time(fields, path)
    warn_unknown_fields(fields, PLANT_FIELDS, path)
    if "P_A" in fields or "C_A" in fields:
        return closed_loop(_model(fields, "P_", Ts, path), _model(fields, "C_", Ts, path)).SP
    return _minimal_if_hidden(_model(fields, "", Ts, path), path)


class HiddenModesWarning(UserWarning):
    """A PLANT file's realisation had modes on (or outside) the unit circle that do not reach
    its input-output behaviour; its minimal realisation, which is stable, is used instead."""


def _minimal_if_hidden(m: StateSpaceModel, path) -> StateSpaceModel:
    """``m``, or its minimal realisation when only hidden modes on the unit circle (to within
    :data:`mimoilc._validate.HIDDEN_ON_CIRCLE`) keep ``m`` from being stable.

    The learning filter depends on the transfer matrix alone, so the minimal realisation
    designs the same law; a warning names the file and the states removed. Otherwise ``m`` is
    returned as it is, and the designs refuse it (a hidden mode well outside the circle may be
    an unstable cancellation inside the loop).
    """
    if m.is_stable() or m.spectral_radius() >= 1.0 + HIDDEN_ON_CIRCLE:
        return m  # a hidden mode outside the circle may be the loop's own: refused downstream
    mm = m.minimal()
    if mm.n_states < m.n_states and mm.is_stable():
        warnings.warn(f"{path}: {m.n_states - mm.n_states} of {m.n_states} states are "
                      f"uncontrollable or unobservable with poles at modulus up to "
                      f"{m.spectral_radius()!r} (not stable as realised); using its stable "
                      f"minimal realisation, {mm.n_states} state(s)", HiddenModesWarning,
                      stacklevel=3)
        return mm
    return m


def filter_from_fields(fields: dict, path) -> PreviewFilter:
    """``L = z^preview Lbar`` from the fields ``A, B, C, D, Ts, preview`` of a filter/law file.

    Parameters
    ----------
    fields : dict
        The fields read from the file (:func:`load_fields`).
    path : str or os.PathLike
        The file (for messages).

    Returns
    -------
    PreviewFilter

    Examples
    --------
    >>> import numpy as np
    >>> fields = {"A": np.array([[0.5]]), "B": np.array([[1.0]]), "C": np.array([[1.0]]),
    ...           "D": np.array([[0.0]]), "Ts": np.array(0.001), "preview": np.array(2)}
    >>> L = filter_from_fields(fields, "law.npz")
    >>> L.preview, L.lbar.Ts
    (2, 0.001)
    >>> from mimoilc.errors import FileFormatError, MimoIlcError
    >>> try:
    ...     filter_from_fields({**fields, "preview": np.array(-1)}, "law.npz")
    ... except FileFormatError as exc:
    ...     print(issubclass(FileFormatError, MimoIlcError), exc)
    True law.npz: preview must be an integer >= 0, got -1
    """
    for k in ("Ts", "preview"):
        if k not in fields:
            raise FileFormatError(f"{path}: missing field {k}")
    Ts = _sampling_time(fields, path)
    preview = _scalar(fields, "preview", path)
    if not np.isfinite(preview) or preview != int(preview) or preview < 0:
        raise FileFormatError(f"{path}: preview must be an integer >= 0, got {preview:g}")
    return PreviewFilter(_model(fields, "", Ts, path), int(preview))


def load_filter(path) -> PreviewFilter:
    """A learning filter saved by :func:`save_filter` (or MATLAB with the same fields).

    A law file (:func:`mimoilc.save_law`) also holds these fields; this returns its ``L``.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    PreviewFilter

    Examples
    --------
    >>> import os, tempfile
    >>> from mimoilc.core.filters import PreviewFilter
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> L = PreviewFilter(StateSpaceModel([[0.5]], [[1.0]], [[1.0]], [[0.0]], 0.001), 2)
    >>> path = save_filter(os.path.join(tempfile.mkdtemp(), "L.npz"), L)
    >>> back = load_filter(path)
    >>> back.preview, back.lbar.A.tolist(), back.lbar.Ts
    (2, [[0.5]], 0.001)
    """
    return filter_from_fields(load_fields(path), path)


def save_filter(path, L: PreviewFilter) -> Path:
    """Write ``L`` as ``A, B, C, D, Ts, preview`` (``.npz`` or ``.mat`` by suffix), atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target, ending in ``.npz`` or ``.mat``; an existing file is replaced, a folder refused.
    L : PreviewFilter

    Returns
    -------
    pathlib.Path

    Examples
    --------
    >>> import os, tempfile
    >>> from mimoilc.core.filters import PreviewFilter
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> L = PreviewFilter(StateSpaceModel([[0.0]], [[1.0]], [[0.25]], [[2.0]], 0.01), 1)
    >>> path = save_filter(os.path.join(tempfile.mkdtemp(), "L.mat"), L)
    >>> back = load_filter(path)
    >>> back.preview, back.lbar.D.tolist(), back.lbar.C.tolist()
    (1, [[2.0]], [[0.25]])
    """
    data = {k: np.asarray(v, dtype=float) for k, v in L.to_npz_dict().items()}
    return save_fields(path, data)
