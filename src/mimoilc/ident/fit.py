"""A parametric model from an FRF: discrete-time vector fitting with a common pole set.

``SP(z) ~ D + sum_k R_k / (z - a_k)`` with the same stable poles ``a_k`` for every entry (the
MIMO form of vector fitting, Gustavsen and Semlyen 1999, in the z-domain). Each iteration solves
one linear least-squares problem for ``sigma(z) = 1 + sum_k c_k / (z - a_k)`` and
``sigma SP ~ D + sum_k R_k / (z - a_k)`` (Sanathanan-Koerner-type linearisation, the entries
coupled only through ``c``, eliminated entry by entry with QR); the new poles are the zeros of
``sigma``, ``eig(A - b c^T)``. Poles that leave the unit disk are reflected, ``a -> 1 / conj(a)``
(same magnitude response up to an all-pass, and stable), so the result is always stable.
Complex poles come in conjugate pairs and the basis is real, so the model is real.

Weighting: each line is weighted by ``1 / ||SP^(w)||_F`` (relative error), or, when the FRF has
``data_std``, by ``1 / ||std(w)||_F`` (statistically weighted least squares). The fit error is
reported per line as ``||SP_fit - SP^||_F / ||SP^||_F`` next to ``||std||_F / ||SP^||_F``, the
relative noise floor of the measurement: a fit below the floor cannot be improved by the data.
With ``order=None`` the order grows (by 2) until the error reaches ``tol`` or the noise floor.

A model is fitted inside the measured band only; outside it, it is whatever the poles make of
it (check the E3 of a design on the FRF, not only on the fit).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mimoilc import _validate
from mimoilc._files import atomic_path
from mimoilc.core.frf import FRF, as_frf, is_frd
from mimoilc.core.systems import StateSpaceModel
from mimoilc.errors import DesignError, OptionError

__all__ = ["FrfFit", "fit_frf", "vector_fit"]


def _split(poles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Real poles and one of each conjugate pair (positive imaginary part)."""
    real = poles[np.abs(poles.imag) <= 1e-10].real
    cplx = poles[poles.imag > 1e-10]
    return real, cplx


def _basis(real: np.ndarray, cplx: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Real-coefficient basis ``(F, n)``: ``1/(z-a)`` per real pole, two functions per pair."""
    cols = [1.0 / (z[:, None] - real[None, :])]
    if cplx.size:
        u = 1.0 / (z[:, None] - cplx[None, :])
        v = 1.0 / (z[:, None] - np.conj(cplx)[None, :])
        cols += [u + v, 1j * u - 1j * v]
    out = np.concatenate(cols, axis=1)
    nr, nc = real.size, cplx.size
    # order the pair functions next to each other
    idx = list(range(nr))
    for k in range(nc):
        idx += [nr + k, nr + nc + k]
    return out[:, idx]


def _realisation(real: np.ndarray, cplx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(A, b)`` with ``(zI - A)^-1 b`` equal to the basis of :func:`_basis`."""
    n = real.size + 2 * cplx.size
    A = np.zeros((n, n))
    b = np.zeros(n)
    i = 0
    for a in real:
        A[i, i] = a
        b[i] = 1.0
        i += 1
    for a in cplx:
        al, be = a.real, a.imag
        A[i:i + 2, i:i + 2] = [[al, be], [-be, al]]
        b[i] = 2.0
        i += 2
    return A, b


def _stabilise(p: np.ndarray, r_max: float) -> np.ndarray:
    p = np.where(np.abs(p) > 1.0, 1.0 / np.conj(p), p)
    mag = np.abs(p)
    return np.where(mag > r_max, p * (r_max / np.maximum(mag, 1e-300)), p)


def _initial_poles(order: int, w: np.ndarray) -> np.ndarray:
    n_pair = order // 2
    ang = np.linspace(max(w[0], 1e-3), w[-1], n_pair + 2)[1:-1] if n_pair else np.zeros(0)
    pairs = 0.95 * np.exp(1j * ang)
    out = np.concatenate([pairs, np.conj(pairs)])
    if order % 2:
        out = np.concatenate([out, [0.5]])
    return out


def _residues(Phi, H, wt):
    """Least squares for ``[R | D]`` of every entry with fixed basis, weighted per line."""
    F, p, q = H.shape
    M = np.concatenate([Phi, np.ones((F, 1))], axis=1) * wt[:, None]
    Mr = np.concatenate([M.real, M.imag])
    rhs = (H * wt[:, None, None]).reshape(F, p * q)
    rr = np.concatenate([rhs.real, rhs.imag])
    X, *_ = np.linalg.lstsq(Mr, rr, rcond=None)
    return X                                    # (n + 1, p q)


def vector_fit(frf: FRF, order: int, *, n_iter: int = 20, r_max: float = 0.9999,
               weight=None) -> tuple[StateSpaceModel, np.ndarray]:
    """Fit a stable model of ``order`` common poles to ``frf`` (see the module notes).

    Parameters
    ----------
    frf : FRF, p x q
    order : int
        Number of poles (states per input channel).
    n_iter : int
        Pole relocation iterations.
    r_max : float
        Largest pole modulus allowed.
    weight : ndarray, shape (n_freq,), optional
        Line weights; default as in the module notes.

    Returns
    -------
    (StateSpaceModel, poles)
        The model (``order * q`` states) and the common poles.

    Examples
    --------
    Exact data of a second-order model give back its poles ``0.5 +- 0.2j``:

    >>> import numpy as np
    >>> from mimoilc import FRF, StateSpaceModel
    >>> g = StateSpaceModel([[0.5, 0.2], [-0.2, 0.5]], [[1.0], [0.0]], [[1.0, 0.0]], [[0.0]],
    ...                     1e-3)
    >>> model, poles = vector_fit(FRF.from_model(g, np.linspace(0.01, 3.0, 100)), 2)
    >>> model.n_states, np.sort_complex(poles).round(9).tolist()
    (2, [(0.5-0.2j), (0.5+0.2j)])
    """
    order = _validate.integer(order, "order", minimum=1)
    H = frf.data
    F, p, q = H.shape
    if 2 * F * p * q < 2 * order + 1:
        raise OptionError(f"order {order} needs more data than {F} lines give")
    z = np.exp(1j * frf.w)
    if weight is None:
        weight = _default_weight(frf)
    wt = np.asarray(weight, dtype=float)
    poles = _initial_poles(order, frf.w)
    for _ in range(int(n_iter)):
        real, cplx = _split(poles)
        Phi = _basis(real, cplx, z)                     # (F, n)
        n = Phi.shape[1]
        blocks, rhs = [], []
        for i in range(p):
            for j in range(q):
                h = H[:, i, j]
                M = np.concatenate([Phi, np.ones((F, 1)), -h[:, None] * Phi], axis=1)
                M = M * wt[:, None]
                Mr = np.concatenate([M.real, M.imag])
                br = np.concatenate([(h * wt).real, (h * wt).imag])
                Qm, R = np.linalg.qr(Mr)
                blocks.append(R[n + 1:, n + 1:])
                rhs.append((Qm.T @ br)[n + 1:])
        c, *_ = np.linalg.lstsq(np.concatenate(blocks), np.concatenate(rhs), rcond=None)
        A, b = _realisation(real, cplx)
        new = np.linalg.eigvals(A - np.outer(b, c))
        new = _stabilise(new, r_max)
        # keep exact conjugate pairs
        new_r, new_c = _split(new)
        new = np.concatenate([new_r, new_c, np.conj(new_c)])
        if new.size != order:            # numerically unpaired: keep the eigenvalues as they are
            new = np.sort_complex(np.linalg.eigvals(A - np.outer(b, c)))
            new = _stabilise(new, r_max)
        done = new.size == poles.size and np.allclose(np.sort_complex(new),
                                                      np.sort_complex(poles), atol=1e-12)
        poles = new
        if done:
            break
    real, cplx = _split(poles)
    Phi = _basis(real, cplx, z)
    X = _residues(Phi, H, wt)
    n = Phi.shape[1]
    A1, b1 = _realisation(real, cplx)
    Aq = np.kron(np.eye(q), A1)
    Bq = np.kron(np.eye(q), b1[:, None])
    C = np.zeros((p, n * q))
    Dm = X[n].reshape(p, q)
    Rm = X[:n].reshape(n, p, q)
    for j in range(q):
        C[:, j * n:(j + 1) * n] = Rm[:, :, j].T
    return StateSpaceModel(Aq, Bq, C, Dm, frf.Ts), np.concatenate([real, cplx, np.conj(cplx)])


def _default_weight(frf: FRF) -> np.ndarray:
    if frf.data_std is not None:
        s = np.sqrt(np.sum(frf.data_std ** 2, axis=(1, 2)))
        if np.all(s > 0):
            return 1.0 / s
    h = np.sqrt(np.sum(np.abs(frf.data) ** 2, axis=(1, 2)))
    return 1.0 / np.maximum(h, 1e-300)


@dataclass(frozen=True, eq=False)
class FrfFit:
    """Result of :func:`fit_frf`.

    Attributes
    ----------
    model : StateSpaceModel
        Stable, ``order * q`` states.
    order : int
        Common poles.
    poles : ndarray
    w : ndarray
        The FRF's lines [rad/sample].
    rel_error : ndarray, shape (n_freq,)
        ``||SP_fit - SP^||_F / ||SP^||_F`` per line.
    rel_std : ndarray or None
        ``||std||_F / ||SP^||_F`` per line (the measurement's relative noise floor).
    Ts : float
    tried : list of (int, float)
        ``(order, max rel_error)`` of every order tried.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc import FRF, StateSpaceModel
    >>> g = StateSpaceModel([[0.5, 0.2], [-0.2, 0.5]], [[1.0], [0.0]], [[1.0, 0.0]], [[0.0]],
    ...                     1e-3)
    >>> fit = fit_frf(FRF.from_model(g, np.linspace(0.01, 3.0, 100)), 2)
    >>> fit.order, fit.model.n_states, fit.summary()["stable"], fit.rel_std is None
    (2, 2, True, True)
    """

    model: StateSpaceModel
    order: int
    poles: np.ndarray
    w: np.ndarray
    rel_error: np.ndarray
    rel_std: np.ndarray | None
    Ts: float
    tried: list

    @property
    def max_rel_error(self) -> float:
        return float(self.rel_error.max())

    def summary(self) -> dict:
        """JSON-ready numbers."""
        out = {"order": self.order, "n_states": self.model.n_states,
               "max_rel_error": self.max_rel_error,
               "median_rel_error": float(np.median(self.rel_error)),
               "max_pole_modulus": float(np.max(np.abs(self.poles))),
               "stable": bool(self.model.is_stable()),
               "tried": [{"order": o, "max_rel_error": e} for o, e in self.tried]}
        if self.rel_std is not None:
            out["median_rel_std"] = float(np.median(self.rel_std))
            out["fraction_within_3_std"] = float(np.mean(self.rel_error <= 3 * self.rel_std))
        return out

    def plot(self, path) -> None:
        """Relative fit error per frequency against ``data_std`` (a PNG/PDF by suffix), atomic."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt


        f = self.w / (2 * np.pi * self.Ts)
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.loglog(f, self.rel_error, label=f"fit error, order {self.order}")
        if self.rel_std is not None:
            ax.loglog(f, self.rel_std, "--", label="data_std (relative)")
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel("||SP_fit - SP||_F / ||SP||_F")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        fig.tight_layout()
        with atomic_path(path) as tmp:
            fig.savefig(tmp)
        plt.close(fig)


def fit_frf(frf, order: int | None = None, *, max_order: int = 40, tol: float | None = None,
            n_iter: int = 20) -> FrfFit:
    """A stable MIMO model with a common pole set fitted to an FRF.

    Parameters
    ----------
    frf : FRF or control.FrequencyResponseData, p x q
    order : int, optional
        Number of common poles; ``None`` chooses it: orders ``2, 4, ...`` up to ``max_order``
        until the largest relative error is below ``tol`` (default: 3 times the median
        relative noise floor when the FRF has ``data_std``, else 1e-2), else the best tried.
    max_order : int
    tol : float, optional
    n_iter : int
        Vector-fitting iterations per order.

    Returns
    -------
    FrfFit

    Raises
    ------
    OptionError
        Bad order.
    DesignError
        No stable fit was found.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc import FRF, StateSpaceModel
    >>> g = StateSpaceModel([[0.5, 0.2], [-0.2, 0.5]], [[1.0], [0.0]], [[1.0, 0.0]], [[0.0]],
    ...                     1e-3)
    >>> w = np.linspace(0.01, 3.0, 100)
    >>> fit = fit_frf(FRF.from_model(g, w), 2)
    >>> fit.max_rel_error < 1e-8
    True
    """
    if is_frd(frf):
        frf = as_frf(frf)
    if not isinstance(frf, FRF):
        raise OptionError("fit_frf needs an FRF")
    h = np.sqrt(np.sum(np.abs(frf.data) ** 2, axis=(1, 2)))
    hn = np.maximum(h, 1e-300)
    rel_std = None
    if frf.data_std is not None:
        rel_std = np.sqrt(np.sum(frf.data_std ** 2, axis=(1, 2))) / hn

    def one(n):
        m, poles = vector_fit(frf, n, n_iter=n_iter)
        e = np.sqrt(np.sum(np.abs(m.freqresp(frf.w) - frf.data) ** 2, axis=(1, 2))) / hn
        return m, poles, e

    if order is not None:
        order = _validate.integer(order, "order", minimum=1)
        m, poles, e = one(order)
        tried = [(order, float(e.max()))]
    else:
        max_order = _validate.integer(max_order, "max_order", minimum=2)
        if tol is None:
            tol = 3 * float(np.median(rel_std)) if rel_std is not None else 1e-2
        tol = _validate.positive(tol, "tol")
        best = None
        tried = []
        for n in range(2, max_order + 1, 2):
            try:
                m, poles, e = one(n)
            except np.linalg.LinAlgError:
                continue
            tried.append((n, float(e.max())))
            if best is None or e.max() < best[2].max():
                best = (m, poles, e, n)
            if e.max() <= tol:
                break
        if best is None:
            raise DesignError("vector fitting failed for every order tried")
        m, poles, e, order = best
    if not m.is_stable():
        raise DesignError("the fitted model is not stable")
    return FrfFit(m, int(order), poles, frf.w, e, rel_std, frf.Ts, tried)
