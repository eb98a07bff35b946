"""The convex program of E11 on a frequency grid: fixed stable basis, per-frequency constraints,
solvers (used by :func:`mimoilc.hinf.convex.design_hinf_convex`).

``Lbar = sum_k phi_k Theta_k`` with FIR taps and fixed-pole sections (:func:`basis_generator`);
``sigma_max(E_k) <= t`` as an LMI (MIMO) or a second-order cone (SISO), solved by Clarabel
directly (:func:`solve_clarabel`) or through cvxpy (:func:`solve_cvxpy`, optional).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mimoilc.core.systems import StateSpaceModel
from mimoilc.errors import DesignError, NonFiniteError, OptionError, UnstableSystemError

# basis_generator is public (re-exported by mimoilc.hinf); the rest are internals of
# design_hinf_convex (importable, not part of the API).
__all__ = ["basis_generator"]


def basis_generator(n_taps: int, poles: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """SISO ``(A_b, B_b)`` whose state transfer functions are the basis ``phi_1, phi_2, ...``.

    States ``1 .. n_taps-1`` are the delay chain ``z^-k u``; then, for the poles, a cascade
    ``x_1 = u / (z - xi_1)``, ``x_j = x_(j-1) / (z - xi_j)`` (a complex pair is one real 2x2
    block, fed by the previous section). ``phi_0 = 1`` (the direct term) is implicit.

    Parameters
    ----------
    n_taps : int
        FIR taps including the direct term (``>= 1``).
    poles : array_like, optional
        Stable poles (``|xi| < 1``); complex poles need not be given with their conjugates
        (one of each pair is enough, duplicates of a conjugate are dropped).

    Returns
    -------
    A_b : ndarray, shape (n_b, n_b)
        ``n_b = n_taps - 1 + len(poles)`` (a complex pole counts twice).
    B_b : ndarray, shape (n_b, 1)

    Examples
    --------
    Two delay states and one pole at 0.5:

    >>> A_b, B_b = basis_generator(3, [0.5])
    >>> A_b
    array([[0. , 0. , 0. ],
           [1. , 0. , 0. ],
           [0. , 0. , 0.5]])
    >>> B_b.ravel()
    array([1., 0., 1.])
    """
    if int(n_taps) != n_taps or n_taps < 1:
        raise OptionError(f"n_taps must be an integer >= 1, got {n_taps!r}")
    n_taps = int(n_taps)
    nf = n_taps - 1
    blocks: list[np.ndarray] = []
    if poles is not None and np.size(poles):
        pl = np.atleast_1d(np.asarray(poles, dtype=complex))
        if not np.all(np.isfinite(pl)):
            raise NonFiniteError("basis poles contain NaN or inf")
        if np.any(np.abs(pl) >= 1.0):
            raise UnstableSystemError("basis poles must lie strictly inside the unit circle")
        seen: list[complex] = []
        for xi in pl:
            if abs(xi.imag) < 1e-12:
                blocks.append(np.array([[xi.real]]))
                continue
            if any(abs(np.conj(xi) - s) < 1e-12 for s in seen):
                continue
            seen.append(xi)
            blocks.append(np.array([[xi.real, -abs(xi.imag)], [abs(xi.imag), xi.real]]))
    nc = sum(b.shape[0] for b in blocks)
    n = nf + nc
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    if nf:
        B[0, 0] = 1.0
        for k in range(1, nf):
            A[k, k - 1] = 1.0
    i = nf
    prev = None
    for blk in blocks:
        m = blk.shape[0]
        A[i:i + m, i:i + m] = blk
        if prev is None:
            B[i, 0] = 1.0
        else:
            A[i, prev] = 1.0  # fed by the first state of the previous section
        prev = i
        i += m
    return A, B


def basis_response(A: np.ndarray, B: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``[1, (e^jw I - A)^-1 B]`` on the grid, shape ``(n_freq, 1 + n_b)``."""
    n = A.shape[0]
    out = np.ones((w.size, 1 + n), dtype=complex)
    if n:
        z = np.exp(1j * w)
        M = z[:, None, None] * np.eye(n) - A
        out[:, 1:] = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (w.size, n, 1)))[..., 0]
    return out


def lbar_model(theta: np.ndarray, A_b: np.ndarray, B_b: np.ndarray, q: int, p: int,
                Ts: float) -> StateSpaceModel:
    """``Lbar = sum_k phi_k Theta_k`` as a state-space model; ``theta`` shape ``(1 + n_b, q, p)``."""
    nb = A_b.shape[0]
    A = np.kron(np.eye(p), A_b)
    B = np.kron(np.eye(p), B_b)
    C = np.zeros((q, p * nb))
    for i in range(p):
        C[:, i * nb:(i + 1) * nb] = theta[1:, :, i].T
    return StateSpaceModel(A, B, C, theta[0], Ts)


def _svec_index(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows, columns and scale of Clarabel's PSD-triangle vectorisation (upper, column-major)."""
    c, r = np.tril_indices(n)  # (r <= c) in column-major order of the upper triangle
    scale = np.where(r == c, 1.0, np.sqrt(2.0))
    return r, c, scale


def _lmi_blocks(theta: np.ndarray, t: float, G: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Real form of ``[[t I, E_k], [E_k^H, t I]]`` for every frequency, shape ``(F, 4q, 4q)``.

    ``E_k = target_k I - theta G_k`` with ``theta`` ``(q, npar)``, ``G`` ``(F, npar, q)``.
    """
    F, _, q = G.shape
    I = np.eye(q)
    E = target[:, :1, None] * I - np.einsum("rj,kjc->krc", theta, G)
    Er, Ei = E.real, E.imag
    Z = np.zeros((F, q, q))
    tI = np.broadcast_to(t * I, (F, q, q))
    Hr = np.block([[tI, Er], [np.swapaxes(Er, 1, 2), tI]])
    Hi = np.block([[Z, Ei], [-np.swapaxes(Ei, 1, 2), Z]])
    return np.block([[Hr, -Hi], [Hi, Hr]])


def solve_clarabel(G, target, q, npar, options):
    """Minimise ``t`` subject to the per-frequency cone constraints, Clarabel called directly.

    Variables ``x = [vec(theta) (row-major, q * npar), t]``. SISO: second-order cones
    ``(t, Re e_k, Im e_k)``; MIMO: PSD-triangle cones of the ``4q x 4q`` real LMI, assembled by
    linearity (one vectorised evaluation of the affine map per variable).
    """
    import clarabel  # slow imports (~30 ms with scipy.sparse): the convex fallback only
    import scipy.sparse as sps

    F = G.shape[0]
    nv = q * npar + 1
    cvec = np.zeros(nv)
    cvec[-1] = 1.0
    if q == 1:
        g = G[:, :, 0]
        # s = b - A x in SOC(3) per frequency: (t, Re(target - g th), Im(target - g th))
        A = np.zeros((F, 3, nv))
        A[:, 0, -1] = -1.0
        A[:, 1, :npar] = g.real
        A[:, 2, :npar] = g.imag
        b = np.zeros((F, 3))
        b[:, 1] = target[:, 0].real
        b[:, 2] = target[:, 0].imag
        A = sps.csc_matrix(A.reshape(3 * F, nv))
        b = b.ravel()
        cones = [clarabel.SecondOrderConeT(3)] * F
    else:
        n = 4 * q
        r, c, sc = _svec_index(n)
        M0 = _lmi_blocks(np.zeros((q, npar)), 0.0, G, target)[:, r, c] * sc   # (F, m)
        cols = []
        for j in range(nv - 1):
            th = np.zeros(q * npar)
            th[j] = 1.0
            Mj = _lmi_blocks(th.reshape(q, npar), 0.0, G, target)[:, r, c] * sc - M0
            cols.append(-Mj.ravel())
        Mt = _lmi_blocks(np.zeros((q, npar)), 1.0, G, target)[:, r, c] * sc - M0
        cols.append(-Mt.ravel())
        A = sps.csc_matrix(np.column_stack(cols))
        A.eliminate_zeros()
        b = M0.ravel()
        cones = [clarabel.PSDTriangleConeT(n)] * F
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    for k, v in (options or {}).items():
        setattr(settings, k, v)
    solver = clarabel.DefaultSolver(sps.csc_matrix((nv, nv)), cvec, A, b, cones, settings)
    sol = solver.solve()
    status = str(sol.status)
    if "Solved" not in status:
        raise DesignError(f"convex E11 solver status {status}")
    x = np.asarray(sol.x)
    return x[:-1].reshape(q, npar), float(x[-1]), status, int(sol.iterations), sol.solve_time


def solve_cvxpy(G, target, q, npar, options):
    """The same program as :func:`_solve_clarabel`, stated in cvxpy (solver Clarabel)."""
    import cvxpy as cp

    F = G.shape[0]
    theta = cp.Variable((q, npar))
    t = cp.Variable()
    cons = []
    if q == 1:
        g = G[:, :, 0]
        er = target[:, 0].real - g.real @ theta[0]
        ei = target[:, 0].imag - g.imag @ theta[0]
        cons.append(cp.norm(cp.vstack([er, ei]), 2, axis=0) <= t)
    else:
        I = np.eye(q)
        Z = np.zeros((q, q))
        for k in range(F):
            Er = target[k, 0].real * I - theta @ G[k].real
            Ei = target[k, 0].imag * I - theta @ G[k].imag
            Hr = cp.bmat([[t * I, Er], [Er.T, t * I]])
            Hi = cp.bmat([[Z, Ei], [-Ei.T, Z]])
            M = cp.bmat([[Hr, -Hi], [Hi, Hr]])
            cons.append(0.5 * (M + M.T) >> 0)
    prob = cp.Problem(cp.Minimize(t), cons)
    try:
        prob.solve(solver=cp.CLARABEL, **(options or {}))
    except cp.error.SolverError as exc:
        raise DesignError(f"convex E11 solver failed: {exc}") from exc
    if prob.status not in ("optimal", "optimal_inaccurate") or theta.value is None:
        raise DesignError(f"convex E11 solver status {prob.status!r}")
    return (theta.value, float(t.value), prob.status, int(prob.solver_stats.num_iters or 0),
            prob.solver_stats.solve_time)
