"""The finite-trial map ``Q_N (I - L_N SP_N)`` of E2 as an ``O(N)`` operator, with a certified
upper bound on its norm.

The lifted matrices of :mod:`mimoilc.analysis.lifted` are never formed: ``G = Lbar SP``'s
Markov parameters are computed once, ``G_N`` is applied as an FFT convolution (exact for ``N``
samples), the preview as a shift, ``Q_N = T^T T`` by ``q_c`` forward and on the reversed signal:
microseconds per sample, ``O(N)`` memory (:func:`predicted_cost`). The norm's *estimate* comes
from Lanczos (``svds``: a lower bound, with a witness vector), the spectral radius's from Arnoldi
(``eigs``). Neither certifies anything by itself, so the structure gives an upper bound:

* every factor of the map is the compression ``P X P`` to ``[0, N)`` of a Laurent (two-sided
  Toeplitz) operator, and the map differs from the compression of the product,
  ``P X P`` with symbol ``X(e^{jw}) = Q (I - L SP)``, by an edge correction ``D`` of *exact*
  finite rank (forward-backward: at most ``p q + n_G + n_q``, the preview's first samples, the
  state of ``G = Lbar SP`` at the end of the trial, and the state of ``q_c``), whose factors
  cost ``O(N)`` and whose norm is computed exactly from two thin QR factorisations;
* ``||P X P|| <= ||X||_inf``, the peak over the unit circle, computed by SLICOT AB13DD
  (Bruinsma-Steinbuch, relative accuracy ``tol``; not a grid) on the causal system
  ``q_c^2 (z^-p I - Lbar SP)`` that has the same singular values on the unit circle.

Hence ``||Q_N (I - L_N SP_N)||_2 <= ||X||_inf (1 + 2 tol) + ||D||_2`` (up to rounding), and the
spectral radius is below the norm. Both pass orders of ``Q`` have the same symbol; their edge
corrections differ (:mod:`mimoilc.analysis.edges`: rank ``<= n_G + n_q`` for backward-forward).
"""

from __future__ import annotations

import contextlib
import sys
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg

from mimoilc.analysis._toeplitz import BlockToeplitz, _qc_realisation
from mimoilc.analysis.edges import edge_factors
from mimoilc.core.filters import PreviewFilter
from mimoilc.core.systems import StateSpaceModel, as_model
from mimoilc.core.threads import one_blas_thread
from mimoilc.errors import ShapeError

if TYPE_CHECKING:  # annotations only: scipy.sparse.linalg is imported where it is used
    import scipy.sparse.linalg as sla

__all__ = ["TrialMap", "operator_verdict", "predicted_cost"]


class TrialMap:
    """The lifted trial map ``M = Q_N (I - L_N SP_N)`` (E2) applied in ``O(N)``.

    Signals are stacked time-major (``x.reshape(N, q)``), as in :mod:`mimoilc.analysis.lifted`.

    Parameters
    ----------
    sp : model, p x q
        Process sensitivity.
    L : PreviewFilter, q x p
    Q : ZeroPhaseFilter or DiagonalZeroPhaseFilter or None
    n_samples : int
        Trial length ``N`` (``> preview``).
    g_markov : ndarray, shape (N, q, q), optional
        Markov parameters of ``G = Lbar SP`` (:meth:`g_markov`), when already computed.

    Examples
    --------
    >>> from mimoilc import StateSpaceModel, PreviewFilter
    >>> sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3)
    >>> M = TrialMap(sp, PreviewFilter(StateSpaceModel.gain(1.0, 1e-3), 1), None, 100)
    >>> M.operator().shape
    (100, 100)
    """

    SECTIONS_FROM = 20000  #: ``N`` above which ``q_c`` runs as sections (FFTs cost more there)

    def __init__(self, sp, L: PreviewFilter, Q, n_samples: int, *,
                 g_markov: np.ndarray | None = None) -> None:
        self.sp = as_model(sp)
        self.L = L
        self.Q = Q
        self.N = int(n_samples)
        self.q = self.sp.n_inputs
        if L.lbar.shape != (self.q, self.sp.n_outputs):
            raise ShapeError(f"learning filter must be {self.q} x {self.sp.n_outputs}")
        if self.N <= L.preview:
            raise ShapeError("the trial must be longer than the preview")
        if g_markov is None:
            g_markov = self.g_markov(self.sp, L, self.N)
        g_markov = np.asarray(g_markov, dtype=float)
        if g_markov.shape != (self.N, self.q, self.q):
            raise ShapeError(f"g_markov must be shaped ({self.N}, {self.q}, {self.q})")
        self._hG = g_markov
        self._G = BlockToeplitz(g_markov)
        self._qT = None  # q_c's Toeplitz product, built at the first use

    @staticmethod
    def g_markov(sp, L: PreviewFilter, n_samples: int) -> np.ndarray:
        """Markov parameters ``(N, q, q)`` of ``G = Lbar SP`` (``q`` simulations of the product,
        factored for an integrating ``L``: :meth:`PreviewFilter.causal_product`; reusable for
        every ``Q``)."""
        return L.causal_product(sp).markov(int(n_samples))  # factored if L integrates

    def with_q(self, Q) -> TrialMap:
        """The same loop with another ``Q`` (the Markov parameters of ``G`` are reused)."""
        return TrialMap(self.sp, self.L, Q, self.N, g_markov=self._hG)

    # ------------------------------------------------------------ application
    def _causal(self, v):
        """``T v``: ``q_c`` from zero state (FFT product up to ``SECTIONS_FROM``, then sections)."""
        if self.N > self.SECTIONS_FROM:
            if not hasattr(self.Q, "channels"):
                return self.Q.causal_filter(v)
            return np.stack([c.causal_filter(v[:, i]) for i, c in enumerate(self.Q.channels)], 1)
        if self._qT is None:
            qc = StateSpaceModel(*_qc_realisation(self.Q, self.q), self.sp.Ts)
            self._qT = BlockToeplitz(qc.markov(self.N))
        return self._qT(v)

    def _qn(self, v):
        """``Q_N v``: ``T^T T v`` (forward-backward) or ``T T^T v`` (backward-forward); ``T^T``
        is ``T`` on the time-reversed signal."""
        if self.Q is None:
            return v
        if self.Q.passes == "backward-forward":
            return self._causal(self._causal(v[::-1])[::-1])
        return self._causal(self._causal(v)[::-1])[::-1]

    def _a(self, x):
        """``(I - L_N SP_N) x = x - S_p G_N x`` (``S_p``: the preview's shift, zero padded)."""
        g = self._G(x)
        out = x.copy()
        p = self.L.preview
        out[: self.N - p] -= g[p:]
        return out

    def _a_adjoint(self, z):
        """``(I - L_N SP_N)^T z = z - G_N^T S_p^T z``."""
        p = self.L.preview
        s = np.zeros_like(z)
        s[p:] = z[: self.N - p]
        return z - self._G.transpose_apply(s)

    @staticmethod
    def _batch(fn, x, q):
        x = np.asarray(x, dtype=float)
        if x.ndim == 2:
            return fn(x.reshape(x.shape[0], q, 1))[:, :, 0]
        return fn(x)

    def apply(self, x: np.ndarray) -> np.ndarray:
        """``M x`` for ``x`` shaped ``(N, q)`` (or ``(N, q, m)``: ``m`` columns at once).

        FFT products with the lower-triangular Toeplitz matrices of ``G = Lbar SP`` and ``q_c``
        (exact finite-``N`` convolutions, ``O(N log N)``), the preview as a shift.
        """
        return self._batch(lambda v: self._qn(self._a(v)), x, self.q)

    def apply_adjoint(self, y: np.ndarray) -> np.ndarray:
        """``M^T y`` = ``(I - SP_N^T L_N^T) Q_N y`` (``Q_N`` is symmetric): the transposed
        Toeplitz products on time-reversed signals, the preview shift reversed."""
        return self._batch(lambda v: self._a_adjoint(self._qn(v)), y, self.q)

    def operator(self) -> sla.LinearOperator:
        """``scipy.sparse.linalg.LinearOperator`` of shape ``(N q, N q)`` with the adjoint."""
        import scipy.sparse.linalg as sla  # a slow import (~50 ms): only the operator route

        N, q = self.N, self.q
        return sla.LinearOperator(
            (N * q, N * q),
            matvec=lambda v: self.apply(np.reshape(v, (N, q)).real).ravel(),
            rmatvec=lambda v: self.apply_adjoint(np.reshape(v, (N, q)).real).ravel(),
            dtype=float)

    # ------------------------------------------------------------ estimates
    def norm_estimate(self, tol: float = 1e-10) -> tuple[float, np.ndarray]:
        """Lanczos estimate of ``||M||_2`` and its right singular vector.

        The returned value is ``||M v|| / ||v||`` recomputed for the returned ``v``: a certified
        *lower* bound (up to rounding), usually the norm to ``tol``.
        """
        import scipy.sparse.linalg as sla  # a slow import (~50 ms): only the operator route

        op = self.operator()
        n = op.shape[0]
        if n <= 2:
            v = np.eye(n)[:, 0]
        else:
            v0 = np.random.default_rng(0).standard_normal(n)
            _, _, vt = sla.svds(op, k=1, tol=tol, v0=v0, maxiter=20 * n,
                                return_singular_vectors="vh", solver="arpack")
            v = vt[0]
        return float(np.linalg.norm(op.matvec(v)) / np.linalg.norm(v)), v

    def spectral_radius_estimate(self, tol: float = 1e-10, max_restarts: int = 10,
                                 k: int = 1) -> float | None:
        """Arnoldi estimate of the spectral radius (``None`` if ARPACK does not converge within
        ``max_restarts`` restarts of ``max(40, 12 k + 8)`` vectors).

        ``k`` eigenvalues of largest modulus are sought at once (``k = 6`` helps with clustered
        top eigenvalues, at several times the cost).
        Not a certificate: for non-normal maps the computed eigenvalue can be far from exact.
        """
        import scipy.sparse.linalg as sla  # a slow import (~50 ms): only the operator route

        op = self.operator()
        n = op.shape[0]
        k = int(max(1, min(k, n - 3)))
        try:
            v0 = np.random.default_rng(1).standard_normal(n)
            lam = sla.eigs(op, k=k, which="LM", tol=tol, v0=v0, maxiter=max_restarts,
                           ncv=min(n - 1, max(40, 12 * k + 8)), return_eigenvectors=False)
        except sla.ArpackNoConvergence as exc:
            lam = exc.eigenvalues
            if lam is None or np.size(lam) == 0:
                return None
        return float(np.max(np.abs(lam)))

    def lanczos_bound(self, failure_probability: float = 1e-10, max_steps: int = 300,
                      target: float = 1.0) -> tuple[float, float, int]:
        """Lanczos on ``M^T M`` from a random start: ``(lower, upper, steps)`` on ``||M||_2``.

        ``lower`` is ``||M y|| / ||y||`` for the top Ritz vector ``y`` (certified, up to
        rounding). ``upper`` is a *probabilistic* bound (Kuczynski and Wozniakowski, 1992): with a
        start uniformly distributed on the sphere, ``k`` steps give a top Ritz value
        ``theta_k < (1 - eps) lambda_max`` with probability at most
        ``1.648 sqrt(n) exp(-sqrt(eps) (2 k - 1))``; ``eps`` is chosen so that this is
        ``failure_probability``. Full reorthogonalisation; stops early once ``upper < target``
        or once ``target`` is out of reach (with ``target = inf``: once the Ritz value has
        converged, when only the estimate is wanted). Memory ``O(N max_steps)``.
        """
        op = self.operator()
        n = op.shape[0]
        k_max = int(max(2, min(max_steps, n, 4e8 // (8 * n))))
        rng = np.random.default_rng(2)
        V = np.empty((k_max + 1, n))
        v = rng.standard_normal(n)
        V[0] = v / np.linalg.norm(v)
        alpha, beta = [], []
        c = np.log(1.648 * np.sqrt(n) / failure_probability)

        def eps(k):
            return min(1.0, (c / (2 * k - 1)) ** 2)

        theta, lower, upper, k = 0.0, 0.0, np.inf, 0
        theta_prev = -1.0
        for k in range(1, k_max + 1):
            w = op.rmatvec(op.matvec(V[k - 1]))
            a = float(V[k - 1] @ w)
            w -= a * V[k - 1]
            if k > 1:
                w -= beta[-1] * V[k - 2]
            for _ in range(2):  # full reorthogonalisation
                w -= V[:k].T @ (V[:k] @ w)
            b = float(np.linalg.norm(w))
            alpha.append(a)
            if k % 10 == 0 or k == k_max or b < 1e-13 * abs(a):
                lam, S = scipy.linalg.eigh_tridiagonal(np.array(alpha), np.array(beta))
                theta = max(float(lam[-1]), 0.0)
                y = S[:, -1] @ V[:k]
                lower = float(np.linalg.norm(op.matvec(y)) / np.linalg.norm(y))
                upper = np.sqrt(theta / (1.0 - eps(k))) if eps(k) < 1 else np.inf
                if b < 1e-13 * abs(a):  # invariant subspace: nothing more to learn
                    break
                if np.isfinite(target):
                    if upper < target or lower >= target or theta >= (1 - eps(k_max)) * target**2:
                        break
                elif abs(theta - theta_prev) <= 1e-12 * theta:
                    break
                theta_prev = theta
            beta.append(b)
            V[k] = w / b
        return lower, float(upper), k

    # ------------------------------------------------------------ certified bound
    def _g(self):
        """``G = Lbar SP`` (q x q), ``(A, B, C, D)``."""
        return _as_tuple(self.L.causal_product(self.sp))

    def symbol_model(self, radius: float = 1.0) -> StateSpaceModel:
        """Causal system with the singular values of ``Q (I - L SP)`` on the circle
        ``|z| = radius``, evaluated on the unit circle.

        For ``radius = 1``: ``q_c^2 (z^-p I - Lbar SP)`` (``Q = |q_c|^2``, ``z^p`` unitary
        there). Otherwise ``q_c(R z) q_c(z / R) (z^-p I - R^p G(R z))`` (``R = radius``,
        ``G = Lbar SP``): on ``|z| = 1``, ``q_c(1 / (R z))`` is the conjugate of ``q_c(z / R)``
        (real coefficients, diagonal ``Q``) and ``I - (R z)^p G(R z)`` is ``(R z)^p`` times
        ``(R z)^-p I - G(R z)``. Meaningful only inside the annulus where ``Q (I - L SP)`` is
        analytic (:meth:`symbol_annulus`).
        """
        Ts = self.sp.Ts
        R = float(radius)
        g = self.L.causal_product(self.sp)
        if R != 1.0:
            g = StateSpaceModel(g.A / R, g.B, g.C * (R ** (self.L.preview - 1)),
                                g.D * R ** self.L.preview, Ts)
        inner = StateSpaceModel.delay(self.L.preview, self.q, Ts).parallel(g, -1.0)
        if self.Q is None:
            return inner
        Aq, Bq, Cq, Dq = _qc_realisation(self.Q, self.q)
        if R == 1.0:
            qc = StateSpaceModel(Aq, Bq, Cq, Dq, Ts)
            return qc @ (qc @ inner)
        return (StateSpaceModel(Aq / R, Bq, Cq / R, Dq, Ts)
                @ (StateSpaceModel(Aq * R, Bq, Cq * R, Dq, Ts) @ inner))

    def symbol_annulus(self) -> tuple[float, float]:
        """``(r_in, r_out)``: the symbol ``Q (I - L SP)`` is analytic for ``r_in < |z| <
        r_out`` (the largest pole modulus of ``Lbar SP`` and ``q_c``, and its reciprocal for
        the anti-causal pass of ``Q``)."""
        g = self.L.causal_product(self.sp)
        Aq = _qc_realisation(self.Q, self.q)[0]
        r_q = float(np.max(np.abs(np.linalg.eigvals(Aq)))) if Aq.size else 0.0
        r_g = float(np.max(np.abs(np.linalg.eigvals(g.A)))) if g.n_states else 0.0
        return max(r_q, r_g), (1.0 / r_q if r_q > 0 else np.inf)

    def symbol_norm(self, tol: float = 1e-10, radius: float = 1.0) -> tuple[float, float]:
        """``(peak, frequency)`` of ``||X(z)||_2`` over ``|z| = radius`` by SLICOT AB13DD
        (relative accuracy ``tol``; :meth:`symbol_model`).

        The true peak lies in ``[value, value (1 + 2 tol)]``.
        """
        import slycot

        m = self.symbol_model(radius)
        n, (p, q) = m.n_states, m.shape
        g, f = slycot.ab13dd("D", "I", "S", "D", n, q, p, m.A, np.eye(n), m.B, m.C, m.D, tol)
        return float(g), float(f)

    def edge_factors(self) -> tuple[np.ndarray, np.ndarray]:
        """Factors ``(R, F)`` with ``M - P X P = -R F`` of exact rank ``<= p q + n_G + n_q``
        (forward-backward) or ``<= n_G + n_q`` (backward-forward):
        :func:`mimoilc.analysis.edges.edge_factors`.

        ``R`` is ``(N q, r)``, ``F`` is ``(r, N q)`` (returned transposed, ``(N q, r)``).
        """
        return edge_factors(self)

    def edge_norm(self) -> float:
        """``||M - P X P||_2`` (exact up to rounding; thin QR of both factors)."""
        R, Ft = self.edge_factors()
        if R.shape[1] == 0:
            return 0.0
        _, K1 = np.linalg.qr(R)
        _, K2 = np.linalg.qr(Ft)
        return float(np.linalg.norm(K1 @ K2.T, 2))

    def norm_bound(self, tol: float = 1e-10) -> float | None:
        """Certified upper bound ``||X||_inf (1 + 2 tol) + ||M - P X P||_2`` on ``||M||_2``
        (both pass orders of ``Q``: the same symbol, different edges)."""
        g, _ = self.symbol_norm(tol)
        return g * (1.0 + 2.0 * tol) + self.edge_norm()


def _as_tuple(m: StateSpaceModel):
    return m.A, m.B, m.C, m.D


def operator_verdict(sp, L: PreviewFilter, Q, n_samples: int,
                     failure_probability: float = 1e-10) -> dict:
    """Norm and spectral radius facts of the finite-trial map without forming it.

    First the deterministic bound of :meth:`TrialMap.norm_bound` (either pass order); if it
    does not show ``||M|| < 1``, the probabilistic Lanczos bound of
    :meth:`TrialMap.lanczos_bound`. The estimates are always computed.

    Parameters
    ----------
    sp : StateSpaceModel
        ``SP`` (p x q), stable.
    L : PreviewFilter
        The learning filter (q x p).
    Q : ZeroPhaseFilter or None
        The robustness filter; ``None`` means ``Q = I``.
    n_samples : int
        Trial length ``N`` [samples].
    failure_probability : float
        Probability that the probabilistic bound is wrong, in ``(0, 1)``.

    Returns
    -------
    dict
        ``norm`` (Lanczos estimate, a certified lower bound), ``norm_bound`` (an upper bound or
        ``None``), ``bound`` (``"deterministic"``, ``"probabilistic"`` or ``"none"``),
        ``failure_probability`` (of the probabilistic bound, else 0), ``spectral_radius``
        (Arnoldi estimate or ``None``).

    Examples
    --------
    The facts :func:`mimoilc.lifted_convergence` reports for long trials, here for
    ``N = 200``:

    >>> import mimoilc as mi
    >>> sp = mi.StateSpaceModel([[0.5]], [[1.0]], [[0.5]], [[0.0]], 1e-3)
    >>> L = mi.design(sp, "mimo-zpetc").filter
    >>> Q = mi.ZeroPhaseFilter.butterworth(2, 0.3, 1, 1e-3)
    >>> v = operator_verdict(sp, L, Q, 200)
    >>> v["bound"], v["norm_bound"] < 1
    ('deterministic', True)
    """
    with one_blas_thread():  # thin products: one thread is faster
        with _stages(sp, L, Q, n_samples) as stage:
            tm = TrialMap(sp, L, Q, n_samples)
            stage("symbol peak and edge correction")
            return _operator_verdict(tm, failure_probability, stage)


def predicted_cost(sp, L: PreviewFilter, Q, n_samples: int) -> dict:
    """Predicted work of :func:`operator_verdict`, before doing it.

    One application of the map is ``O(N log N)`` (an FFT convolution with ``q^2`` kernels and
    the ``q_c`` recursions: below a microsecond per sample on an idle core); the symbol peak
    costs ``O(n^3)`` in the state count ``n`` of ``q_c^2 (z^-p I - Lbar SP)``, independent
    of ``N``.

    Parameters
    ----------
    sp : model, p x q
    L : PreviewFilter, q x p
    Q : ZeroPhaseFilter or DiagonalZeroPhaseFilter or None
    n_samples : int
        Trial length ``N``.

    Returns
    -------
    dict
        ``applications`` (at most, Lanczos plus Arnoldi), ``edge_rank`` ``r`` and ``memory``
        [bytes] of the largest arrays (the edge factors, two ``N q x r`` matrices, and the
        Lanczos basis of at most 300 vectors of ``N q``).

    Examples
    --------
    >>> from mimoilc import StateSpaceModel, PreviewFilter
    >>> sp = StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3)
    >>> predicted_cost(sp, PreviewFilter(StateSpaceModel.gain(1.0, 1e-3), 1), None,
    ...                100_000)["edge_rank"]
    2
    """
    sp = as_model(sp)
    q, N = sp.n_inputs, int(n_samples)
    nq = 0 if Q is None else _qc_realisation(Q, q)[0].shape[0]
    r = L.preview * q + sp.n_states + L.lbar.n_states + nq
    lanczos = min(300, int(4e8 // (8 * N * q)))
    return dict(applications=2 * lanczos + 40 * 11 + 2 * nq, edge_rank=r,
                memory=8.0 * N * q * (2 * r + lanczos))


#: Trial length from which :func:`operator_verdict` shows its stages on a terminal (stderr).
PROGRESS_FROM = 20000


@contextlib.contextmanager
def _stages(sp, L, Q, n_samples):
    """A tqdm bar over the verdict's stages on a terminal for long trials."""
    if int(n_samples) < PROGRESS_FROM or not sys.stderr.isatty():
        yield lambda name: None
        return
    from tqdm import tqdm  # a slow import (~40 ms): only when a bar is drawn

    c = predicted_cost(sp, L, Q, n_samples)
    bar = tqdm(total=4, file=sys.stderr, leave=False, unit="stage",
               desc=f"finite-trial verdict N = {n_samples} (<= {c['applications']} "
                    f"applications, {c['memory'] / 2**20:.0f} MiB): Markov parameters")
    try:
        yield lambda name: (bar.update(), bar.set_description_str(
            bar.desc.rsplit(": ", 1)[0] + f": {name}"))
    finally:
        bar.close()


def _operator_verdict(tm: TrialMap, failure_probability: float, stage=lambda name: None) -> dict:
    det = tm.norm_bound()
    stage("Lanczos")
    if det is not None and det < 1.0:
        lower, _, _ = tm.lanczos_bound(target=np.inf)
        bound, kind, fp = det, "deterministic", 0.0
    else:
        lower, upper, _ = tm.lanczos_bound(failure_probability, target=1.0)
        if det is not None and det <= upper:
            bound, kind, fp = det, "deterministic", 0.0
        elif np.isfinite(upper):
            bound, kind, fp = upper, "probabilistic", float(failure_probability)
        else:
            bound, kind, fp = None, "none", 0.0
    stage("Arnoldi")
    rho = tm.spectral_radius_estimate(1e-8)
    stage("done")
    return dict(norm=lower, norm_bound=None if bound is None else float(bound), bound=kind,
                failure_probability=fp, spectral_radius=rho)
