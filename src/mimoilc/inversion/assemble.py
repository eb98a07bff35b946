"""Assembly and realisation of the Smith-form learning filters (E10 ZPETC and ZMETC).

The result fields shared by MIMO ZPETC and ZMETC (:class:`SmithDesign`, :func:`smith_fields`),
the zero-phase factors of the nested invariant factors (:func:`nested_splits`,
:func:`zero_phase_factor`, :func:`zero_sets`), the exact numerator ``eps_r G^-1``
(:func:`eps_r_inverse`, :func:`rev`, :func:`scaled`) and the realisation of
``L = P(z) / (z^K s(z))`` as ``z^preview Lbar`` (:func:`realise`, :func:`finish`). Split from
:mod:`mimoilc.inversion.factorise` (steps 1-3), which re-exports these names.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from flint import fmpq_poly

from mimoilc.core.filters import PreviewFilter
from mimoilc.core.integrators import zero_report
from mimoilc.core.linalg import sigma_max
from mimoilc.core.result import DesignResult
from mimoilc.core.scaling import scaled_model
from mimoilc.core.systems import StateSpaceModel
from mimoilc.errors import DesignError
from mimoilc.inversion.mfd import RightMFD
from mimoilc.inversion.polymatrix import ExactPolyMatrix, poly_to_float
from mimoilc.inversion.smith import SmithForm, poly_roots

__all__ = ["SmithDesign", "smith_fields", "nested_splits", "zero_phase_factor", "zero_sets", "realise", "finish", "rev",
           "eps_r_inverse", "scaled"]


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


def smith_fields(fx, filt: PreviewFilter, preview: int, stable: bool) -> dict:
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


def eps_r_inverse(fx) -> ExactPolyMatrix:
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
