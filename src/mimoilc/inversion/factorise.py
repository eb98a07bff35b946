"""The Smith-form pipeline shared by the MIMO inversion filters (E10 ZPETC and ZMETC).

Steps 1-3 of :mod:`mimoilc.inversion.mimo_zpetc`: checks and minimal realisation, the irreducible
right MFD ``G = N_R D_R^-1``, the exact Smith form ``U N_R V = diag(eps_i)`` and the nested split
``eps_i = z^{d_i} eps_is eps_iu`` of the invariant factors (:func:`factorise`, result
:class:`Factored`), and the exact assembly and realisation of ``L = P(z) / (z^K s(z))`` as
``z^preview Lbar`` (:func:`realise`, :func:`finish`). The names are public within the package:
:mod:`mimoilc.inversion.mimo_zpetc` and :mod:`mimoilc.inversion.zmetc` both build on them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
from flint import fmpq_poly

from mimoilc import _validate
from mimoilc.core.filters import PreviewFilter
from mimoilc.core.integrators import IntegratorFactor, split_integrators, zero_report
from mimoilc.core.linalg import sigma_max
from mimoilc.core.result import DesignResult
from mimoilc.core.scaling import normalise, scaled_model
from mimoilc.core.systems import StateSpaceModel, as_model
from mimoilc.errors import DesignError, ImproperSystemError, NotSquareError, OptionError
from mimoilc.inversion.mfd import RightMFD, right_mfd
from mimoilc.inversion.polymatrix import (
    ExactPolyMatrix,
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


@dataclass(frozen=True, eq=False, repr=False)
class SmithDesign(DesignResult):
    """The fields and checks shared by the Smith-form learning filters (MIMO ZPETC, ZMETC).

    Attributes
    ----------
    filter : PreviewFilter
        ``L = z^preview Lbar``, shape ``(p, p)``.
    preview : int
        Preview [samples].
    stable : bool
        ``Lbar`` has all poles strictly inside the unit circle (checked), apart from the running
        sums of integrating loops (``filter.integrators``).
    unstable_zeros : ndarray of complex
        Unstable transmission zeros (roots of the ``eps_iu``, cumulated over ``i``).
    zeros_from_smith, zeros_ab08nd : ndarray of complex
        Finite zeros from the invariant factors / from SLICOT AB08ND, for comparison.
    invariant_factors : list of ndarray
        ``eps_i`` as float coefficients (ascending powers of ``z``).
    splits : tuple of InvariantFactorSplit
        Per-quotient factorisation ``eps_i = z^{d_i} eps_is eps_iu``.
    smith_residual : float
        ``max|U N V - S| / (max|U| max|N| max|V|)`` with the factors rounded to floats.
    smith_exact : bool
        ``U N_R V == S`` exactly.
    mfd : RightMFD
        The right MFD used.
    smith : SmithForm
        The exact Smith form used.
    model : StateSpaceModel
        The (minimal) design model ``G``; ``G~ = D^-1 G`` for an integrating loop.

    Examples
    --------
    >>> from mimoilc.inversion.factorise import SmithDesign
    >>> from mimoilc.inversion.mimo_zpetc import MimoZpetcDesign
    >>> from mimoilc.inversion.zmetc import MimoZmetcDesign
    >>> issubclass(MimoZpetcDesign, SmithDesign), issubclass(MimoZmetcDesign, SmithDesign)
    (True, True)
    """

    filter: PreviewFilter
    preview: int
    stable: bool
    unstable_zeros: np.ndarray
    zeros_from_smith: np.ndarray
    zeros_ab08nd: np.ndarray
    invariant_factors: list
    splits: tuple
    smith_residual: float
    smith_exact: bool
    mfd: RightMFD
    smith: SmithForm = field(repr=False)
    model: StateSpaceModel = field(repr=False)

    #: How the compensated (unstable) zeros are handled, for :meth:`zero_report`.
    compensation = ""

    def lg(self, w: Any) -> np.ndarray:
        """``L(e^{jw}) G(e^{jw})``, shape ``(n_freq, p, p)``; for an integrating loop the
        factored product ``L~ G~`` (``model`` is ``G~``), exact also at ``w = 0``."""
        w = np.atleast_1d(np.asarray(w, dtype=float))
        return self.filter.tilde.freqresp(w) @ self.model.freqresp(w)

    def lg_error(self, w: Any) -> np.ndarray:
        """``sigma_max(I - L G)`` on the grid ``w`` [rad/sample], shape ``(n_freq,)``."""
        X = self.lg(w)
        return sigma_max(np.eye(X.shape[1]) - X)

    def zero_report(self) -> dict:
        """Which zeros were inverted and which compensated, and how (JSON-ready)."""
        return zero_report(self.filter.integrators, self.unstable_zeros, self.compensation)


def smith_fields(fx: Factored, filt: PreviewFilter, preview: int, stable: bool) -> dict:
    """The :class:`SmithDesign` fields of a design built on ``fx`` (keyword arguments).

    Parameters
    ----------
    fx : Factored
        Steps 1-3 (:func:`factorise`).
    filt : PreviewFilter
        The finished, rescaled learning filter.
    preview : int
        Its preview [samples].
    stable : bool
        Whether ``Lbar`` was checked stable.

    Returns
    -------
    dict
        ``filter, preview, stable, unstable_zeros, zeros_from_smith, zeros_ab08nd,
        invariant_factors, splits, smith_residual, smith_exact, mfd, smith, model``.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc import StateSpaceModel
    >>> from mimoilc.inversion.factorise import factorise
    >>> G = StateSpaceModel.from_zpk([1.5], [0.5, 0.3], 1.0, 1e-3)
    >>> fx = factorise(G, what="example", mfd_method="auto", mfd_tol=1e-6, unstable_tol=1e-9,
    ...                r_infinity=1e8, coef_tol=1e-13, dps=50)
    >>> fields = smith_fields(fx, None, 0, True)
    >>> fields["smith_exact"], fields["unstable_zeros"]
    (True, array([1.5+0.j]))
    """
    zu_all, zeros_smith = zero_sets(fx.splits)
    sf = fx.sf
    return dict(filter=filt, preview=preview, stable=stable, unstable_zeros=zu_all,
                zeros_from_smith=zeros_smith, zeros_ab08nd=fx.g.zeros(),
                invariant_factors=sf.invariant_factors_float(), splits=fx.split_objs,
                smith_residual=sf.float_residual(), smith_exact=sf.is_exact(), mfd=fx.mfd,
                smith=sf, model=scaled_model(fx.g, fx.exponent, fx.mantissa))


# ------------------------------------------------------------------------------- helpers
def nested_splits(splits):
    """Cumulative (``eps_i``-level) unstable zero sets from the per-quotient splits.

    Parameters
    ----------
    splits : sequence of InvariantFactorSplit
        The per-quotient splits ``q_i = eps_i / eps_{i-1}`` (:attr:`Factored.split_objs`).

    Returns
    -------
    list of (ndarray, InvariantFactorSplit)
        Per ``i``: the unstable zeros of ``eps_i`` (those of ``q_1 .. q_i``) and split ``i``.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.inversion.factorise import InvariantFactorSplit, nested_splits
    >>> e = np.zeros(0, complex)
    >>> s1 = InvariantFactorSplit(0, e, np.array([2.0 + 0j]), e, 1.0, 0.0)
    >>> s2 = InvariantFactorSplit(0, e, np.array([-3.0 + 0j]), e, 16.0, 0.0)
    >>> [zu.real.tolist() for zu, _ in nested_splits([s1, s2])]
    [[2.0], [2.0, -3.0]]
    """
    out = []
    zu = np.zeros(0, dtype=complex)
    for s in splits:
        zu = np.r_[zu, s.unstable_zeros]
        out.append((zu, s))
    return out


def zero_phase_factor(item, z):
    """The zero-phase factor ``phi_i(z) = |prod (z - u)|^2 / beta_i`` of one nested split.

    Parameters
    ----------
    item : (ndarray, InvariantFactorSplit)
        One entry of :func:`nested_splits`: the unstable zeros ``u`` of ``eps_i`` and the split
        holding ``beta_i``.
    z : ndarray of complex, shape (n_z,)
        Points on the unit circle.

    Returns
    -------
    ndarray of float, shape (n_z,)
        ``phi_i(z)``; ones when ``eps_i`` has no unstable zero.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.inversion.factorise import InvariantFactorSplit, zero_phase_factor
    >>> e = np.zeros(0, complex)
    >>> s = InvariantFactorSplit(0, e, np.array([2.0 + 0j]), e, 1.0, 0.0)
    >>> zero_phase_factor((s.unstable_zeros, s), np.array([1.0, -1.0]))
    array([1., 9.])
    """
    zu, s = item
    if zu.size == 0:
        return np.ones(z.size)
    return np.abs(np.prod(z[:, None] - zu[None, :], axis=1)) ** 2 / s.beta


def _to_model(model: Any) -> StateSpaceModel:
    if isinstance(model, control.TransferFunction):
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


# ------------------------------------------------------------------------------- realisation
def _sections(roots: np.ndarray, Ts: float) -> StateSpaceModel:
    """``prod_r z / (z - r)`` as a cascade of real first/second-order sections."""
    out = StateSpaceModel.gain(1.0, Ts)
    used = np.zeros(roots.size, dtype=bool)
    order = np.argsort(-np.abs(roots.imag))
    for i in order:
        if used[i]:
            continue
        r = roots[i]
        used[i] = True
        if abs(r.imag) > 1e-12 * max(1.0, abs(r)):
            # conjugate partner
            cand = [k for k in range(roots.size) if not used[k]]
            k = min(cand, key=lambda t: abs(roots[t] - np.conj(r)))
            used[k] = True
            a1, a2 = -2.0 * r.real, abs(r) ** 2
            sec = StateSpaceModel([[-a1, -a2], [1.0, 0.0]], [[1.0], [0.0]], [[-a1, -a2]], [[1.0]], Ts)
        else:
            x = float(r.real)
            sec = StateSpaceModel([[x]], [[1.0]], [[x]], [[1.0]], Ts)
        out = sec @ out
    return out


def _fir(P: np.ndarray, Ts: float) -> StateSpaceModel:
    """``sum_k P_k z^(k - N)`` (``P`` shaped ``(N + 1, q, p)``) as a shift register on the inputs."""
    N = P.shape[0] - 1
    q, p = P.shape[1:]
    if N == 0:
        return StateSpaceModel.gain(P[0], Ts)
    A = np.kron(np.eye(N, k=-1), np.eye(p))
    B = np.zeros((N * p, p))
    B[:p] = np.eye(p)
    C = np.hstack([P[N - j] for j in range(1, N + 1)])
    return StateSpaceModel(A, B, C, P[N], Ts)


def realise(P_exact: ExactPolyMatrix, s_poly, K: int, Ts: float, dps: int):
    """``L = P / (z^K s)`` as ``z^preview Lbar``, not reduced.

    ``Lbar`` is an FIR shift register in series with first/second-order sections of the roots
    of ``s``.

    Parameters
    ----------
    P_exact : ExactPolyMatrix
        Numerator ``P(z)``, shape ``(q, p)``, exact rational coefficients.
    s_poly : fmpq_poly
        The stable part ``s`` of the denominator (``s(0) != 0``).
    K : int
        Power of ``z`` in the denominator.
    Ts : float
        Sample time [s].
    dps : int
        Decimal digits of the root isolation of ``s``.

    Returns
    -------
    Lbar : StateSpaceModel
        The causal part (not reduced; see :func:`finish`).
    preview : int
        ``max(0, deg P - K - deg s)`` [samples].

    Examples
    --------
    >>> from flint import fmpq_poly
    >>> from mimoilc.inversion.factorise import realise
    >>> from mimoilc.inversion.polymatrix import ExactPolyMatrix
    >>> P = ExactPolyMatrix.from_rows([[fmpq_poly([0, 0, 1])]])  # z^2
    >>> lbar, preview = realise(P, fmpq_poly([-1, 2]), 0, 1.0, 30)  # z^2 / (2 z - 1)
    >>> preview, round(float(lbar.freqresp([0.0])[0, 0, 0].real), 12)
    (1, 1.0)
    """
    Pf = P_exact.to_float().coeffs  # (deg P + 1, q, p)
    deg_s = s_poly.degree()
    lc = poly_to_float(s_poly)[-1]
    deg_A = K + deg_s
    deg_P = Pf.shape[0] - 1
    preview = max(0, deg_P - deg_A)
    Ntot = preview + deg_A
    Pp = np.zeros((Ntot + 1,) + Pf.shape[1:])
    Pp[: deg_P + 1] = Pf / lc
    fir = _fir(Pp, Ts)
    roots = np.array(poly_roots(s_poly, dps), dtype=complex)
    sec = _sections(roots, Ts)
    q = Pf.shape[1]
    iir = sec
    for _ in range(q - 1):
        iir = iir.append(sec)
    full = iir @ fir
    return full, preview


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
    >>> import numpy as np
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


def rev(f):
    """``rev(f)(z) = z^m f(1/z)`` (``m = deg f``; roots ``1/r``) of an ``fmpq_poly``.

    Parameters
    ----------
    f : fmpq_poly
        With ``f(0) != 0``.

    Returns
    -------
    fmpq_poly

    Examples
    --------
    >>> from flint import fmpq_poly
    >>> from mimoilc.inversion.factorise import rev
    >>> rev(fmpq_poly([-2, 1]))  # z - 2 -> 1 - 2 z
    (-2)*x + 1
    """
    return fmpq_poly(list(reversed(f.coeffs())))


def eps_r_inverse(fx: Factored) -> ExactPolyMatrix:
    """``D_R M = eps_r G^-1`` exactly, with ``M = V diag(eps_r / eps_i) U = eps_r N_R^-1``.

    ``eps_i`` divides ``eps_r``, so the large coefficients of ``U, V`` cancel exactly.

    Parameters
    ----------
    fx : Factored
        Steps 1-3 (:func:`factorise`).

    Returns
    -------
    ExactPolyMatrix
        ``eps_r G~^-1``, shape ``(p, p)``.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc import StateSpaceModel
    >>> from mimoilc.inversion.factorise import factorise
    >>> G = StateSpaceModel.from_zpk([1.5], [0.5, 0.3], 1.0, 1e-3)
    >>> fx = factorise(G, what="example", mfd_method="auto", mfd_tol=1e-6, unstable_tol=1e-9,
    ...                r_infinity=1e8, coef_tol=1e-13, dps=50)
    >>> from mimoilc.inversion.factorise import eps_r_inverse
    >>> eps_r_inverse(fx).shape
    (1, 1)
    """
    eps, p = fx.eps, len(fx.eps)
    Mdiag = ExactPolyMatrix.from_rows(
        [[(eps[-1] // eps[i]) if i == j else fmpq_poly([]) for j in range(p)] for i in range(p)])
    return fx.mfd.D.to_exact() @ (fx.sf.V @ Mdiag @ fx.sf.U)


def scaled(P: ExactPolyMatrix, f) -> ExactPolyMatrix:
    """``P f`` for an exact polynomial matrix ``P`` and scalar ``fmpq_poly`` ``f``.

    Parameters
    ----------
    P : ExactPolyMatrix
        Shape ``(rows, cols)``.
    f : fmpq_poly
        The scalar factor.

    Returns
    -------
    ExactPolyMatrix

    Examples
    --------
    >>> from flint import fmpq_poly
    >>> from mimoilc.inversion.factorise import scaled
    >>> from mimoilc.inversion.polymatrix import ExactPolyMatrix
    >>> scaled(ExactPolyMatrix.from_rows([[fmpq_poly([1, 1])]]), fmpq_poly([0, 2]))[0, 0]
    2*x^2 + 2*x
    """
    rows, cols = P.shape
    return ExactPolyMatrix.from_rows([[P[i, j] * f for j in range(cols)] for i in range(rows)])


def finish(full: StateSpaceModel, preview: int, minimal: bool) -> PreviewFilter:
    """``z^preview Lbar``, checked stable, with ``Lbar`` optionally reduced.

    A reduction is kept only if it agrees with ``full`` to ``1e-10`` relative on a 257-point
    grid.

    Parameters
    ----------
    full : StateSpaceModel
        ``Lbar`` from :func:`realise`.
    preview : int
        Preview [samples].
    minimal : bool
        Try TB01PD reductions.

    Returns
    -------
    PreviewFilter

    Raises
    ------
    DesignError
        ``Lbar`` has a pole on or outside the unit circle.

    Examples
    --------
    >>> from mimoilc import StateSpaceModel
    >>> from mimoilc.inversion.factorise import finish
    >>> lbar = StateSpaceModel.from_zpk([], [0.5], 1.0, 1.0)
    >>> finish(lbar, 2, True).preview
    2
    """
    lbar = full
    wchk = np.linspace(0.0, np.pi, 257)
    if minimal:
        ref = scale = None  # the reference response only once a reduction needs checking
        for tol in (1e-10, 1e-12, None):
            red = full.minimal(tol=tol)
            if red.n_states >= lbar.n_states:
                continue
            if ref is None:
                ref = full.freqresp(wchk)
                scale = max(np.max(np.abs(ref)), 1e-300)
            if np.max(np.abs(red.freqresp(wchk) - ref)) / scale < 1e-10:
                lbar = red
                break
    filt = PreviewFilter(lbar, preview)
    stable = filt.is_stable()
    if not stable:
        raise DesignError(
            f"the causal part of L has a pole of modulus {lbar.spectral_radius():.6g} >= 1 "
            "(it should only have the stable zeros of G, for ZMETC the mirrored unstable ones, "
            "and 0 as poles)"
        )

    return filt


def zero_sets(splits) -> tuple:
    """The unstable and all finite zeros of the invariant factors, each sorted.

    Cumulated over the nested quotients.

    Parameters
    ----------
    splits : sequence of tuple
        Per quotient ``(d, stable, unstable, infinite)`` (:attr:`Factored.splits`).

    Returns
    -------
    unstable : ndarray of complex
    zeros : ndarray of complex
        Including ``d`` zeros at the origin per quotient.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.inversion.factorise import zero_sets
    >>> e = np.zeros(0, complex)
    >>> u, z = zero_sets([(1, np.array([0.5 + 0j]), np.array([2.0 + 0j]), e)])
    >>> u.real.tolist(), z.real.tolist()
    ([2.0], [0.0, 0.5, 2.0])
    """
    p = len(splits)
    zeros_smith = np.concatenate(
        [np.concatenate([np.r_[np.zeros(splits[j][0]), splits[j][1], splits[j][2]]
                         for j in range(i + 1)]) for i in range(p)]
    ).astype(complex)
    unstable = np.concatenate(
        [np.concatenate([splits[j][2] for j in range(i + 1)]) for i in range(p)]).astype(complex)
    return np.sort_complex(unstable), np.sort_complex(zeros_smith)
