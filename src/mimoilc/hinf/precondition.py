"""Exact preconditioning of a SISO E11 problem by the inverse of the plant's minimum-phase factor.

For a SISO ``SP`` (here ``G~`` after the running sums are split off) write
``SP = A(z) G_mp(z)`` with ``A`` all-pass times ``z^-d`` and ``G_mp`` biproper and
minimum phase: the unstable zeros ``a`` of ``SP`` mirrored to ``1 / conj(a)`` with the gain
``|a|`` (the same magnitude on the unit circle), ``d`` the relative degree. ``M = G_mp^-1`` is
bi-stable (its poles are the mirrored zeros, its zeros the poles of the stable ``SP``), so

    || W (z^-p - Lbar SP) ||_inf = || W (z^-p - Lbar' (M SP)) ||_inf,    Lbar = Lbar' M,

is the same problem over stable ``Lbar'`` (E11, theory pages: H-infinity). ``M SP`` is
``z^-d`` times an all-pass: gain 1 at every frequency, where ``SP`` itself may span 10^11 (a
belt drive with an integrating PID sampled at 2 kHz), which puts SB10DD's Riccati equations far
out of their accurate range (the levels it certifies stop at 0.37 where the closed-form optimum
``|a|^-(p - d)`` is 0.0316; tests/hinf/test_hinf_belt.py). The route is a retry of the
single-block route (:mod:`mimoilc.hinf.design`): it is kept only when its filter's verified E3
norm on the true ``SP`` is lower.
"""

from __future__ import annotations

import numpy as np

from mimoilc.core.sections import sos_ss, zpk2sos
from mimoilc.core.systems import StateSpaceModel
from mimoilc.errors import ShapeError

# Internals of mimoilc.hinf.design_hinf; importable, not part of the API.
__all__: list[str] = []


def min_phase_inverse(sp: StateSpaceModel) -> StateSpaceModel | None:
    """``M = G_mp^-1`` of a SISO ``sp`` (module docstring), or ``None`` when it does not apply.

    Parameters
    ----------
    sp : StateSpaceModel
        Stable SISO model (a minimal realisation is taken first).

    Returns
    -------
    StateSpaceModel or None
        ``None`` for MIMO models, zeros on or near the unit circle (``| |z| - 1 | < 1e-6``),
        no first nonzero Markov parameter, or a non-finite result.

    Examples
    --------
    >>> sp = StateSpaceModel([[0.5]], [[1.0]], [[-1.5]], [[1.0]], 1.0)  # (z - 2) / (z - 0.5)
    >>> M = min_phase_inverse(sp)
    >>> import numpy as np
    >>> g = (M @ sp).freqresp(np.array([0.3, 2.0]))[:, 0, 0]
    >>> bool(np.allclose(np.abs(g), 1.0))   # M SP is all-pass
    True
    """
    if sp.shape != (1, 1) or sp.n_states == 0:
        return None
    m = sp.minimal()
    n = m.n_states
    zeros = np.asarray(m.zeros(), dtype=complex)
    poles = np.linalg.eigvals(m.A)
    if zeros.size > n or np.any(np.abs(np.abs(zeros) - 1.0) < 1e-6):
        return None
    d = n - zeros.size  # relative degree
    if d == 0:
        k = float(m.D[0, 0])
    else:
        k = float((m.C @ np.linalg.matrix_power(m.A, d - 1) @ m.B)[0, 0])
    if k == 0.0 or not np.isfinite(k):
        return None
    outside = np.abs(zeros) > 1.0
    z_in = np.where(outside, 1.0 / np.conj(zeros), zeros)
    k_in = k * float(np.prod(np.abs(zeros[outside])))
    # M(z) = prod(z - p) / (k_in prod(z - z_in) z^d): biproper, stable, minimum phase
    m_poles = np.r_[z_in, np.zeros(d)]
    try:
        sos = zpk2sos(poles, m_poles, 1.0 / k_in)
        A, B, C, D = sos_ss(sos)
    except (ValueError, np.linalg.LinAlgError, ShapeError):
        return None
    if not all(np.all(np.isfinite(x)) for x in (A, B, C, D)):
        return None
    return StateSpaceModel(A, B, C, D, sp.Ts)


def retry_preconditioned(sp: StateSpaceModel, preview: int, Q, first, solve):
    """The better of ``first`` and the same route solved for ``M SP`` (``Lbar = Lbar' M``).

    Parameters
    ----------
    sp : StateSpaceModel
        The SISO model ``first`` was designed for.
    preview : int
    Q : ZeroPhaseFilter
        The true ``Q`` (for the verified E3 norm).
    first : HinfDesign
        The single-block route's design for ``sp``.
    solve : callable
        ``StateSpaceModel -> HinfDesign``: the same route for another model.

    Returns
    -------
    (HinfDesign, bool)
        The design kept and whether it is the preconditioned one (kept only when its verified
        E3 norm on ``sp`` is lower; ``info["preconditioned"]`` and the regularisation note
        say so).
    """
    import dataclasses
    import warnings

    from mimoilc.errors import MimoIlcError
    from mimoilc.hinf.result import make_design, verify_design

    M = min_phase_inverse(sp)
    if M is None:
        return first, False
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            d = solve((M @ sp).minimal())  # TB01PD: better scaled coordinates
        # SISO, so Lbar' M = M Lbar'; this cascade, not minimised, is the realisation whose
        # response mimoilc evaluates accurately near w = 0 (the other order read E3 0.84
        # where python-control's solves give 0.0316; TB01PD's minimal one 0.05)
        lbar = M @ d.filter.lbar
        achieved = verify_design(lbar, preview, sp.freqresp, Q, sp.poles())
    except (MimoIlcError, np.linalg.LinAlgError, ValueError):
        return first, False
    if not (np.isfinite(achieved.norm) and achieved.norm < first.achieved_norm):
        return first, False
    note = (f"{d.regularisation.note}; solved for M SP with M the inverse of SP's minimum-phase "
            f"factor (exact: Lbar = Lbar' M), the direct problem stopped at "
            f"{first.achieved_norm:.7g}")
    reg = dataclasses.replace(d.regularisation, note=note)
    info = {**d.info, "preconditioned": "min-phase inverse", "n_states_lbar": lbar.n_states,
            "solver_limited": bool(d.info.get("solver_limited")),
            "direct_achieved_norm": float(first.achieved_norm)}
    return make_design(lbar, preview, gamma=d.gamma, achieved=achieved,
                       weighted_norm=d.weighted_norm, method=d.method, regularisation=reg,
                       unstable_zeros=sp.unstable_zeros(), gamma_bounds=d.gamma_bounds,
                       n_iterations=first.n_iterations + d.n_iterations, info=info), True
