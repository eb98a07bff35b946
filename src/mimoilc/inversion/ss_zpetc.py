"""Zero-phase MIMO ZPETC of a plant with unstable zeros, in state space (E10, common factor).

With the default common zero-phase factor (:mod:`mimoilc.inversion.mimo_zpetc`) the E10 filter
does not depend on the unimodular ``U, V`` of the Smith form:

    L = D_R M rev(eps_ru) / (beta_r z^K eps_rs) = phi_r G^-1,    L G = phi_r I,

with ``phi_r(z) = eps_ru(z) eps_ru(1/z) / beta_r``, ``eps_ru`` the (monic) unstable part of the
last invariant factor ``eps_r`` and ``beta_r = eps_ru(1)^2``. ``eps_r`` is the least common
denominator of the entries of ``N_R^-1`` (``N_R^-1 = V S^-1 U``), so ``eps_ru`` is the unstable
part of the *minimal polynomial* of the poles of ``G^-1``: when the unstable zeros of ``G`` are
distinct (each sits in one invariant factor only, the generic case), it is their characteristic
polynomial ``f(z) = prod (z - u_k)``. This module computes that filter from the realisation of
``G``, in floating point, without polynomial matrices:

1. **Inverse with preview.** ``H = z^-p G^-1`` by the delayed left inverse of
   :mod:`mimoilc.inversion.ss_inverse` (``p`` from the zeros at infinity, AB08ND). Its state
   matrix has the zeros of ``G`` (and ``0``) as eigenvalues, the unstable ones among them.
2. **Stable/unstable split.** An ordered real Schur form puts the ``m`` eigenvalues with
   ``|z| >= 1 - unstable_tol`` last; a Sylvester equation decouples the two blocks, so
   ``H = H_s + H_u`` with ``H_u = C_u (zI - A_u)^-1 B_u`` carrying exactly the unstable zeros
   (their number is checked against AB08ND's zeros of ``G``).
3. **The replacement, stable by construction.** ``L = z^(p + m) Lbar`` with

       Lbar = [z^-m f(z)] [f(1/z)] H / beta,   beta = f(1)^2,

   where both brackets are causal FIR filters (polynomials in ``z^-1`` of degree ``m``). On
   ``H_u`` the first one cancels the unstable poles *exactly*, by the Cayley-Hamilton identity
   ``f(z) (zI - A_u)^-1 = sum_{k=1}^{m} f_k sum_{j<k} z^(k-1-j) A_u^j`` (``f(A_u) = 0``): so
   ``z^-m f(z) H_u = sum_{d=1}^{m} E_d z^-d`` with ``E_d = sum_k f_k C_u A_u^(d-1-m+k) B_u``, an
   FIR matrix, and the unstable states never enter ``Lbar``. Its poles are the stable zeros of
   ``G`` and ``0``; the preview is ``p + m`` (``d + m`` of E9 for ``p = q = 1``), the least one
   (the feedthrough of ``Lbar`` is ``f(0) H(inf) / beta != 0``).
4. **Realisation and check.** One shift register of the input feeds both FIR parts and ``H_s``;
   the result is reduced to a minimal balanced realisation (as in
   :mod:`mimoilc.inversion.ss_inverse`) and checked: ``Lbar`` stable and
   ``max_w sigma_max(L G - phi I) / max_w phi`` below a tolerance that grows with the condition
   number of ``G`` on the unit circle. The dispatcher in :mod:`mimoilc.inversion.mimo_zpetc`
   falls back to the Smith-form route when a check fails.

What it refuses (``ok`` false, ``reason`` says why): unstable zeros closer to each other than
``cluster_rtol`` (a repeated zero may sit in several invariant factors, and then ``eps_ru`` is
not ``f``: the Smith form decides), an eigenvalue count that does not match AB08ND, a
Sylvester split too ill-conditioned, and a failed check.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import schur, solve_sylvester

from mimoilc import _validate
from mimoilc.core.linalg import sigma_max
from mimoilc.core.modal_sum import evaluate_schur
from mimoilc.core.simulate import schur_form
from mimoilc.core.systems import StateSpaceModel
from mimoilc.inversion.ss_inverse import (
    _delayed_inverse,
    _reduced,
    inverse_memory,
    inverse_preview,
)

__all__ = ["StateSpaceZpetc", "state_space_zpetc", "zero_phase_normalisation", "zero_phase_values"]


@dataclass(frozen=True, eq=False, repr=False)
class StateSpaceZpetc:
    """``L = phi G^-1 = z^preview Lbar`` of a square plant with unstable zeros, and its checks.

    Attributes
    ----------
    lbar : StateSpaceModel or None
        The causal part, shape ``(m, m)``, stable (``None`` when a step failed early).
    preview : int
        ``p + m`` [samples]: ``p`` from the zeros at infinity, ``m`` unstable zeros.
    ok : bool
        All checks passed (``reason`` says which one failed otherwise).
    reason : str
        Empty when ``ok``.
    unstable_zeros : ndarray of complex
        The compensated zeros (eigenvalues of ``A_u``), sorted.
    beta : float
        ``|f(e^{j w_n})|^2`` (:func:`zero_phase_normalisation`).
    normalised_at_w : float
        ``w_n`` [rad/sample]: ``0`` unless ``f(1) = 0``.
    lg_error : float
        ``max_w sigma_max(L G - phi I) / max_w phi`` on the check grid.
    tolerance : float
        The accepted ``lg_error``: ``max(1e-7, 1e-11 * condition)``.
    condition : float
        ``max_w cond_2(G(e^jw))`` on the check grid.
    inverse_preview : int
        ``p``.
    realisation : str
        ``"balanced"``, ``"minimal"`` or ``"full"`` (which realisation of ``Lbar`` was kept).
    n_states_full : int
        States before the reduction.

    Examples
    --------
    >>> from mimoilc import StateSpaceModel
    >>> r = state_space_zpetc(StateSpaceModel.from_zpk([-1.5], [0.5], 1.0, 1.0))
    >>> r.ok, r.preview, float(r.phi([0.0])[0])
    (True, 1, 1.0)
    """

    lbar: StateSpaceModel | None
    preview: int
    ok: bool
    reason: str
    unstable_zeros: np.ndarray
    beta: float
    normalised_at_w: float
    lg_error: float
    tolerance: float
    condition: float
    inverse_preview: int
    realisation: str
    n_states_full: int

    def phi(self, w) -> np.ndarray:
        """``phi(e^{jw}) = |f(e^{jw})|^2 / beta``, shape ``(n_freq,)``."""
        z = np.exp(1j * np.atleast_1d(np.asarray(w, dtype=float)))
        return zero_phase_values(self.unstable_zeros, self.beta, z)


def zero_phase_values(zeros: np.ndarray, beta: float, z: np.ndarray) -> np.ndarray:
    """The zero-phase factor ``phi(z) = |prod_k (z - u_k)|^2 / beta`` at points ``z``.

    Parameters
    ----------
    zeros : ndarray of complex, shape (m,)
        The compensated zeros ``u_k`` (conjugate pairs complete).
    beta : float
        The normalisation (:func:`zero_phase_normalisation`).
    z : ndarray of complex, shape (n_z,)
        Points on the unit circle.

    Returns
    -------
    ndarray of float, shape (n_z,)
        Ones when ``zeros`` is empty.

    Examples
    --------
    >>> zero_phase_values(np.array([2.0 + 0j]), 1.0, np.array([1.0, -1.0]))
    array([1., 9.])
    """
    if zeros.size == 0:
        return np.ones(z.size)
    return np.abs(np.prod(z[:, None] - zeros[None, :], axis=1)) ** 2 / beta


def zero_phase_normalisation(f: np.ndarray) -> tuple[float, float]:
    """``(beta, w_n)`` for the monic real polynomial ``f`` (ascending coefficients).

    ``beta = f(1)^2`` at ``w_n = 0``; if ``|f(1)| <= 1e-8 sum|f_k|``, ``f(-1)^2`` at ``pi``, else
    ``|f(j)|^2`` at ``pi/2`` (the rule of the Smith route, theory pages: MIMO ZPETC).

    Parameters
    ----------
    f : ndarray of float, shape (m + 1,)
        Coefficients ``f_0 .. f_m`` (ascending powers of ``z``).

    Returns
    -------
    beta : float
        ``|f(e^{j w_n})|^2``, so that ``phi = |f|^2 / beta`` is 1 at ``w_n``.
    w_n : float
        [rad/sample].

    Examples
    --------
    >>> zero_phase_normalisation(np.array([-2.0, 1.0]))  # f = z - 2
    (1.0, 0.0)
    """
    size = float(np.sum(np.abs(f)))
    for w in (0.0, np.pi):
        v = float(np.polyval(f[::-1], np.cos(w)))
        if abs(v) > 1e-8 * size:
            return v * v, w
    return float(abs(np.polyval(f[::-1], 1j)) ** 2), float(np.pi / 2)


def _schur_response(m: StateSpaceModel, z: np.ndarray) -> np.ndarray:
    """``C (zI - A)^-1 B + D`` by triangular solves on the Schur form (backward stable, also for
    the nilpotent blocks of delays, where a modal evaluation loses digits), ``(n_z, p, q)``."""
    if m.n_states == 0:
        return np.broadcast_to(m.D, (z.size,) + m.D.shape).astype(complex)
    return evaluate_schur(*schur_form(m.A, m.B, m.C), m.D, z)


def _split(full: StateSpaceModel, unstable_tol: float):
    """``H = H_s + H_u`` by an ordered real Schur form and a Sylvester equation.

    Returns ``(A_s, B_s, C_s, A_u, B_u, C_u, x_norm)`` with ``x_norm`` the norm of the
    decoupling solution (its conditioning).
    """
    A, B, C = full.A, full.B, full.C
    T, Z, ns = schur(A, output="real",
                     sort=lambda re, im: np.hypot(re, im) < 1.0 - unstable_tol)
    Bt, Ct = Z.T @ B, C @ Z
    A11, A12, A22 = T[:ns, :ns], T[:ns, ns:], T[ns:, ns:]
    if ns and A22.size:
        X = solve_sylvester(A11, -A22, -A12)  # A11 X - X A22 + A12 = 0
    else:
        X = np.zeros((ns, A.shape[0] - ns))
    B1, B2 = Bt[:ns] - X @ Bt[ns:], Bt[ns:]
    C1, C2 = Ct[:, :ns], Ct[:, :ns] @ X + Ct[:, ns:]
    return A11, B1, C1, A22, B2, C2, float(np.linalg.norm(X)) if X.size else 0.0


def _fir_of_unstable(A22, B2, C2, f: np.ndarray) -> list:
    """``E_d`` (``d = 1 .. m``) with ``z^-m f(z) C_u (zI - A_u)^-1 B_u = sum_d E_d z^-d``.

    ``f`` ascending, monic, ``f(A_u) = 0`` (module docstring, step 3).
    """
    m = A22.shape[0]
    M, AjB = [], B2
    for _ in range(m):
        M.append(C2 @ AjB)
        AjB = A22 @ AjB
    return [sum(f[k] * M[d - 1 - m + k] for k in range(m + 1 - d, m + 1)) for d in range(1, m + 1)]


def _assemble(A1, B1, C1, D, c: np.ndarray, W: list, Ts: float) -> StateSpaceModel:
    """``Lbar = c(z^-1) H_s + sum_d W_d z^-d`` on one shift register of the input.

    ``c`` holds the scalar FIR ``c_0 .. c_n`` (``n = len(W)``), ``H_s = (A1, B1, C1, D)``.
    """
    ns, q = B1.shape
    p = C1.shape[0]
    n = len(W)
    N = ns + n * q
    A = np.zeros((N, N))
    B = np.zeros((N, q))
    C = np.zeros((p, N))
    A[:ns, :ns] = A1
    B[:ns] = c[0] * B1
    C[:, :ns] = C1
    for d in range(1, n + 1):  # register block d - 1 holds y(k - d)
        cols = slice(ns + (d - 1) * q, ns + d * q)
        A[:ns, cols] = c[d] * B1
        C[:, cols] = c[d] * D + W[d - 1]
        if d == 1:
            B[cols] = np.eye(q)
        else:
            A[cols, ns + (d - 2) * q:ns + (d - 1) * q] = np.eye(q)
    return StateSpaceModel(A, B, C, c[0] * D, Ts)


def state_space_zpetc(g: StateSpaceModel, *, unstable_tol: float = 1e-9,
                      cluster_rtol: float = 1e-6, rcond: float = 1e-10,
                      n_check: int = 1024) -> StateSpaceZpetc:
    """The common-factor MIMO ZPETC ``L = phi G^-1`` (E10) from the realisation, checked.

    Parameters
    ----------
    g : StateSpaceModel
        Square (``m x m``), stable, minimal, of full normal rank, normalised (the caller).
    unstable_tol : float
        Zeros with ``|z| >= 1 - unstable_tol`` are compensated (as on the Smith route).
    cluster_rtol : float
        Unstable zeros closer than ``cluster_rtol * max(1, |u|)`` to each other are refused
        (module docstring).
    rcond : float
        Cut-off of the delayed left inverse (:func:`mimoilc.inversion.ss_inverse.state_space_inverse`).
    n_check : int
        Points of the check grid on ``[0, pi]`` [rad/sample].

    Returns
    -------
    StateSpaceZpetc
        ``ok`` false, with ``reason``, when a step or the check fails.

    Raises
    ------
    ResourceError
        The arrays would exceed the memory limit (estimated before any is allocated).

    Examples
    --------
    ``G = (z - 2) / ((z - 0.5) (z - 0.2))``: ``L G = |e^jw - 2|^2``, preview ``1 + 1``.

    >>> from mimoilc import StateSpaceModel
    >>> r = state_space_zpetc(StateSpaceModel.from_zpk([2.0], [0.5, 0.2], 1.0, 1.0))
    >>> r.ok, r.preview, r.unstable_zeros.real.round(12).tolist(), r.beta
    (True, 2, [2.0], 1.0)
    """
    m_ch = g.n_outputs
    w = np.linspace(0.0, np.pi, int(n_check))
    z = np.exp(1j * w)
    empty = np.zeros(0, dtype=complex)
    p, _ = inverse_preview(g)
    # the inverse's arrays, and the assembled Lbar (at most n + p m + 2 n m states)
    _validate.require_memory(inverse_memory(g.n_states * (1 + 2 * m_ch), m_ch, p, int(n_check)),
                             "the state-space MIMO ZPETC (E10)")

    def fail(reason, lbar=None, zeros=empty, beta=float("nan"), wn=0.0, err=float("nan"),
             tol=float("nan"), cond=float("nan"), how="full", nfull=0):
        return StateSpaceZpetc(lbar, p + zeros.size, False, reason, zeros, beta, wn, err, tol,
                               cond, p, how, nfull)

    full, residual = _delayed_inverse(g, p, rcond)
    if not residual <= 1e-8:
        return fail(f"no causal left inverse with preview {p} (max|K T_p - E| = {residual:.2e})")
    A1, B1, C1, A22, B2, C2, xnorm = _split(full, unstable_tol)
    lam = np.sort_complex(np.linalg.eigvals(A22)) if A22.size else empty
    zg = g.zeros()
    n_unst = int(np.sum(np.abs(zg) >= 1.0 - unstable_tol))
    if lam.size != n_unst:
        return fail(f"{lam.size} unstable poles of z^-p G^-1 but {n_unst} unstable zeros of G "
                    "(AB08ND)", zeros=lam)
    if lam.size == 0:
        return fail("no unstable zero: the exact inverse applies")
    if lam.size > 1:
        gap = np.abs(lam[:, None] - lam[None, :]) / np.maximum(1.0, np.abs(lam))[:, None]
        gap[np.diag_indices(lam.size)] = np.inf
        if np.min(gap) <= cluster_rtol:
            return fail(f"unstable zeros {np.min(gap):.2g} apart (relative): a repeated zero "
                        "may sit in several invariant factors; the Smith form decides", zeros=lam)
    if not xnorm < 1e8:
        return fail(f"the stable/unstable split is ill-conditioned (|X| = {xnorm:.2g})", zeros=lam)
    f = np.real(np.poly(lam))[::-1]  # ascending, monic
    beta, wn = zero_phase_normalisation(f)
    m = lam.size
    W0 = _fir_of_unstable(A22, B2, C2, f)  # z^-m f(z) H_u
    g2 = f  # f(1/z) = sum f_k z^-k
    g1 = f[::-1]  # z^-m f(z) = sum f_{m-k} z^-k
    c = np.convolve(g1, g2) / beta
    W = [sum(g2[k] * W0[d - k - 1] for k in range(0, min(d, m + 1)) if d - k - 1 < m) / beta
         for d in range(1, 2 * m + 1)]
    big = _assemble(A1, B1, C1, full.D, c, W, g.Ts)
    if big.n_states and not big.is_stable():
        return fail(f"Lbar has a pole of modulus {big.spectral_radius():.6g} >= 1", zeros=lam)
    lbar, how = _reduced(big, w[::4])
    Gf = _schur_response(g, z)
    s = np.linalg.svd(Gf, compute_uv=False)
    cond = float(np.max(s[:, 0] / np.maximum(s[:, -1], np.finfo(float).tiny)))
    tol = max(1e-7, 1e-11 * cond)
    phi = zero_phase_values(lam, beta, z)
    X = (z ** (p + m))[:, None, None] * (_schur_response(lbar, z) @ Gf)
    err = float(np.max(sigma_max(X - phi[:, None, None] * np.eye(m_ch))) / np.max(phi))
    args = dict(zeros=lam, beta=beta, wn=wn, err=err, tol=tol, cond=cond, how=how,
                nfull=big.n_states)
    if not err <= tol:
        return fail(f"max sigma(L G - phi I) / max phi = {err:.2e} > {tol:.2e}", lbar, **args)
    if lbar.n_states and not lbar.is_stable():
        return fail("the reduced Lbar is not stable", lbar, **args)
    return StateSpaceZpetc(lbar, p + m, True, "", lam, beta, wn, err, tol, cond, p, how,
                           big.n_states)
