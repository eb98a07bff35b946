"""Realisation matrices from other representations, for :mod:`mimoilc.core.systems`.

:func:`foreign_matrices` reads ``(A, B, C, D, Ts)`` from python-control and scipy model objects
(refusing continuous time); :func:`zpk_sections` splits a SISO zero-pole-gain description into
real first/second-order sections (no high-order polynomial is ever expanded). Both return plain
arrays; :class:`~mimoilc.core.systems.StateSpaceModel` builds the models.
"""

from __future__ import annotations

import sys as _sys
from typing import Any

import numpy as np

from mimoilc.errors import ContinuousTimeError, ImproperSystemError, ShapeError

# Helpers of mimoilc.core.systems (as_model, StateSpaceModel.from_zpk); importable, not API.
__all__: list[str] = []


def imported_control():
    """python-control's module if something has imported it, else ``None``.

    An object of python-control's types can only exist once the module is imported, so type
    checks need not import it (its import takes about a second: matplotlib, all of scipy).
    """
    return _sys.modules.get("control")


def imported_scipy_signal():
    """``scipy.signal`` if something has imported it, else ``None`` (as :func:`imported_control`:
    its import takes over a second, and a ``dlti``/``lti`` object cannot exist without it)."""
    return _sys.modules.get("scipy.signal")


def foreign_matrices(sys: Any):
    """``(A, B, C, D, Ts, minimise)`` of a python-control or scipy discrete-time model.

    ``minimise`` is true for transfer functions (their realisation is not minimal in general).
    Returns ``None`` for other objects.

    Raises
    ------
    ContinuousTimeError
        Continuous-time model (``dt = 0``), unspecified sampling time, or a ``scipy.signal.lti``.
    """
    control = imported_control()
    if control is not None and isinstance(sys, (control.StateSpace, control.TransferFunction)):
        dt = sys.dt
        if dt is None or dt is True or dt == 0:
            raise ContinuousTimeError(
                f"model has dt={dt!r}: mimoilc needs a discrete-time model with an explicit "
                "sampling time (discretise with control.sample_system)"
            )
        is_tf = isinstance(sys, control.TransferFunction)
        ss = control.ss(sys) if is_tf else sys
        return ss.A, ss.B, ss.C, ss.D, float(dt), is_tf
    signal = imported_scipy_signal()
    if signal is None:
        return None
    if isinstance(sys, signal.dlti):
        ss = sys.to_ss()
        dt = sys.dt
        if dt is None or dt is True or dt == 0:
            raise ContinuousTimeError(f"scipy dlti has dt={dt!r}; give an explicit sampling time")
        return ss.A, ss.B, ss.C, ss.D, float(dt), False
    if isinstance(sys, signal.lti):
        raise ContinuousTimeError("continuous-time scipy.signal.lti given; mimoilc needs dlti")
    return None


def root_units(r: np.ndarray, tol: float = 1e-9) -> list[np.ndarray]:
    """Split roots into real singles and conjugate pairs (each pair as a length-2 array)."""
    r = np.asarray(r, dtype=complex)
    is_real = np.abs(r.imag) <= tol * np.maximum(1.0, np.abs(r))
    units = [np.array([x.real]) for x in r[is_real]]
    cplx = r[~is_real]
    upper = cplx[cplx.imag > 0]
    lower = list(cplx[cplx.imag < 0])
    if len(upper) != len(lower):
        raise ShapeError("complex roots must come in conjugate pairs")
    for u in upper:
        k = int(np.argmin([abs(u.conjugate() - x) for x in lower]))
        lower.pop(k)
        units.append(np.array([u, u.conjugate()]))
    return units


def zpk_sections(zeros: Any, poles: Any, gain: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """``gain * prod(z - zeros) / prod(z - poles)`` as real sections ``[(num, den), ...]``.

    Conjugate roots are paired into second-order sections (real poles pairwise too), zeros are
    distributed so that every section is proper, and the gain goes into the first section. The
    product of the sections, in order, is the transfer function. Without poles: one static
    section ``([gain], [1])``.

    Raises
    ------
    ImproperSystemError
        More zeros than poles.
    """
    z = np.atleast_1d(np.asarray(zeros, dtype=complex))
    p = np.atleast_1d(np.asarray(poles, dtype=complex))
    if z.size > p.size:
        raise ImproperSystemError(
            f"{z.size} zeros and {p.size} poles: the transfer function is improper"
        )
    if p.size == 0:
        return [(np.array([float(np.real(gain))]), np.ones(1))]
    pole_units = root_units(p)
    singles = [u for u in pole_units if u.size == 1]
    doubles = [u for u in pole_units if u.size == 2]
    while len(singles) >= 2:  # pair real poles
        doubles.append(np.r_[singles.pop(), singles.pop()])
    sections = [[u, np.zeros(0)] for u in doubles] + [[u, np.zeros(0)] for u in singles]
    for zu in sorted(root_units(z), key=lambda u: -u.size):
        for sec in sections:
            if sec[1].size + zu.size <= sec[0].size:
                sec[1] = np.r_[sec[1], zu]
                break
        else:  # pragma: no cover - cannot happen for len(z) <= len(p)
            raise ShapeError("could not distribute zeros over sections")
    out = []
    for k, (sp, sz) in enumerate(sections):
        num = np.real(np.poly(sz)) if sz.size else np.ones(1)
        den = np.real(np.poly(sp))
        if k == 0:
            num = num * float(np.real(gain))
        out.append((num, den))
    return out
