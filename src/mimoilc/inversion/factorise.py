"""The Smith-form pipeline shared by the MIMO inversion filters (E10 ZPETC and ZMETC).

Steps 1-3 of :mod:`mimoilc.inversion.mimo_zpetc`: checks and minimal realisation, the irreducible
right MFD ``G = N_R D_R^-1``, the exact Smith form ``U N_R V = diag(eps_i)`` and the nested split
``eps_i = z^{d_i} eps_is eps_iu`` of the invariant factors (:func:`factorise`, result
:class:`Factored`), and the exact assembly and realisation of ``L = P(z) / (z^K s(z))`` as
``z^preview Lbar`` (:func:`realise`, :func:`finish`). The names are public within the package:
:mod:`mimoilc.inversion.mimo_zpetc` and :mod:`mimoilc.inversion.zmetc` both build on them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mimoilc import _validate
from mimoilc.core.convert import imported_control
from mimoilc.core.integrators import IntegratorFactor, split_integrators
from mimoilc.core.scaling import normalise
from mimoilc.core.systems import StateSpaceModel, as_model
from mimoilc.errors import DesignError, ImproperSystemError, NotSquareError, OptionError
from mimoilc.inversion.assemble import (  # noqa: F401  (re-exported, as before the split)
    SmithDesign,
    eps_r_inverse,
    finish,
    nested_splits,
    realise,
    rev,
    scaled,
    smith_fields,
    zero_phase_factor,
    zero_sets,
)
from mimoilc.inversion.mfd import RightMFD, right_mfd
from mimoilc.inversion.polymatrix import (
    PolyMatrix,
    fmpq_from_float,
    poly_from_float,
    poly_to_float,
)
from mimoilc.inversion.smith import SmithForm, poly_roots, smith_form

__all__ = [
    "InvariantFactorSplit", "Factored", "SmithDesign", "smith_fields", "factorise",
    "nested_splits", "zero_phase_factor", "realise", "finish", "rev", "eps_r_inverse", "scaled",
    "zero_sets",
]


@dataclass(frozen=True)
class InvariantFactorSplit:
    """Factorisation of one invariant factor ``eps_i = z^{d_i} eps_is eps_iu`` (step 3).

    Attributes
    ----------
    delay : int
        ``d_i``, the multiplicity of the root at ``z = 0``.
    stable_zeros, unstable_zeros : ndarray of complex
        Roots of ``eps_is`` (``0 < |z| < 1``) and ``eps_iu`` (``|z| >= 1``).
    infinite_zeros : ndarray of complex
        Roots with ``|z| > r_infinity``: rounding-level leading coefficients, i.e. zeros at
        infinity. They are left out of ``L_Si`` (their factor ``1 - z/r`` is ``1`` to within
        ``1/|r|`` on the unit circle) and reported here.
    beta : float
        ``eps_iu(e^{j w_n})^2`` with ``w_n = normalised_at_w``.
    normalised_at_w : float
        ``0`` unless ``eps_iu(1) = 0``, in which case ``pi`` (or ``pi/2``) [rad/sample].

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.inversion.factorise import InvariantFactorSplit
    >>> e = np.zeros(0, complex)
    >>> InvariantFactorSplit(0, e, np.array([2.0 + 0j]), e, 1.0, 0.0).delay
    0
    """

    delay: int
    stable_zeros: np.ndarray
    unstable_zeros: np.ndarray
    infinite_zeros: np.ndarray
    beta: float
    normalised_at_w: float


def _to_model(model: Any) -> StateSpaceModel:
    control = imported_control()  # a TransferFunction exists only if control is imported
    if control is not None and isinstance(model, control.TransferFunction):
        for i in range(model.noutputs):
            for j in range(model.ninputs):
                num = np.trim_zeros(np.atleast_1d(model.num[i][j]), "f")
                den = np.trim_zeros(np.atleast_1d(model.den[i][j]), "f")
                if num.size > den.size:
                    raise ImproperSystemError(
                        f"element ({i}, {j}) of the transfer matrix is improper "
                        f"(numerator degree {num.size - 1} > denominator degree {den.size - 1})"
                    )
    return as_model(model)


def _check_normal_rank(g: StateSpaceModel, rtol: float = 1e-10) -> None:
    """Raise :class:`DesignError` if ``G`` is (numerically) singular at generic points."""
    rng = np.random.default_rng(12345)
    r = g.spectral_radius()
    z = (r + 1.5) * np.exp(1j * rng.uniform(0.1, 3.0, 5))
    s = np.linalg.svd(g.evaluate(z), compute_uv=False)
    if np.all(s[:, -1] <= rtol * np.maximum(s[:, 0], np.finfo(float).tiny)):
        raise DesignError(
            f"G has normal rank < {g.n_outputs} (sigma_min / sigma_max <= {rtol:g} at generic "
            "points): it has no inverse for E10 to approximate"
        )


def _clean(N: PolyMatrix, tol: float) -> PolyMatrix:
    """Zero coefficients below ``tol`` times their column's largest coefficient."""
    c = np.array(N.coeffs, copy=True)
    colmax = np.abs(c).max(axis=(0, 1))
    c[np.abs(c) <= tol * colmax[None, None, :]] = 0.0
    return PolyMatrix(c)


def _valuation(f) -> int:
    cs = f.coeffs()
    k = 0
    while k < len(cs) and cs[k] == 0:
        k += 1
    return k


def _monic_from_roots(roots: np.ndarray):
    """Exact ``fmpq_poly`` of the real polynomial ``prod (z - r)`` (float coefficients)."""
    if roots.size == 0:
        return poly_from_float([1.0])
    c = np.real(np.poly(roots))[::-1]
    return poly_from_float(c)


def _eval_exact(f, x: float):

    return f(fmpq_from_float(x))


def _split_quotient(qi, roots: np.ndarray, infinite: np.ndarray, unstable_tol: float):
    """Split ``q_i = z^d s u w`` into delay, stable (with the constant ``w(0)``), unstable and
    spurious (zeros at infinity, ``infinite`` marks them among ``roots``)."""
    d = _valuation(qi)
    rest = qi.right_shift(d) if d else qi
    mag = np.abs(roots)
    spurious = roots[infinite]
    unstable = roots[(mag >= 1.0 - unstable_tol) & ~infinite]
    stable = roots[(mag < 1.0 - unstable_tol) & ~infinite]
    u = _monic_from_roots(unstable)
    if unstable.size == 0 and spurious.size == 0:
        s = rest  # exact: nothing to split off
    else:
        # from the roots (not by division: the remainder of dividing by a rounded factor with
        # roots near infinity would pollute the quotient); w(0) = prod(-r) keeps the gain
        s = _monic_from_roots(stable) * rest.leading_coefficient()
        if spurious.size:
            s = s * fmpq_from_float(float(np.real(np.prod(-spurious))))
    return d, s, u, stable, unstable, spurious


def _best_mfd(g: StateSpaceModel, method: str, tol: float) -> RightMFD:
    """The right MFD by ``method``; ``"auto"``: TB03AD (fast, the more accurate on lightly damped
    plants such as the printer's SP^), the block-Toeplitz route if TB03AD fails or misses ``tol``,
    and the better of the two by :meth:`RightMFD.check`."""
    if method not in ("auto", "toeplitz", "tb03ad"):
        raise OptionError(f"unknown MFD method {method!r}; use 'auto', 'toeplitz' or 'tb03ad'")
    routes = ("tb03ad", "toeplitz") if method == "auto" else (method,)
    best, best_err, errors = None, np.inf, []
    for r in routes:
        try:
            m = right_mfd(g, method=r)
        except DesignError as exc:
            errors.append(f"{r}: {exc}")
            continue
        err = m.check(g)
        errors.append(f"{r}: relative error {err:.2e}")
        if err < best_err:
            best, best_err = m, err
        if best_err <= tol:
            break
    if best is None or best_err > tol:
        raise DesignError(f"the right MFD does not reproduce G to {tol:g} ({'; '.join(errors)})")
    return best


# ------------------------------------------------------------------------------- steps 1-3
@dataclass(frozen=True, eq=False)
class Factored:
    """Steps 1-3 shared by the Smith-form learning filters (MIMO ZPETC, ZMETC).

    ``g`` is the design model after the unit-free normalisation ``model = mantissa 2^exponent
    D g`` (:mod:`mimoilc.core.scaling`) with the zeros at ``z = 1`` of integrating loops taken
    out into ``factor`` (:mod:`mimoilc.core.integrators`).

    Attributes
    ----------
    g : StateSpaceModel
        The normalised, minimal design model ``G~``.
    mfd : RightMFD
        Its irreducible right MFD ``G~ = N_R D_R^-1``.
    sf : SmithForm
        The exact Smith form ``U N_R V = diag(eps_i)``.
    eps : list of fmpq_poly
        The invariant factors ``eps_i``.
    eps_s, eps_u : list of fmpq_poly
        Nested stable and unstable parts, ``eps_i = z^{d_cum[i]} eps_s[i] eps_u[i]``
        (``eps_u`` monic from the rounded unstable roots).
    d_cum : list of int
        Nested delays ``d_i``.
    betas : list of fmpq
        ``eps_u[i](e^{j w_n})^2``.
    splits : list of tuple
        Per quotient ``(d, stable, unstable, infinite)`` root sets.
    split_objs : tuple of InvariantFactorSplit
        The same as objects.
    unstable : ndarray of complex
        All unstable roots found.
    factor : IntegratorFactor or None
        The running sums of integrating loops.
    exponent : int
        Binary exponent of the common scale.
    mantissa : float
        Mantissa of the common scale.

    Examples
    --------
    >>> from mimoilc import StateSpaceModel
    >>> from mimoilc.inversion.factorise import factorise
    >>> G = StateSpaceModel.from_zpk([1.5], [0.5, 0.3], 1.0, 1e-3)
    >>> fx = factorise(G, what="example", mfd_method="auto", mfd_tol=1e-6, unstable_tol=1e-9,
    ...                r_infinity=1e8, coef_tol=1e-13, dps=50)
    >>> fx.unstable.real.round(12).tolist(), fx.d_cum
    ([1.5], [0])
    """

    g: StateSpaceModel
    mfd: RightMFD
    sf: SmithForm
    eps: list
    eps_s: list
    eps_u: list
    d_cum: list
    betas: list
    splits: list
    split_objs: tuple
    unstable: np.ndarray
    factor: IntegratorFactor | None = None
    exponent: int = 0
    mantissa: float = 1.0


def _refuse_unaligned_zero_at_one(g: StateSpaceModel, what: str) -> None:
    """A zero at ``z = 1`` that is not integral action of one loop (no row of ``SP`` vanishes
    there) cannot be inverted by running sums per channel, and compensating it leaves
    ``I - L SP`` singular-valued 1 at ``w = 0`` (E3 fails for every ``Q`` with ``Q(1) = 1``)."""
    if g.n_states == 0 or g.n_outputs != g.n_inputs:
        return
    s = np.linalg.svd(g.evaluate(1.0)[0], compute_uv=False)
    if s[0] > 0 and s[-1] <= 1e-9 * s[0]:
        raise DesignError(
            f"{what}: SP has a transmission zero at z = 1 (on the unit circle) that is not the "
            "integral action of one loop (no output channel of SP vanishes at z = 1); it can "
            "be neither inverted by a running sum per channel nor compensated without losing "
            "all learning at w = 0. Choose the channels so that each integrator acts in one "
            "loop, or design with H-infinity"
        )


def factorise(
    model: Any,
    *,
    what: str,
    mfd_method: str,
    mfd_tol: float,
    unstable_tol: float,
    r_infinity: float,
    coef_tol: float,
    dps: int,
) -> Factored:
    """Steps 1-3 of the Smith-form filters (E10): checks, MFD, Smith form, nested splits.

    Checks and minimal realisation, the right MFD, the exact Smith form and the nested
    stable/unstable split of the invariant factors (:mod:`mimoilc.inversion.mimo_zpetc`).

    Parameters
    ----------
    model : StateSpaceModel or anything :func:`mimoilc.core.systems.as_model` accepts
        Stable, square design model ``G = SP^`` (``p x p``, discrete time).
    what : str
        The design's name, for messages.
    mfd_method : {"auto", "toeplitz", "tb03ad"}
        Route of the right MFD.
    mfd_tol : float
        Largest accepted relative MFD error.
    unstable_tol : float
        Zeros with ``|z| >= 1 - unstable_tol`` count as unstable.
    r_infinity : float
        Roots beyond this modulus are zeros at infinity.
    coef_tol : float
        Relative size below which coefficients of ``N_R`` are set to zero.
    dps : int
        Decimal digits of the root isolation.

    Returns
    -------
    Factored

    Raises
    ------
    NotSquareError
        ``p != q``.
    UnstableSystemError
        Unstable ``G``.
    DesignError
        Normal-rank-deficient ``G``, an unaligned zero at ``z = 1``, or a failed MFD.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc import StateSpaceModel
    >>> from mimoilc.inversion.factorise import factorise
    >>> G = StateSpaceModel.from_zpk([1.5], [0.5, 0.3], 1.0, 1e-3)
    >>> fx = factorise(G, what="example", mfd_method="auto", mfd_tol=1e-6, unstable_tol=1e-9,
    ...                r_infinity=1e8, coef_tol=1e-13, dps=50)
    >>> [round(float(c), 12) for c in fx.eps[0].coeffs()]
    [-1.5, 1.0]
    """
    from flint import fmpq_poly  # python-flint: a slow import, on the exact route only
    g = _to_model(model)
    p, q = g.shape
    if p != q:
        raise NotSquareError(
            f"{what} needs a square system (as many outputs as inputs); got {p} x {q}. "
            "Square it up (select or combine channels) or use the H-infinity design (E11)"
        )
    _validate.require_stable(g)
    nrm = normalise(g)  # unit-free: k SP gives the same numbers below
    g, factor = split_integrators(nrm.normalised)  # SP = D G~: zeros at z = 1 inverted exactly
    _refuse_unaligned_zero_at_one(g, what)
    g = g.minimal()
    _check_normal_rank(g)

    # 1. right MFD
    mfd = _best_mfd(g, mfd_method, mfd_tol)
    N = _clean(mfd.N, coef_tol)

    # 2. exact Smith form
    sf = smith_form(N)
    if sf.rank < p:
        raise DesignError(f"N_R has normal rank {sf.rank} < {p}: G is not invertible")
    eps = sf.invariant_factors

    # 3. split the quotients q_i = eps_i / eps_{i-1}: nested stable/unstable parts
    one = fmpq_poly([1])
    splits, s_parts, u_parts, d_parts = [], [], [], []
    quotients, qroots = [], []
    prev = one
    for i in range(p):
        qi = eps[i] // prev
        prev = eps[i]
        quotients.append(qi)
        dq = _valuation(qi)
        qroots.append(np.array(poly_roots(qi.right_shift(dq) if dq else qi, dps), dtype=complex))
    # zeros at infinity: |z| > r_infinity, and beyond the number of finite zeros AB08ND finds
    # (a rounding-level leading coefficient splits a k-fold zero at infinity into k roots of
    # modulus ~ (1/eps)^(1/k); their product factor is 1 to rounding on the unit circle)
    n_finite = g.zeros().size
    flat = np.concatenate(qroots) if qroots else np.zeros(0, complex)
    flat_dq = sum(_valuation(qi) for qi in quotients)
    inf_flat = np.abs(flat) > r_infinity
    excess = flat.size + flat_dq - n_finite - int(inf_flat.sum())
    if excess > 0:
        order = np.argsort(-np.abs(flat))
        cand = [k for k in order if not inf_flat[k]][:excess]
        inf_flat[cand] = True
    offs = np.cumsum([0] + [r.size for r in qroots])
    for i in range(p):
        qi = quotients[i]
        d, s, u, zs, zu, zinf = _split_quotient(qi, qroots[i], inf_flat[offs[i]:offs[i + 1]],
                                                unstable_tol)
        splits.append((d, zs, zu, zinf))
        s_parts.append(s)
        u_parts.append(u)
        d_parts.append(d)
    eps_s, eps_u, d_cum = [], [], []
    acc_s, acc_u, acc_d = one, one, 0
    for i in range(p):
        acc_s, acc_u, acc_d = acc_s * s_parts[i], acc_u * u_parts[i], acc_d + d_parts[i]
        eps_s.append(acc_s)
        eps_u.append(acc_u)
        d_cum.append(acc_d)
    betas, w_norm = [], []
    for i in range(p):
        b1 = _eval_exact(eps_u[i], 1.0)
        size = float(np.sum(np.abs(poly_to_float(eps_u[i]))))
        if abs(float(b1)) > 1e-8 * size:
            betas.append(b1 * b1)
            w_norm.append(0.0)
        else:
            bm = _eval_exact(eps_u[i], -1.0)
            if abs(float(bm)) > 1e-8 * size:
                betas.append(bm * bm)
                w_norm.append(float(np.pi))
            else:  # |eps_u(j)|^2 = Re^2 + Im^2
                c = poly_to_float(eps_u[i])
                val = np.polyval(c[::-1], 1j)
                betas.append(fmpq_from_float(float(abs(val) ** 2)))
                w_norm.append(float(np.pi / 2))
    split_objs = tuple(
        InvariantFactorSplit(splits[i][0], splits[i][1], splits[i][2], splits[i][3],
                             float(betas[i]) if not splits[i][2].size == 0 or i == 0 else float(betas[i]),
                             w_norm[i])
        for i in range(p)
    )
    unstable = np.concatenate([s[2] for s in splits]) if p else np.zeros(0, complex)

    return Factored(g=g, mfd=mfd, sf=sf, eps=eps, eps_s=eps_s, eps_u=eps_u, d_cum=d_cum,
                     betas=betas, splits=splits, split_objs=split_objs, unstable=unstable,
                     factor=factor, exponent=nrm.exponent, mantissa=nrm.mantissa)


