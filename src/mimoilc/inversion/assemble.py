"""Assembly and realisation of the Smith-form learning filters (E10 ZPETC and ZMETC).

The result fields shared by MIMO ZPETC and ZMETC (:class:`SmithDesign`, :func:`smith_fields`),
the zero-phase factors of the nested invariant factors (:func:`nested_splits`,
:func:`zero_phase_factor`, :func:`zero_sets`), the exact numerator ``eps_r G^-1``
(:func:`eps_r_inverse`, :func:`rev`, :func:`scaled`); the realisation of
``L = P(z) / (z^K s(z))`` as ``z^preview Lbar`` lives in :mod:`mimoilc.inversion.realise`
(:func:`realise_filter`, :func:`realise`, :func:`finish`, re-exported here). Split from
:mod:`mimoilc.inversion.factorise` (steps 1-3), which re-exports these names.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mimoilc.core.filters import PreviewFilter
from mimoilc.core.integrators import zero_report
from mimoilc.core.linalg import sigma_max
from mimoilc.core.result import DesignResult
from mimoilc.core.scaling import scaled_model
from mimoilc.core.systems import StateSpaceModel
from mimoilc.inversion.mfd import RightMFD
from mimoilc.inversion.polymatrix import ExactPolyMatrix
from mimoilc.inversion.realise import finish, realise, realise_filter
from mimoilc.inversion.smith import SmithForm

__all__ = ["SmithDesign", "smith_fields", "nested_splits", "zero_phase_factor", "zero_sets", "realise", "finish", "rev",
           "eps_r_inverse", "scaled", "realise_filter"]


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
    realisation : str
        How ``Lbar`` was realised (:func:`mimoilc.inversion.realise.realise_filter`): the
        route (balanced in extended precision, or the shift register as fallback), its state
        count and its error against the exact rational ``Lbar`` on the check grid.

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
    realisation: str = ""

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


def smith_fields(fx, filt: PreviewFilter, preview: int, stable: bool,
                 realisation: str = "") -> dict:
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
    realisation : str
        The route note of :func:`realise_filter`.

    Returns
    -------
    dict
        ``filter, preview, stable, unstable_zeros, zeros_from_smith, zeros_ab08nd,
        invariant_factors, splits, smith_residual, smith_exact, mfd, smith, model,
        realisation``.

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
                smith=sf, model=scaled_model(fx.g, fx.exponent, fx.mantissa),
                realisation=realisation)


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
    from flint import fmpq_poly  # python-flint: a slow import, on the exact route only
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
    from flint import fmpq_poly  # python-flint: a slow import, on the exact route only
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
