"""Generalised plants and weights of the H-infinity learning-filter problem (E11; theory pages: H-infinity).

The pieces :mod:`mimoilc.hinf` assembles and hands to SLICOT SB10DD: the causal weight ``W`` for a
zero-phase ``Q = q_c(z) q_c(1/z) I`` (and its regularisations), the exact absorption of the delay
of a strictly proper ``SP``, the exact output scaling, the single- and two-block generalised
plants, and the SB10DD call itself. See :mod:`mimoilc.hinf` for the formulation.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from slycot import sb10dd
from slycot.exceptions import SlycotError

from mimoilc.core.filters import ZeroPhaseFilter
from mimoilc.core.sections import tf2sos, tf2ss
from mimoilc.core.systems import StateSpaceModel
from mimoilc.errors import DesignError, NonFiniteError, NotSquareError, OptionError

# The public part: the weight factorisation (re-exported by mimoilc.hinf) and ``mirror`` (used
# by mimoilc.inversion.zmetc). The other functions are the internals of mimoilc.hinf (importable,
# documented in their docstrings, not part of the API).
__all__ = ["SB10DD_INFO", "regularised_weight", "mirror"]

SB10DD_INFO = {
    1: "T2 has a zero on the unit circle (SB10DD A3)",
    2: "SP has a zero on the unit circle (SB10DD A4); E11 has no regular solution",
    3: "D12 is rank deficient",
    4: "D21 = SP1(inf) is rank deficient; pass rho > 0",
}


def _deflate(b: np.ndarray, root: float) -> tuple[np.ndarray, int]:
    """Divide out every factor ``(z - root)`` of ``b`` (``root = +-1``), exactly and repeatedly."""
    scale = np.max(np.abs(b))
    k = 0
    while b.size > 1 and abs(np.polyval(b, root)) <= 1e-9 * scale * b.size:
        b, _ = np.polydiv(b, np.array([1.0, -root]))
        k += 1
    return b, k


def regularised_weight(q: ZeroPhaseFilter, weight_eps: float, with_eps: bool = True):
    """Minimum-phase causal factor of ``Q`` and its regularised version.

    ``|W| = Q = |q_c|^2`` on the unit circle is all that E11 depends on, so ``q_c`` is first
    replaced by its minimum-phase equivalent ``q_mp`` (leading zero coefficients dropped, zeros
    outside the circle mirrored to ``1 / conj(z0)`` with the gain scaled by ``|z0|``): same
    magnitude, exactly. Zeros *on* the circle (Butterworth: all at ``z = -1``) stay in ``q_mp``;
    ``q_eps`` has them moved radially to ``(1 - weight_eps) z0`` and its gain rescaled so that
    ``q_eps = q_mp`` at the frequency where ``|q_mp|`` peaks (``w = 0`` for a low-pass), which
    makes ``1 / q_eps`` stable.

    Parameters
    ----------
    q : ZeroPhaseFilter
        The robustness filter ``Q = q_c~ q_c``.
    weight_eps : float
        Radial shift in ``(0, 1)``; unused when ``q_c`` has no zeros on the circle.
    with_eps : bool
        False: ``q_eps`` is not formed (``b_eps`` is None), for a caller that needs ``q_mp``
        and the count of unit-circle zeros only (the peak search on 4097 points is skipped).

    Returns
    -------
    b_mp, b_eps, a : ndarray
        Coefficients in powers of ``z^-1`` of ``q_mp = b_mp / a`` and ``q_eps = b_eps / a``
        (``b_eps`` None when ``with_eps`` is False).
    n_moved : int
        Number of zeros of ``q_c`` on the unit circle (moved in ``q_eps``).

    Examples
    --------
    A second-order Butterworth ``q_c`` has its two zeros at ``z = -1``; ``q_eps`` moves them to
    radius ``1 - weight_eps``:

    >>> import numpy as np
    >>> from mimoilc.core.filters import ZeroPhaseFilter
    >>> q = ZeroPhaseFilter.butterworth(2, 0.5, 1, 1.0)
    >>> b_mp, b_eps, a, n_moved = regularised_weight(q, 1e-3)
    >>> n_moved, np.abs(np.roots(b_eps)).round(4).tolist()
    (2, [0.999, 0.999])
    """
    b = np.trim_zeros(np.asarray(q.b, dtype=float), "f")  # z^-k has magnitude 1
    # trailing zero coefficients (powers of z^-1) are no poles: dropped, exactly, so that a
    # Butterworth denominator stored with a trailing zero gives no extra (cancelled) states
    a = np.trim_zeros(np.asarray(q.a, dtype=float), "b").copy()
    b = np.trim_zeros(b, "b")
    gain = b[0]
    core, k_m1 = _deflate(b / gain, -1.0)
    core, k_p1 = _deflate(core, 1.0)
    r = np.roots(core) if core.size > 1 else np.zeros(0, complex)
    on = np.abs(np.abs(r) - 1.0) < 1e-6
    out = np.abs(r) > 1.0 + 1e-6
    gain = gain * float(np.prod(np.abs(r[out])))
    r_in = np.where(out, 1.0 / np.conj(r), r)
    r_mp = np.r_[r_in, -np.ones(k_m1), np.ones(k_p1)]
    b_mp = gain * np.real(np.poly(r_mp)) if r_mp.size else np.array([gain])
    n_moved = int(k_m1 + k_p1 + np.sum(on))
    if not with_eps:
        return b_mp, None, a, n_moved
    if n_moved == 0:
        return b_mp, b_mp.copy(), a, 0
    circ = np.r_[np.where(on, r_in, 0)[on], -np.ones(k_m1), np.ones(k_p1)]
    r_eps = np.r_[r_in[~on], (1.0 - weight_eps) * circ]
    b_eps = np.real(np.poly(r_eps))
    w = np.linspace(0.0, np.pi, 4097)
    ez = np.exp(-1j * w)
    mag = np.abs(np.polyval(b_mp[::-1], ez))
    i = int(np.argmax(mag))
    b_eps = b_eps * (mag[i] / np.abs(np.polyval(b_eps[::-1], ez[i])))
    return b_mp, b_eps, a, n_moved


def _siso_ss(b: np.ndarray, a: np.ndarray, Ts: float) -> StateSpaceModel:
    """Well-conditioned realisation of ``b(z^-1)/a(z^-1)`` as a cascade of second-order sections."""
    n = max(b.size, a.size)
    bb = np.r_[b, np.zeros(n - b.size)]
    aa = np.r_[a, np.zeros(n - a.size)]
    if n == 1:
        return StateSpaceModel.gain(np.array([[bb[0] / aa[0]]]), Ts)
    sos = tf2sos(bb, aa)
    # odd order: a section with two zeros over one pole and one with one zero over two poles
    # share a pole and a zero at z = 0 (a cancelled state); swapping their numerators is exact
    # and leaves a first-order section
    i2 = [k for k, s in enumerate(sos) if s[5] == 0.0 and s[2] != 0.0]
    i1 = [k for k, s in enumerate(sos) if s[2] == 0.0 and s[5] != 0.0]
    if i2 and i1:
        sos = sos.copy()
        sos[[i2[0], i1[0]], :3] = sos[[i1[0], i2[0]], :3]
    out = None
    for sec in sos:
        num, den = sec[:3], sec[3:]
        if num[2] == 0.0 and den[2] == 0.0:  # a first-order section: one state
            num, den = num[:2], den[:2]
        A, B, C, D = tf2ss(num, den)
        m = StateSpaceModel(A, B, C, D, Ts)
        out = m if out is None else m @ out
    return out


def weight_model(b: np.ndarray, a: np.ndarray, n_channels: int, Ts: float) -> StateSpaceModel:
    """``W = (b/a)^2 I_n`` as a state-space model (block diagonal, ``2 deg(a)`` states per channel)."""
    # cascade of q with itself: np.roots of b*b, a*a would have to resolve double roots (and
    # 4-fold ones for Q = q^2), which costs half the digits; q's own roots are computed once
    q1 = _siso_ss(np.asarray(b, dtype=float), np.asarray(a, dtype=float), Ts)
    siso = q1 @ q1
    if n_channels == 1:
        return siso
    # block diagonal, written in place (the matrices StateSpaceModel.append builds, one
    # model instead of n - 1 intermediate ones)
    mats = []
    for X in (siso.A, siso.B, siso.C, siso.D):
        r, c = X.shape
        out = np.zeros((n_channels * r, n_channels * c))
        for k in range(n_channels):
            out[k * r:(k + 1) * r, k * c:(k + 1) * c] = X
        mats.append(out)
    return StateSpaceModel(*mats, Ts)


def markov_delay(sp: StateSpaceModel, max_d: int) -> tuple[int, StateSpaceModel]:
    """Absorb up to ``max_d`` leading zero Markov parameters: ``SP = z^-d SP1``, SP1 proper."""
    A, B, C, D = sp.A, sp.B, sp.C, sp.D
    n = sp.n_states
    # scale: largest of the first n+1 Markov parameters
    mk = [D]
    Ck = C.copy()
    for _ in range(n + 1):
        mk.append(Ck @ B)
        Ck = Ck @ A
    # 2-norms of all of them in one batched SVD (LAPACK's per matrix, as np.linalg.norm's)
    norms = np.linalg.svd(np.stack(mk), compute_uv=False)[:, 0] if D.size else np.zeros(n + 2)
    scale = float(np.max(norms)) or 1.0
    d = 0
    while d < max_d and d < len(mk) - 1 and norms[d] <= 1e-12 * scale:
        d += 1
    if d == 0:
        return 0, sp
    Cd = C @ np.linalg.matrix_power(A, d)
    return d, StateSpaceModel(A, B, Cd, mk[d], sp.Ts)


def require_preview(sp: StateSpaceModel, preview: int) -> None:
    """Refuse a preview shorter than the delay of ``SP`` (E11's optimum would be ``Lbar = 0``).

    Parameters
    ----------
    sp : StateSpaceModel
        Process sensitivity.
    preview : int
        Preview [samples].

    Raises
    ------
    OptionError
        ``preview < d``, ``d`` the number of leading zero Markov parameters; the message names
        ``d`` as the minimum preview.
    """

    delay, _ = markov_delay(sp, sp.n_states + 1)
    if preview < delay:
        raise OptionError(
            f"preview {preview} is shorter than the plant's delay of {delay} samples: no "
            f"learning filter with that preview can do better than L = 0 (E3 norm 1); use a "
            f"preview of at least {delay} samples (--preview {delay})"
        )


def full_row_rank(D: np.ndarray, scale: float) -> bool:
    """``D21`` regular: ``sigma_min > 1e-9 sigma_max(D)`` (SB10DD divides by it) and
    ``> 1e-12 scale`` (not rounding: :func:`markov_delay`'s zero test). Not ``1e-9 scale``: a
    motion loop sampled fast has a first Markov parameter ~1e-10 of its peak gain, and the
    ``rho`` that replaced it forced ``L ~ 0`` wherever ``|SP| < rho`` (tests/hinf/test_hinf_belt.py).
    """
    if D.shape[0] > D.shape[1]:
        return False
    s = np.linalg.svd(D, compute_uv=False)
    return bool(s.size and s[-1] > 1e-9 * s[0] and s[-1] > 1e-12 * scale)


def generalised_plant(sp1: StateSpaceModel, p_eff: int, W: StateSpaceModel, rho: float):
    """State-space data ``(A, B, C, D, m1)`` of the E11 generalised plant in the ``X`` form.

    ``z = W z^-p_eff w - u``, ``y = SP1 w + rho v``; ``u = X y`` with ``X = W Lbar``
    (module docstring). States ``[x_SP1, x_delay, x_W]``; inputs ``[w (q), v (p, if rho > 0),
    u (q)]``; outputs ``[z (q), y (p)]``; ``m1`` is the number of exogenous inputs.
    """
    p, q = sp1.shape
    ns, nw = sp1.n_states, W.n_states
    Ad, Bd, Cd, Dd = _delay_chain(q, p_eff)
    nd = Ad.shape[0]
    nv = p if rho > 0 else 0
    n = ns + nd + nw
    A = np.zeros((n, n))
    A[:ns, :ns] = sp1.A
    A[ns:ns + nd, ns:ns + nd] = Ad
    A[ns + nd:, ns:ns + nd] = W.B @ Cd
    A[ns + nd:, ns + nd:] = W.A
    B = np.zeros((n, q + nv + q))
    B[:ns, :q] = sp1.B
    B[ns:ns + nd, :q] = Bd
    B[ns + nd:, :q] = W.B @ Dd
    C = np.zeros((q + p, n))
    C[:q, ns:ns + nd] = W.D @ Cd
    C[:q, ns + nd:] = W.C
    C[q:, :ns] = sp1.C
    D = np.zeros((q + p, q + nv + q))
    D[:q, :q] = W.D @ Dd
    D[:q, q + nv:] = -np.eye(q)
    D[q:, :q] = sp1.D
    if nv:
        D[q:, q:q + nv] = rho * np.eye(p)
    return A, B, C, D, q + nv


def solve_sb10dd(A, B, C, D, m1: int, ncon: int, nmeas: int, gamma: float,
                 p22_zero: bool | None = None, plant_radius: float | None = None):
    """One SB10DD call; ``(Ak, Bk, Ck, Dk)`` if feasible and Schur stable, else the info code.

    ``p22_zero``, ``plant_radius``: the caller's :func:`p22_vanishes` and spectral radius of
    ``A`` for this plant (computed here if ``None``; a level scan reuses them).
    """
    n = A.shape[0]
    try:
        out = sb10dd(n, m1 + ncon, C.shape[0], ncon, nmeas, gamma,
                     A.copy(), B.copy(), C.copy(), D.copy())
    except SlycotError as exc:
        return int(getattr(exc, "info", -1))
    except (ValueError, np.linalg.LinAlgError):
        return -1
    Ak, Bk, Ck, Dk = out[1], out[2], out[3], out[4]
    if not all(np.all(np.isfinite(x)) for x in (Ak, Bk, Ck, Dk)):
        return -2
    if not closed_loop_stable(A, B, C, D, m1, nmeas, (Ak, Bk, Ck, Dk), p22_zero,
                              plant_radius):
        return -3  # not Schur stable
    return Ak, Bk, Ck, Dk


#: Spectral radius a closed loop must stay below to count as Schur stable.
STABILITY_RADIUS = 1.0 - 1e-10


def spectral_radius(A: np.ndarray) -> float:
    """``max |eig(A)|`` (0 for an empty matrix)."""
    return float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0


def p22_vanishes(A: np.ndarray, B2: np.ndarray, C2: np.ndarray, D22: np.ndarray) -> bool:
    """``P22(z) = C2 (zI - A)^-1 B2 + D22`` is identically zero, exactly (structural zeros).

    True when ``D22 = 0`` and ``C2 A^k B2 = 0`` for ``k < n`` (Cayley-Hamilton), each product
    exactly zero: the E11 plants have it because ``y`` reads only the states of ``SP1``, which
    ``u`` does not drive. A realisation that mixes the states (a minimal one) gives rounding
    instead of zeros, and ``False``.
    """
    if np.any(D22 != 0.0):
        return False
    # structural zeros first: the states u reaches through the pattern of A (each product
    # C2 A^k B2 sums products with a structurally zero factor there, so it is exactly 0)
    reach = np.any(B2 != 0.0, axis=1)
    nzA = A != 0.0
    read = np.any(C2 != 0.0, axis=0)
    for _ in range(A.shape[0]):
        if np.any(reach & read):
            break  # structurally coupled: the products decide
        new = reach | np.any(nzA[:, reach], axis=1)
        if np.array_equal(new, reach):
            return True
        reach = new
    P = B2
    for _ in range(A.shape[0]):
        if np.any(C2 @ P != 0.0):
            return False
        P = A @ P
        if not np.any(P != 0.0):
            break
    return True


def closed_loop_stable(A, B, C, D, m1: int, nmeas: int, K, p22_zero: bool | None = None,
                       plant_radius: float | None = None) -> bool:
    """The closed loop of the generalised plant ``(A, B, C, D)`` and ``K = (Ak, Bk, Ck, Dk)``
    is Schur stable (spectral radius below :data:`STABILITY_RADIUS`).

    When ``P22 = 0`` (:func:`p22_vanishes`), ``det(zI - Acl) = det(zI - A) det(zI - Ak)``:
    the closed-loop poles are those of the plant and of ``K``, two eigenvalue problems of half
    the size of ``Acl``. Only when their radius is within ``1e-6`` of the limit (or ``P22`` is
    not structurally zero) is the closed-loop matrix ``Acl`` formed and its eigenvalues used,
    so the verdict near the circle is that of the full matrix. ``p22_zero`` and
    ``plant_radius`` (:func:`p22_vanishes`, :func:`spectral_radius` of ``A``) are computed if
    ``None``.
    """
    Ak, Bk, Ck, Dk = K
    B2 = B[:, m1:]
    C2 = C[C.shape[0] - nmeas:, :]
    if p22_zero is None:
        p22_zero = p22_vanishes(A, B2, C2, D[D.shape[0] - nmeas:, m1:])
    if p22_zero:
        r = max(spectral_radius(A) if plant_radius is None else plant_radius,
                spectral_radius(Ak))
        if r < STABILITY_RADIUS - 1e-6:
            return True
    Acl = np.block([[A + B2 @ Dk @ C2, B2 @ Ck], [Bk @ C2, Ak]])
    return not (Acl.size and np.max(np.abs(np.linalg.eigvals(Acl))) >= STABILITY_RADIUS)


def _delay_chain(q: int, p_eff: int):
    """``z^-p_eff I_q`` as ``(Ad, Bd, Cd, Dd)`` (a shift register per channel)."""
    d = StateSpaceModel.delay(p_eff, q, 1.0)  # the time base does not enter the matrices
    return np.array(d.A), np.array(d.B), np.array(d.C), np.array(d.D)


def two_block_plant(sp1: StateSpaceModel, p_eff: int, W: StateSpaceModel, V: StateSpaceModel,
                    rho2: float, rho: float = 0.0):
    """Generalised plant of the two-block problem (``K = Lbar`` directly, no substitution)::

        z1 = W (z^-p_eff w - u),   z2 = rho2 V u,   y = SP1 w (+ rho v),   u = Lbar y,

    i.e. ``min || [W (z^-p I - Lbar SP1); rho2 V Lbar SP1] ||_inf`` (``T1 = [W z^-p; 0]``,
    ``T2 = [W; rho2 V]``, ``T3 = SP1``). States ``[x_SP1, x_delay, x_W, x_V]``; inputs
    ``[w (q), v (p, if rho > 0), u (q)]``; outputs ``[z1 (q), z2 (q), y (p)]``.
    Returns ``(A, B, C, D, m1)``.
    """
    p, q = sp1.shape
    ns, nw, nv = sp1.n_states, W.n_states, V.n_states
    Ad, Bd, Cd, Dd = _delay_chain(q, p_eff)
    nd = Ad.shape[0]
    nr = p if rho > 0 else 0
    o = np.cumsum([0, ns, nd, nw, nv])
    iS, iD, iW, iV = (slice(o[i], o[i + 1]) for i in range(4))
    n = int(o[-1])
    iu = slice(q + nr, q + nr + q)
    A = np.zeros((n, n))
    B = np.zeros((n, q + nr + q))
    C = np.zeros((2 * q + p, n))
    D = np.zeros((2 * q + p, q + nr + q))
    A[iS, iS] = sp1.A
    B[iS, :q] = sp1.B
    A[iD, iD] = Ad
    B[iD, :q] = Bd
    A[iW, iD] = W.B @ Cd
    A[iW, iW] = W.A
    B[iW, :q] = W.B @ Dd
    B[iW, iu] = -W.B
    A[iV, iV] = V.A
    B[iV, iu] = V.B
    C[:q, iD] = W.D @ Cd
    C[:q, iW] = W.C
    D[:q, :q] = W.D @ Dd
    D[:q, iu] = -W.D
    C[q:2 * q, iV] = rho2 * V.C
    D[q:2 * q, iu] = rho2 * V.D
    C[2 * q:, iS] = sp1.C
    D[2 * q:, :q] = sp1.D
    if nr:
        D[2 * q:, q:q + nr] = rho * np.eye(p)
    return A, B, C, D, q + nr


def output_scaling(sp: StateSpaceModel, w: np.ndarray) -> np.ndarray:
    """Diagonal ``D_o``: inverse peak row norms of ``SP`` on the grid ``w`` (exact, see docstring)."""
    G = sp.freqresp(w)
    rn = np.sqrt(np.sum(np.abs(G) ** 2, axis=2)).max(axis=0)
    rn = np.where(rn > 0, rn, 1.0)
    return 1.0 / rn


def mirror(c: np.ndarray) -> np.ndarray:
    """Coefficients of ``c(-z^-1)``: the response mirrored about ``w = pi/2``.

    Parameters
    ----------
    c : array_like, shape (n,)
        Coefficients of a polynomial in ``z^-1`` (ascending powers).

    Returns
    -------
    ndarray, shape (n,)
        ``c_k (-1)^k``: the response at ``w`` of the result is that of ``c`` at ``pi - w``.

    Examples
    --------
    >>> mirror([1.0, 0.5, 0.25])
    array([ 1.  , -0.5 ,  0.25])
    """
    c = np.asarray(c, dtype=float)
    return c * (-1.0) ** np.arange(c.size)


def schur_realisation(A: np.ndarray, B: np.ndarray, C: np.ndarray):
    """``(T, U^T B, C U)`` with ``A = U T U^T`` its real Schur form: the same transfer matrix in
    orthogonal coordinates, where SB10DD rounds differently (a level missed or refused in the
    given coordinates is tried once more there; near the optimum, or with weight poles near
    ``z = 1``, the rounding decides).

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[0.5, 1.0], [-0.2, 0.3]])
    >>> T, Bu, Cu = schur_realisation(A, np.eye(2), np.eye(2))
    >>> bool(np.allclose(Cu @ np.linalg.solve(2 * np.eye(2) - T, Bu),
    ...                  np.linalg.inv(2 * np.eye(2) - A)))
    True
    """
    T, U = scipy.linalg.schur(A, output="real")
    return T, U.T @ B, C @ U


def plant_variants(sp1, p_eff, W, V, rho):
    """Exact realisations of the two-block plant with a unit gain block (rows scaled later).

    ``"plain"``: as built by :func:`two_block_plant`; ``"balanced"``: diagonal similarity
    ``T^-1 A T`` from LAPACK's balancing of ``A``; ``"minimal"``: SLICOT TB01PD; ``"schur"``:
    :func:`schur_realisation` (orthogonal, not exact to the last bit). All four have
    the same transfer matrix; SB10DD's Riccati solvers are not invariant to the realisation, so
    a level it fails on one may succeed on another.
    """
    A, B, C, D, m1 = two_block_plant(sp1, p_eff, W, V, 1.0, rho)
    out = {"plain": (A, B, C, D)}

    def balanced():
        _, (s, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
        return A * (1.0 / s)[:, None] * s[None, :], B / s[:, None], C * s[None, :], D

    def minimal():
        m = StateSpaceModel(A, B, C, D, 1.0).minimal()
        return m.A, m.B, m.C, m.D

    def schur():
        return (*schur_realisation(A, B, C), D)

    return out, {"balanced": balanced, "minimal": minimal, "schur": schur}, m1


def poly_fr(c: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``c(e^-jw)`` for coefficients ``c`` in ascending powers of ``z^-1``, shape ``(n_freq,)``."""
    return np.polyval(np.asarray(c)[::-1], np.exp(-1j * w))


def measurement_rho(sp1, p_out, q_in, rho, ref_scale):
    """The measurement regularisation ``rho`` (0 if ``D21`` has full row rank)."""
    if full_row_rank(sp1.D, ref_scale):
        return 0.0
    if rho is None:
        rho = 1e-4 * ref_scale
    rho = float(rho)
    if not np.isfinite(rho) or rho < 0:
        raise NonFiniteError("rho must be finite and >= 0")
    if rho == 0:
        if p_out > q_in:
            raise NotSquareError("a tall SP (p > q) makes E11 singular; pass rho > 0")
        raise DesignError(
            "SP1(inf) is rank deficient after absorbing delays (preview shorter than the "
            "delay of SP); pass rho > 0 or a longer preview"
        )
    return rho
