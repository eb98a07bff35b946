"""The exact inverse with preview of a square minimum-phase plant, in state space (E10).

For a square, stable ``G`` whose transmission zeros all lie strictly inside the unit circle, the
MIMO ZPETC filter (E10; theory pages: MIMO ZPETC) has ``L_S S = I``: it is the exact inverse
``L = G^-1 = z^p Lbar``, and for the least preview ``p`` that makes ``Lbar = z^-p G^-1`` proper
(causal) it is unique. So it needs no polynomial matrices: this module computes it from the
realisation ``(A, B, C, D)`` of ``G`` (``n`` states, ``m`` channels) in floating point.

1. **Preview.** ``p`` is the largest order of the zeros at infinity of ``G`` (the degree of the
   polynomial part of ``G^-1``, i.e. of its interactor), read from the infinite elementary
   divisors of the Rosenbrock pencil ``[[A - zI, B], [C, D]]`` that SLICOT AB08ND finds by
   rank-revealing (staircase) deflation.
2. **Delayed left inverse.** Stacking ``p + 1`` samples, ``Y_p(k) = O_p x(k) + T_p U_p(k)`` with
   ``O_p = [C; CA; ...; CA^p]`` and ``T_p`` the block lower-triangular Toeplitz matrix of the
   Markov parameters ``D, CB, ..., CA^(p-1)B``. A causal left inverse with delay ``p`` exists
   exactly when ``K T_p = [I, 0, ..., 0]`` has a solution; ``K`` is the least-norm one (SVD,
   relative rank tolerance ``rcond``), so that ``K`` ignores the output directions the inputs
   cannot reach. Then ``u(k) = K (Y_p(k) - O_p x(k))`` and ``x(k + 1) = A x(k) + B u(k)``.
3. **Realisation.** ``Lbar`` maps ``y(k)`` to ``u(k - p)``; its state is ``x(k - p)`` and a shift
   register of ``y(k - p) .. y(k - 1)``: ``n + p m`` states, whose ``x`` part has the state matrix
   ``A - B K O_p`` (eigenvalues: the zeros of ``G`` and ``0``). This is reduced to a minimal
   *balanced* realisation (SLICOT AB09AD, square-root balance and truncate at the rounding level
   of the Hankel singular values; TB01PD as the fallback), kept only if it agrees with the full
   one to ``1e-10`` relative on the unit circle. For ``D = 0`` and ``CB`` invertible ``p = 1``,
   ``K = [0, (CB)^-1]``, and ``Lbar`` is the classical ``n``-state inverse with ``A - B (CB)^-1 C A``.
   In general the McMillan degree of ``Lbar`` may differ from ``n`` (it is that of ``z^-p G^-1``).
4. **Check.** ``sigma_max(I - z^p Lbar G)`` on a grid of the unit circle must stay below a
   tolerance that grows with the plant's condition number ``max_w cond(G(e^jw))``, ``Lbar`` must
   be stable and its feedthrough (the leading coefficient of ``G^-1``) non-negligible (else ``p``
   was not the least preview). :func:`state_space_inverse` reports the outcome; the dispatcher in
   :mod:`mimoilc.inversion.mimo_zpetc` falls back to the Smith-form route when it fails.

References: the structure algorithm of L. M. Silverman, "Inversion of multivariable linear
systems", IEEE Trans. Autom. Control 14 (1969) 270-276, and M. K. Sain, J. L. Massey,
"Invertibility of linear time-invariant dynamical systems", ibid. 141-149 (the rank test on
``T_p``); P. Van Dooren, "The generalized eigenstructure problem in linear system theory", IEEE
Trans. Autom. Control 26 (1981) 111-129 (the staircase deflation in AB08ND).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from slycot import ab08nd, ab09ad

from mimoilc import _validate
from mimoilc.core.linalg import sigma_max
from mimoilc.core.systems import StateSpaceModel

__all__ = ["StateSpaceInverse", "inverse_preview", "state_space_inverse", "inverse_memory"]


def inverse_memory(n: int, m: int, p: int, n_check: int) -> float:
    """Bytes of the largest arrays of the delayed left inverse and its check (an estimate).

    ``T_p`` and its pseudo-inverse (``((p + 1) m)^2`` each, three copies in the SVD), the
    ``n + p m``-state realisation and its Schur form, and the responses on the check grid.

    Parameters
    ----------
    n, m, p, n_check : int
        States, channels, preview, check points.

    Returns
    -------
    float

    Examples
    --------
    >>> inverse_memory(30, 4, 1, 1024) < 1e7
    True
    """
    k = (p + 1) * m
    N = n + p * m
    return 8.0 * (4 * k * k + 4 * N * N) + 16.0 * n_check * (6 * m * m + 2 * N * m)


@dataclass(frozen=True, eq=False, repr=False)
class StateSpaceInverse:
    """``G^-1 = z^preview Lbar`` of a square minimum-phase plant and how well it checked out.

    Attributes
    ----------
    lbar : StateSpaceModel
        The causal part ``Lbar = z^-preview G^-1``, shape ``(m, m)``, minimal and balanced when
        that passed its check (``realisation``).
    preview : int
        ``p`` [samples]: the least one making ``z^-p G^-1`` proper.
    ok : bool
        All checks passed (``reason`` says which one failed otherwise).
    reason : str
        Empty when ``ok``.
    lg_error : float
        ``max_w sigma_max(I - z^p Lbar(e^jw) G(e^jw))`` on the check grid.
    tolerance : float
        The accepted ``lg_error``: ``max(1e-7, 1e-11 * condition)``.
    condition : float
        ``max_w cond_2(G(e^jw))`` on the check grid.
    left_inverse_residual : float
        ``max|K T_p - [I, 0, ..., 0]|`` of the delayed left inverse (step 2).
    n_states_full : int
        States before reduction (``n + p m``).
    realisation : {"balanced", "minimal", "full"}
        Which realisation of ``Lbar`` was kept.
    infinite_zero_orders : tuple of int
        Orders of the zeros at infinity of ``G`` (AB08ND), one entry per zero.

    Examples
    --------
    >>> from mimoilc import StateSpaceModel
    >>> inv = state_space_inverse(StateSpaceModel.from_zpk([0.5], [0.9, 0.2], 1.0, 1.0))  # z^-1 G^-1: 2 states
    >>> inv.ok, inv.preview, inv.lbar.n_states, inv.infinite_zero_orders
    (True, 1, 2, (1,))
    """

    lbar: StateSpaceModel
    preview: int
    ok: bool
    reason: str
    lg_error: float
    tolerance: float
    condition: float
    left_inverse_residual: float
    n_states_full: int
    realisation: str
    infinite_zero_orders: tuple


def inverse_preview(g: StateSpaceModel) -> tuple[int, tuple]:
    """The least preview ``p`` with ``z^-p G^-1`` proper, and the orders of the zeros at infinity.

    Parameters
    ----------
    g : StateSpaceModel
        Square, minimal, of full normal rank, shape ``(m, m)``.

    Returns
    -------
    preview : int
        The largest order of a zero at infinity of ``G`` (``0`` when ``D`` is invertible).
    orders : tuple of int
        The orders of all zeros at infinity, ascending (AB08ND's ``INFZ``, from the infinite
        elementary divisors of the system pencil).

    Examples
    --------
    Two channels delayed by one and by three samples:

    >>> from mimoilc import StateSpaceModel
    >>> g = StateSpaceModel.delay(1, 1, 1.0).append(StateSpaceModel.delay(3, 1, 1.0))
    >>> inverse_preview(g)
    (3, (1, 3))
    """
    n, m = g.n_states, g.n_outputs
    if n == 0:
        return 0, ()
    out = ab08nd(n, m, m, g.A.copy(), g.B.copy(), g.C.copy(), g.D.copy())
    dinfz, infz = int(out[2]), np.asarray(out[5])
    orders = []  # INFZ(q): the number of zeros at infinity of order (degree) q
    for q in range(1, dinfz + 1):
        orders += [q] * int(infz[q - 1])
    return (max(orders) if orders else 0), tuple(orders)


def _markov_stack(g: StateSpaceModel, p: int):
    """``O_p`` (shape ``((p+1) m, n)``) and ``T_p`` (shape ``((p+1) m, (p+1) m)``)."""
    A, B, C, D = g.A, g.B, g.C, g.D
    m = g.n_outputs
    blocks, obs = [D], [C]
    AjB, CAj = B, C
    for _ in range(p):
        blocks.append(C @ AjB)
        AjB = A @ AjB
        CAj = CAj @ A
        obs.append(CAj)
    T = np.zeros(((p + 1) * m, (p + 1) * m))
    for i in range(p + 1):
        for j in range(i + 1):
            T[i * m:(i + 1) * m, j * m:(j + 1) * m] = blocks[i - j]
    return np.vstack(obs), T


def _delayed_inverse(g: StateSpaceModel, p: int, rcond: float):
    """The ``n + p m``-state realisation of ``Lbar`` (step 3) and ``max|K T_p - E|``."""
    A, B = g.A, g.B
    n, m = g.n_states, g.n_outputs
    O, T = _markov_stack(g, p)
    E = np.zeros((m, (p + 1) * m))
    E[:, :m] = np.eye(m)
    K = E @ np.linalg.pinv(T, rcond=rcond)
    residual = float(np.max(np.abs(K @ T - E)))
    Ks = [K[:, i * m:(i + 1) * m] for i in range(p + 1)]
    N = n + p * m
    AL, BL, CL = np.zeros((N, N)), np.zeros((N, m)), np.zeros((m, N))
    KO = K @ O
    AL[:n, :n] = A - B @ KO
    CL[:, :n] = -KO
    for i in range(p):  # register block i holds y(k - p + i)
        cols = slice(n + i * m, n + (i + 1) * m)
        AL[:n, cols] = B @ Ks[i]
        CL[:, cols] = Ks[i]
        if i < p - 1:
            AL[cols, n + (i + 1) * m:n + (i + 2) * m] = np.eye(m)
    BL[:n] = B @ Ks[p]
    if p:
        BL[n + (p - 1) * m:] = np.eye(m)
    return StateSpaceModel(AL, BL, CL, Ks[p], g.Ts), residual


def _reduced(full: StateSpaceModel, w: np.ndarray) -> tuple[StateSpaceModel, str]:
    """A balanced minimal realisation of the stable ``full``, else a TB01PD one, else ``full``;
    a reduction is kept only if it matches ``full`` to ``1e-10`` relative on ``w``."""
    if full.n_states == 0:
        return full, "full"
    ref = full.freqresp(w)
    scale = max(float(np.max(np.abs(ref))), 1e-300)

    def agrees(red):
        return float(np.max(np.abs(red.freqresp(w) - ref))) / scale < 1e-10

    m, q = full.n_outputs, full.n_inputs
    try:
        nr, Ar, Br, Cr, _ = ab09ad("D", "B", "N", full.n_states, q, m, full.A.copy(),
                                   full.B.copy(), full.C.copy())
        bal = StateSpaceModel(Ar[:nr, :nr], Br[:nr, :q], Cr[:m, :nr], full.D, full.Ts)
        if agrees(bal):
            return bal, "balanced"
    except Exception:  # noqa: BLE001  (SLICOT refuses, e.g. a numerically unstable A)
        pass
    for tol in (1e-10, None):
        red = full.minimal(tol=tol)
        if red.n_states < full.n_states and agrees(red):
            return red, "minimal"
    return full, "full"


def state_space_inverse(g: StateSpaceModel, *, rcond: float = 1e-10,
                        n_check: int = 1024) -> StateSpaceInverse:
    """The exact inverse ``G^-1 = z^p Lbar`` of a minimum-phase plant, checked (E10).

    E10 with ``L_S S = I``, computed from the realisation (module docstring).

    Parameters
    ----------
    g : StateSpaceModel
        Square (``m x m``), stable, minimal, of full normal rank, with all transmission zeros
        strictly inside the unit circle (the caller checks; otherwise ``Lbar`` is unstable and
        ``ok`` is false).
    rcond : float
        Relative singular-value cut-off of the least-norm solution of ``K T_p = [I, 0, ..]``.
    n_check : int
        Points of the check grid on ``[0, pi]`` [rad/sample].

    Returns
    -------
    StateSpaceInverse
        ``ok`` false (with ``reason``) when ``K T_p = E`` has no solution, ``Lbar`` is unstable,
        its feedthrough vanishes, or ``I - z^p Lbar G`` exceeds the tolerance.

    Raises
    ------
    ResourceError
        The arrays would exceed the memory limit (:func:`inverse_memory`, estimated first).

    Examples
    --------
    A 2 x 2 plant with ``D = 0`` and ``CB`` invertible: preview 1, and ``Lbar`` has as many
    states as ``G``.

    >>> import numpy as np
    >>> from mimoilc import StateSpaceModel
    >>> A = np.diag([0.5, 0.2, -0.3])
    >>> B = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    >>> C = np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.3]])
    >>> inv = state_space_inverse(StateSpaceModel(A, B, C, np.zeros((2, 2)), 1.0))
    >>> inv.ok, inv.preview, inv.lbar.n_states, inv.lg_error < 1e-12
    (True, 1, 3, True)
    """
    m = g.n_outputs
    p, orders = inverse_preview(g)
    _validate.require_memory(inverse_memory(g.n_states, m, p, int(n_check)),
                             "the state-space inverse (E10)")
    w = np.linspace(0.0, np.pi, int(n_check))
    z = np.exp(1j * w)
    Gf = g.freqresp(w)
    s = np.linalg.svd(Gf, compute_uv=False)
    condition = float(np.max(s[:, 0] / np.maximum(s[:, -1], np.finfo(float).tiny)))
    tolerance = max(1e-7, 1e-11 * condition)
    full, residual = _delayed_inverse(g, p, rcond)

    def result(lbar, ok, reason, err=float("nan"), how="full"):
        return StateSpaceInverse(lbar, p, ok, reason, err, tolerance, condition, residual,
                                 full.n_states, how, orders)

    if not residual <= 1e-8:
        return result(full, False, f"no causal left inverse with preview {p} (max|K T_p - E| "
                                   f"= {residual:.2e})")
    if full.n_states and full.spectral_radius() >= 1.0:
        return result(full, False, f"A - B K O_p has a pole of modulus "
                                   f"{full.spectral_radius():.6g} >= 1")
    lbar, how = _reduced(full, w[::4])
    Lf = lbar.freqresp(w)
    if p > 0 and np.max(np.abs(lbar.D)) <= 1e-8 * np.max(np.abs(Lf)):
        return result(lbar, False, f"the feedthrough of Lbar vanishes: preview {p} is not the "
                                   "least", how=how)
    X = (z ** p)[:, None, None] * (Lf @ Gf)
    err = float(np.max(sigma_max(np.eye(m) - X)))
    if not err <= tolerance:
        return result(lbar, False, f"max sigma(I - L G) = {err:.2e} > {tolerance:.2e}", err, how)
    if lbar.n_states and not lbar.is_stable():
        return result(lbar, False, "the reduced Lbar is not stable", err, how)
    return result(lbar, True, "", err, how)
