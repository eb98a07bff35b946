r"""Norm-optimal ILC (Amann, Owens and Rogers), MIMO, for finite trials of ``N`` samples.

The update ``df = f_{j+1} - f_j`` minimises, for the design model ``G`` (``x+ = A x + B u``,
``y = C x + D u``, ``p`` outputs, ``q`` inputs, zero initial state, the ``N`` samples of a trial)::

    J(df) = sum_t e1(t)' We e1(t) + sum_t df(t)' Wd df(t) + sum_t f1(t)' Wf f1(t),
    e1 = e_j - G df,   f1 = f_j + df,

with diagonal per-channel weights ``We`` (``p``), ``Wd`` and ``Wf`` (``q``). Setting the gradient
to zero gives the lifted normal equations (theory pages: Norm-optimal ILC)::

    (G' We G + Wd + Wf) df = G' We e_j - Wf f_j.

Two solvers give this ``df``:

* :func:`lifted_update` forms the block Toeplitz ``G`` (``N p x N q``) and solves the normal
  equations by Cholesky: the reference, for short trials only (memory ``O(N^2)``, refused above
  :data:`mimoilc._validate.MEMORY_LIMIT_BYTES`).
* :class:`RiccatiSolver` never forms an ``N x N`` matrix: time ``O(N n^3)`` for the gains (once
  per law) and ``O(N n^2)`` per update, memory ``O(N n)``.

Derivation of the O(N) solution
-------------------------------
The cost is a finite-horizon LQ tracking problem for the state ``x_t`` of ``G`` driven by
``u_t = df(t)`` from ``x_0 = 0``. Per sample, up to terms independent of ``(x, u)``,

    l_t(x, u) = x' Qx x + 2 x' S u + u' R u - 2 x' a_t - 2 u' b_t,
    Qx = C' We C,  S = C' We D,  R = D' We D + Wd + Wf,
    a_t = C' We e_j(t),  b_t = D' We e_j(t) - Wf f_j(t),

(``D != 0`` enters through ``S`` and ``R``; ``Wf`` through ``R`` and ``b_t``; ``R > 0`` because
``Wd + Wf > 0`` per channel). The cost-to-go is quadratic, ``V_t(x) = x' P_t x - 2 x' s_t +
c_t`` with ``V_N = 0`` (``P_N = 0``, ``s_N = 0``). Bellman's equation
``V_t(x) = min_u l_t(x, u) + V_{t+1}(A x + B u)`` is minimised by

    u_t = -K_t x_t + k_t,
    H_t = R + B' P_{t+1} B,   K_t = H_t^-1 (S' + B' P_{t+1} A),
    k_t = H_t^-1 g_t,          g_t = b_t + B' s_{t+1},

and substituting back (using ``S + A' P_{t+1} B = K_t' H_t``)

    P_t = Qx + A' P_{t+1} A - K_t' H_t K_t                       (backward Riccati recursion)
    s_t = (A - B K_t)' s_{t+1} + a_t - K_t' b_t                  (backward costate sweep)
    x_{t+1} = A x_t + B u_t,  x_0 = 0                            (forward pass)

``P_t``, ``K_t`` and ``H_t`` do not depend on the data: they are computed once per law. As
``t`` moves away from the trial's end, ``P_t`` converges to the stabilising solution of the
discrete algebraic Riccati equation (``A`` is stable, ``R > 0``); once two consecutive gains agree
to ``rtol`` (relative), the gains are stationary for every earlier sample and only the last
``n_tail`` samples of the trial keep their own gains. On the stationary part both sweeps are LTI
recursions with constant matrices (the costate one anti-causal, run on the reversed signal with
the costate at the end of the stationary part as an impulse), so they run as two exact
state-space simulations (:meth:`~mimoilc.core.systems.StateSpaceModel.simulate`); the tail runs
as an explicit loop over samples. The result equals the lifted solution up to rounding.

Convergence on the design model (E2 analogue): with ``e_j = e_0 - G f_j`` the update is
``f_{j+1} = (G'WeG + Wd + Wf)^-1 (Wd f_j + G' We e_0)``, whose trial map
``M^-1 Wd`` is similar to the symmetric ``Wd^{1/2} M^-1 Wd^{1/2}`` with eigenvalues in ``[0, 1)``;
and since ``f_{j+1}`` minimises ``J`` while ``df = 0`` is admissible,
``||e_{j+1}||^2_We + ||f_{j+1}||^2_Wf <= ||e_j||^2_We + ||f_j||^2_Wf`` on the design model.

Examples
--------
>>> import numpy as np
>>> from mimoilc import StateSpaceModel
>>> g = StateSpaceModel([[0.9]], [[1.0]], [[0.5]], [[0.0]], 1e-3)
>>> law = NormOptimalLaw(g, 50, weight_change=0.01)
>>> e0 = np.ones((50, 1))
>>> f1 = law.update(np.zeros((50, 1)), e0, 0)
>>> bool(np.linalg.norm(e0 - g.simulate(f1)) < np.linalg.norm(e0))
True
"""

from __future__ import annotations

import functools
import json
from typing import Any

import numpy as np
import scipy.linalg

from mimoilc import _validate
from mimoilc.analysis.lifted import lifted_model
from mimoilc.core.systems import StateSpaceModel, as_model, check_signal
from mimoilc.errors import FileFormatError, OptionError, ShapeError
from mimoilc.io import text_field
from mimoilc.learning.law import (
    LearningLaw,
    channel_names,
    json_fields,
    read_json_fields,
    register_law,
)

__all__ = ["channel_weights", "lifted_update", "RiccatiSolver", "NormOptimalLaw",
           "LIFTED_DEFAULT_MAX_SAMPLES"]

#: Trial length up to which :class:`NormOptimalLaw` with ``solver="auto"`` uses the dense solve.
LIFTED_DEFAULT_MAX_SAMPLES = 0


def channel_weights(w: Any, n: int, name: str, *, allow_zero: bool = True) -> np.ndarray:
    """Per-channel diagonal weights as an ``(n,)`` array from a scalar or ``n`` values.

    Parameters
    ----------
    w : float or sequence of n floats
        The weights (a scalar is used for every channel).
    n : int
        Number of channels.
    name : str
        Option name for messages.
    allow_zero : bool
        Whether a zero weight is allowed.

    Returns
    -------
    ndarray, shape (n,)

    Raises
    ------
    OptionError
        A wrong count, a negative value (or zero when ``allow_zero`` is False).

    Examples
    --------
    >>> channel_weights(0.5, 3, "--weight-error")
    array([0.5, 0.5, 0.5])
    >>> from mimoilc.errors import MimoIlcError, OptionError
    >>> try: channel_weights([1, 2], 3, "--weight-error")
    ... except OptionError: print(issubclass(OptionError, MimoIlcError))
    True
    """
    a = np.atleast_1d(_validate.finite_array(w, name)).ravel()
    if a.size == 1:
        a = np.full(n, a[0])
    if a.size != n:
        raise OptionError(f"{name}: {a.size} values given for {n} channels")
    if np.any(a < 0) or (not allow_zero and np.any(a <= 0)):
        raise OptionError(f"{name} must be {'>= 0' if allow_zero else '> 0'} per channel, "
                          f"got {a.tolist()}")
    return a


def _check_weights(sp: StateSpaceModel, we, wd, wf):
    p, q = sp.shape
    we = channel_weights(we, p, "weight_error")
    wd = channel_weights(wd, q, "weight_change")
    wf = channel_weights(wf, q, "weight_input")
    if np.any(wd + wf <= 0):
        raise OptionError("weight_change + weight_input must be > 0 on every input channel "
                          f"(got {(wd + wf).tolist()}): the update would not be unique")
    return we, wd, wf


def _signals(f, e, p, q, n_samples=None):
    f = check_signal(f, q, "feedforward")
    e = check_signal(e, p, "error")
    if f.shape[0] != e.shape[0]:
        raise ShapeError(f"feedforward has {f.shape[0]} samples, error {e.shape[0]}")
    if n_samples is not None and f.shape[0] != n_samples:
        raise ShapeError(f"this law was made for trials of {n_samples} samples, got "
                         f"{f.shape[0]}")
    return f, e


def lifted_update(sp: Any, f: np.ndarray, e: np.ndarray, weight_error: Any = 1.0,
                  weight_change: Any = 1.0, weight_input: Any = 0.0) -> np.ndarray:
    """Norm-optimal ``df`` from the dense lifted normal equations (reference, short trials).

    Solves ``(G' We G + Wd + Wf) df = G' We e - Wf f`` with ``G = lifted_model(sp, N)``.

    Parameters
    ----------
    sp : StateSpaceModel
        Design model ``G`` (p x q).
    f : ndarray, shape (N, q)
        Feedforward ``f_j`` of the last trial.
    e : ndarray, shape (N, p)
        Its error ``e_j``.
    weight_error, weight_change, weight_input : float or sequence
        Diagonals of ``We`` (p), ``Wd`` (q), ``Wf`` (q); a scalar is used for every channel.

    Returns
    -------
    ndarray, shape (N, q)
        ``df``; the next feedforward is ``f + df``.

    Raises
    ------
    ResourceError
        When the dense matrices would exceed the memory limit.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> g, e = StateSpaceModel([[0.0]], [[0.0]], [[0.0]], [[1.0]], 0.001), np.arange(4.0)[:, None]
    >>> lifted_update(g, np.zeros((4, 1)), e).ravel()
    array([0. , 0.5, 1. , 1.5])
    """
    sp = as_model(sp)
    p, q = sp.shape
    we, wd, wf = _check_weights(sp, weight_error, weight_change, weight_input)
    f, e = _signals(f, e, p, q)
    N = f.shape[0]
    _validate.require_memory(8.0 * N * N * (3 * p * q + q * q) + 8.0 * N * N,
                             f"the lifted norm-optimal update for N = {N}")
    G = lifted_model(sp, N)
    GtWe = G.T * np.tile(we, N)[None, :]
    M = GtWe @ G
    M[np.diag_indices_from(M)] += np.tile(wd + wf, N)
    rhs = GtWe @ e.ravel() - (f * wf).ravel()
    return scipy.linalg.cho_solve(scipy.linalg.cho_factor(M), rhs).reshape(N, q)


class RiccatiSolver:
    """The O(N) norm-optimal update: Riccati gains once, a costate and a forward sweep per update.

    See the module docstring for the derivation. Memory is ``O(n_tail (n q + q^2) + N (n + q))``
    with ``n_tail`` the samples at the trial's end whose gains are not yet stationary.

    Parameters
    ----------
    sp : StateSpaceModel
        Design model (p x q), stable.
    n_samples : int
        Trial length ``N``.
    weight_error, weight_change, weight_input : ndarray
        Diagonals of ``We`` (p), ``Wd`` (q), ``Wf`` (q).
    rtol : float
        Relative change of ``K_t`` and ``P_t`` below which the gains count as stationary.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> sp = StateSpaceModel([[0.5]], [[1.0]], [[1.0]], [[0.0]], 0.001)
    >>> solver = RiccatiSolver(sp, 20, np.array([1.0]), np.array([0.1]), np.array([0.0]))
    >>> f, e = np.random.default_rng(0).standard_normal((2, 20, 1))
    >>> df = solver.update(f, e)
    >>> df.shape, bool(np.allclose(df, lifted_update(sp, f, e, 1.0, 0.1, 0.0), atol=1e-10))
    ((20, 1), True)
    """

    def __init__(self, sp: StateSpaceModel, n_samples: int, weight_error, weight_change,
                 weight_input, rtol: float = 1e-13) -> None:
        self.sp = sp
        self.N = _validate.integer(n_samples, "n_samples", minimum=1)
        self.we, self.wd, self.wf = _check_weights(sp, weight_error, weight_change, weight_input)
        A, B, C, D = sp.A, sp.B, sp.C, sp.D
        n, q = B.shape
        self.WeC = self.we[:, None] * C  # (p, n)
        self.WeD = self.we[:, None] * D  # (p, q)
        Qx = C.T @ self.WeC
        S = C.T @ self.WeD
        R = D.T @ self.WeD + np.diag(self.wd + self.wf)
        _validate.require_memory(8.0 * self.N * (n * q + q * q + 2 * n + 2 * q),
                                 f"the norm-optimal gains for N = {self.N}")
        Ks, Hinvs = [], []
        P = np.zeros((n, n))
        K_prev = None
        t0 = 0
        for t in range(self.N - 1, -1 if n else self.N - 2, -1):
            H = R + B.T @ P @ B
            G1 = S.T + B.T @ P @ A
            cf = scipy.linalg.cho_factor(H)
            K = scipy.linalg.cho_solve(cf, G1)
            Hinv = scipy.linalg.cho_solve(cf, np.eye(q))
            P_new = Qx + A.T @ P @ A - G1.T @ K
            P_new = 0.5 * (P_new + P_new.T)
            if K_prev is not None and n and (
                    np.max(np.abs(K - K_prev)) <= rtol * max(np.max(np.abs(K)), 1e-300)
                    and np.max(np.abs(P_new - P)) <= rtol * max(np.max(np.abs(P_new)), 1e-300)):
                t0 = t + 1  # gains at t (and before) equal those at t + 1
                break
            Ks.append(K)
            Hinvs.append(Hinv)
            K_prev, P = K, P_new
        # tail gains for t = t0 .. N-1 (stored from the end)
        self.t0 = t0 if n else 0
        self.K_tail = np.array(Ks[::-1]).reshape(len(Ks), q, n)
        self.Hinv_tail = np.array(Hinvs[::-1]).reshape(len(Ks), q, q)
        self.K = self.K_tail[0] if len(Ks) else np.zeros((q, n))
        self.Hinv = self.Hinv_tail[0] if len(Ks) else np.linalg.inv(R)

    @property
    def n_tail(self) -> int:
        """Samples at the end of the trial with their own (non-stationary) gains."""
        return self.N - self.t0

    @functools.cached_property
    def _stationary_models(self):
        """Costate (reversed time, input: impulse + forcing, output ``B' s``) and forward models."""
        A, B = self.sp.A, self.sp.B
        n, q = B.shape
        Acl = A - B @ self.K
        ts = self.sp.Ts
        back = StateSpaceModel(Acl.T, np.eye(n), B.T, np.zeros((q, n)), ts)
        fwd = StateSpaceModel(Acl, B, np.vstack([-self.K, np.eye(n)]),
                              np.vstack([np.eye(q), np.zeros((n, q))]), ts)
        return back, fwd

    def update(self, f: np.ndarray, e: np.ndarray) -> np.ndarray:
        """``df`` for the last trial's ``f`` (N, q) and ``e`` (N, p); shape (N, q)."""
        A, B = self.sp.A, self.sp.B
        n, q = B.shape
        p = self.sp.n_outputs
        f, e = _signals(f, e, p, q, self.N)
        N, t0 = self.N, self.t0
        b = e @ self.WeD - f * self.wf  # (N, q)
        if n == 0:
            return b @ self.Hinv.T
        a = e @ self.WeC  # (N, n)
        g = np.empty((N, q))
        s = np.zeros(n)
        for t in range(N - 1, t0 - 1, -1):  # tail, backward
            K = self.K_tail[t - t0]
            Bs = B.T @ s
            g[t] = b[t] + Bs
            s = A.T @ s + a[t] - K.T @ (b[t] + Bs)
        back, fwd = self._stationary_models
        if t0 > 0:  # stationary part: s_t = Acl' s_{t+1} + a_t - K' b_t, run in reversed time
            w = a[:t0] - b[:t0] @ self.K  # (t0, n)
            v = np.zeros((t0 + 1, n))
            v[0] = s
            v[1:t0] = w[t0 - 1:0:-1]
            y = back.simulate(v)  # y[tau] = B' s_{t0 + 1 - tau}
            g[:t0] = b[:t0] + y[1:][::-1]
        kvec = np.empty((N, q))
        if t0 > 0:
            kvec[:t0] = g[:t0] @ self.Hinv.T
        for t in range(t0, N):
            kvec[t] = self.Hinv_tail[t - t0] @ g[t]
        df = np.empty((N, q))
        x = np.zeros(n)
        if t0 > 0:
            out = fwd.simulate(kvec[:t0])
            df[:t0] = out[:, :q]
            x = out[-1, q:]
            x = (A - B @ self.K) @ x + B @ kvec[t0 - 1]
        for t in range(t0, N):
            u = kvec[t] - self.K_tail[t - t0] @ x
            df[t] = u
            x = A @ x + B @ u
        return df


@register_law
class NormOptimalLaw(LearningLaw):
    """Norm-optimal learning law ``f_{j+1} = f_j + df`` for trials of ``n_samples`` samples.

    Parameters
    ----------
    sp : StateSpaceModel
        Design model of the process sensitivity ``SP`` (p x q), stable.
    n_samples : int
        Trial length ``N`` (the law is exact for this length only).
    weight_error : float or sequence of p floats
        ``We`` per error channel [1/(error unit)^2]; default 1.
    weight_change : float or sequence of q floats
        ``Wd`` per input channel [(error unit/input unit)^2 ...]; default 1.
    weight_input : float or sequence of q floats
        ``Wf`` per input channel; default 0.
    solver : {"riccati", "lifted"}
        O(N) Riccati sweeps or the dense lifted solve (short trials; the reference).
    f_names, f_units, e_names, e_units : sequence of str, optional
        Channel names and units.
    provenance : dict, optional
        JSON-safe account of how the law was made.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc import StateSpaceModel
    >>> law = NormOptimalLaw(StateSpaceModel.gain(2.0, 1e-3), 3, weight_change=0.0,
    ...                      weight_input=0.0 + 1e-12)
    >>> np.round(law.update(np.zeros((3, 1)), np.ones((3, 1)), 0)[:, 0], 6)
    array([0.5, 0.5, 0.5])
    """

    law_type = "norm-optimal"

    def __init__(self, sp: Any, n_samples: int, weight_error: Any = 1.0,
                 weight_change: Any = 1.0, weight_input: Any = 0.0, *,
                 solver: str = "riccati", f_names=(), f_units=(), e_names=(), e_units=(),
                 provenance: dict | None = None) -> None:
        sp = as_model(sp)
        _validate.require_stable(sp, "norm-optimal design model")
        self.sp = sp
        self._n = _validate.integer(n_samples, "n_samples", minimum=1)
        self.weight_error, self.weight_change, self.weight_input = _check_weights(
            sp, weight_error, weight_change, weight_input)
        self.solver = _validate.choice(solver, ("riccati", "lifted"), "solver")
        p, q = sp.shape
        self.f_names = channel_names(f_names, q, "f_names")
        self.f_units = channel_names(f_units, q, "f_units")
        self.e_names = channel_names(e_names, p, "e_names")
        self.e_units = channel_names(e_units, p, "e_units")
        self.provenance = dict(provenance or {})
        try:
            json.dumps(self.provenance)
        except (TypeError, ValueError) as exc:
            raise ShapeError(f"provenance must be JSON-safe: {exc}") from None

    @property
    def n_inputs(self) -> int:
        return self.sp.n_inputs

    @property
    def n_outputs(self) -> int:
        return self.sp.n_outputs

    @property
    def Ts(self) -> float:
        return self.sp.Ts

    @property
    def n_samples(self) -> int:
        return self._n

    @functools.cached_property
    def riccati(self) -> RiccatiSolver:
        """The :class:`RiccatiSolver` (gains computed on first use)."""
        return RiccatiSolver(self.sp, self._n, self.weight_error, self.weight_change,
                             self.weight_input)

    def change(self, f: np.ndarray, e: np.ndarray) -> np.ndarray:
        """The optimal ``df`` (N, q) for ``f_j`` (N, q) and ``e_j`` (N, p)."""
        if self.solver == "lifted":
            f, e = _signals(f, e, self.n_outputs, self.n_inputs, self._n)
            return lifted_update(self.sp, f, e, self.weight_error, self.weight_change,
                                 self.weight_input)
        return self.riccati.update(f, e)

    def update(self, f: np.ndarray, e: np.ndarray, trial: int) -> np.ndarray:
        """``f_{j+1} = f_j + df`` with ``df`` the minimiser of ``J`` (same law every trial).

        Parameters
        ----------
        f : ndarray, shape (N, q)
        e : ndarray, shape (N, p)
        trial : int
            Trial index (unused).

        Returns
        -------
        ndarray, shape (N, q)
        """
        f, e = _signals(f, e, self.n_outputs, self.n_inputs, self._n)
        return f + self.change(f, e)

    def to_fields(self) -> dict[str, Any]:
        """Named arrays and strings of a law file."""
        m = self.sp
        out: dict[str, Any] = {"law_type": self.law_type, "A": m.A, "B": m.B, "C": m.C,
                               "D": m.D, "Ts": m.Ts, "n_samples": self._n,
                               "weight_error": self.weight_error,
                               "weight_change": self.weight_change,
                               "weight_input": self.weight_input, "solver": self.solver,
                               "method": "norm-optimal"}
        out.update(json_fields(self))
        return out

    @classmethod
    def from_fields(cls, fields: dict[str, Any]) -> NormOptimalLaw:
        """Inverse of :meth:`to_fields`.

        Raises
        ------
        FileFormatError
            Missing or malformed fields.
        """
        need = ("A", "B", "C", "D", "Ts", "n_samples", "weight_error", "weight_change",
                "weight_input")
        missing = [k for k in need if k not in fields]
        if missing:
            raise FileFormatError(f"norm-optimal law: missing field(s) {', '.join(missing)}")
        try:
            sp = StateSpaceModel(*(np.asarray(fields[k], dtype=float) for k in "ABCD"),
                                 float(np.asarray(fields["Ts"], dtype=float).ravel()[0]))
            n = float(np.asarray(fields["n_samples"], dtype=float).ravel()[0])
            ws = [np.asarray(fields[k], dtype=float).ravel()
                  for k in ("weight_error", "weight_change", "weight_input")]
            extra = read_json_fields(fields, "norm-optimal law")
            solver = text_field(fields, "solver", "riccati")
        except FileFormatError:
            raise
        except (TypeError, ValueError) as exc:
            raise FileFormatError(f"norm-optimal law: malformed field ({exc})") from None
        return cls(sp, n, *ws, solver=solver, **extra)

    def __repr__(self) -> str:
        return (f"NormOptimalLaw({self.n_outputs}x{self.n_inputs}, N={self._n}, "
                f"We={self.weight_error.tolist()}, Wd={self.weight_change.tolist()}, "
                f"Wf={self.weight_input.tolist()})")


