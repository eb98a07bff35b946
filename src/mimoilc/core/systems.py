"""Discrete-time state-space models: the one model type every mimoilc algorithm works on.

A :class:`StateSpaceModel` is immutable, validated in its constructor, and always carries its
sampling time ``Ts > 0`` [s]. Anything else (``control.StateSpace``, ``control.TransferFunction``,
``scipy.signal.dlti`` objects, ``(A, B, C, D)`` tuples) is converted at the boundary by
:func:`as_model`, which refuses continuous-time input rather than guessing.

Frequency responses are returned frequency-first, shaped ``(n_freq, p, q)``, for a grid ``w`` in
rad/sample; signals are ``(n_samples, n_channels)``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
from slycot import ab08nd, tb01pd

from mimoilc._validate import check_same_ts, check_signal  # re-exported (their old home)
from mimoilc.core.convert import foreign_matrices, zpk_sections
from mimoilc.core.evaluate import evaluate_modal, evaluate_schur, modal_form
from mimoilc.core.sections import tf2ss
from mimoilc.core.simulate import schur_form, simulate_modal, simulate_schur
from mimoilc.errors import ContinuousTimeError, NonFiniteError, SamplingTimeError, ShapeError

__all__ = ["StateSpaceModel", "as_model", "check_same_ts", "check_signal"]


def _frozen(x: np.ndarray) -> np.ndarray:
    x = np.array(x, dtype=float, copy=True)
    x.setflags(write=False)
    return x


@dataclass(frozen=True, eq=False)
class StateSpaceModel:
    """Discrete-time LTI model ``x[k+1] = A x[k] + B u[k]``, ``y[k] = C x[k] + D u[k]``.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, q)
    C : array_like, shape (p, n)
    D : array_like, shape (p, q)
    Ts : float
        Sampling time [s], ``> 0``.

    Raises
    ------
    ShapeError, NonFiniteError, SamplingTimeError
        On inconsistent shapes, NaN/inf entries or ``Ts <= 0``.

    Examples
    --------
    >>> import numpy as np
    >>> P = StateSpaceModel(A=[[0.5]], B=[[1.0]], C=[[0.5]], D=[[0.0]], Ts=1e-3)
    >>> P.shape, P.n_states, P.is_stable()
    ((1, 1), 1, True)
    >>> complex(P.freqresp([0.0])[0, 0, 0])   # DC gain 0.5 / (1 - 0.5)
    (1+0j)
    >>> StateSpaceModel(A=[[0.5]], B=[[1.0]], C=[[1.0]], D=[[0.0]], Ts=0.0)
    Traceback (most recent call last):
    ...
    mimoilc.errors.ContinuousTimeError: Ts = 0 denotes a continuous-time model; ...
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Ts: float

    def __post_init__(self) -> None:
        for name in "ABCD":  # refuse what a float conversion would silently change or crash on
            m = np.asarray(getattr(self, name))
            if m.dtype.kind in "USOV":
                raise ShapeError(f"state-space matrix {name} must be numeric, got {m.dtype}")
            if m.dtype.kind == "c" and np.any(np.imag(m) != 0):
                raise ShapeError(f"state-space matrix {name} is complex: a real system is needed "
                                 "(mimoilc does not drop imaginary parts)")
            if m.dtype.kind == "c":
                object.__setattr__(self, name, np.real(m))
        D = np.atleast_2d(np.asarray(self.D, dtype=float))
        if D.ndim != 2:
            raise ShapeError(f"D must be 2-D, got shape {D.shape}")
        p, q = D.shape
        A = np.asarray(self.A, dtype=float)
        A = np.zeros((0, 0)) if A.size == 0 else np.atleast_2d(A)
        n = A.shape[0]
        B = np.asarray(self.B, dtype=float)
        B = np.zeros((n, q)) if B.size == 0 else np.atleast_2d(B)
        C = np.asarray(self.C, dtype=float)
        C = np.zeros((p, n)) if C.size == 0 else np.atleast_2d(C)
        if A.shape != (n, n) or B.shape != (n, q) or C.shape != (p, n):
            raise ShapeError(
                f"inconsistent state-space shapes: A {A.shape}, B {B.shape}, C {C.shape}, "
                f"D {D.shape}"
            )
        for name, m in (("A", A), ("B", B), ("C", C), ("D", D)):
            if not np.all(np.isfinite(m)):
                raise NonFiniteError(f"state-space matrix {name} contains NaN or inf")
        try:
            ts = float(self.Ts)
        except (TypeError, ValueError):
            raise ContinuousTimeError(
                f"sampling time must be a positive number of seconds, got {self.Ts!r}"
            ) from None
        if not np.isfinite(ts):
            raise NonFiniteError("sampling time is NaN or inf")
        if ts == 0:
            raise ContinuousTimeError(
                "Ts = 0 denotes a continuous-time model; mimoilc needs a discrete-time one "
                "(discretise it first, e.g. control.sample_system(sys, Ts))"
            )
        if ts < 0:
            raise SamplingTimeError(f"sampling time must be > 0, got {ts:g}")
        for name, m in (("A", A), ("B", B), ("C", C), ("D", D)):
            object.__setattr__(self, name, _frozen(m))
        object.__setattr__(self, "Ts", ts)

    # ------------------------------------------------------------------ sizes
    @property
    def n_states(self) -> int:
        """Number of states ``n``."""
        return self.A.shape[0]

    @property
    def n_outputs(self) -> int:
        """Number of outputs ``p``."""
        return self.D.shape[0]

    @property
    def n_inputs(self) -> int:
        """Number of inputs ``q``."""
        return self.D.shape[1]

    @property
    def shape(self) -> tuple[int, int]:
        """``(p, q)``."""
        return self.D.shape

    def __repr__(self) -> str:
        p, q = self.shape
        return f"StateSpaceModel(p={p}, q={q}, n={self.n_states}, Ts={self.Ts:g})"

    # ------------------------------------------------------------ properties
    def poles(self) -> np.ndarray:
        """Eigenvalues of ``A``, shape ``(n,)``."""
        if self.n_states == 0:
            return np.zeros(0, dtype=complex)
        return np.linalg.eigvals(self.A)

    def spectral_radius(self) -> float:
        """``max |pole|`` (0 for a static gain)."""
        poles = self.poles()
        return float(np.max(np.abs(poles))) if poles.size else 0.0

    def is_stable(self, tol: float = 1e-10) -> bool:
        """True if every pole lies strictly inside the unit circle (``|z| < 1 - tol``)."""
        return self.spectral_radius() < 1.0 - tol

    def zeros(self) -> np.ndarray:
        """Finite transmission (invariant) zeros of the minimal realisation, via SLICOT AB08ND.

        Returns
        -------
        ndarray of complex, shape (n_zeros,)
        """
        sys = self.minimal()
        n, p, q = sys.n_states, sys.n_outputs, sys.n_inputs
        if n == 0:
            return np.zeros(0, dtype=complex)
        out = ab08nd(n, q, p, sys.A.copy(), sys.B.copy(), sys.C.copy(), sys.D.copy())
        nu, Af, Bf = out[0], out[8], out[9]
        if nu == 0:
            return np.zeros(0, dtype=complex)
        z = scipy.linalg.eigvals(Af[:nu, :nu], Bf[:nu, :nu])
        return np.sort_complex(z[np.isfinite(z)])

    def unstable_zeros(self, tol: float = 1e-9) -> np.ndarray:
        """Transmission zeros on or outside the unit circle (``|z| >= 1 - tol``)."""
        z = self.zeros()
        return z[np.abs(z) >= 1.0 - tol]

    # ------------------------------------------------------------ responses
    def freqresp(self, w: Any) -> np.ndarray:
        """Frequency response ``G(e^{jw})`` on the grid ``w`` [rad/sample].

        Vectorised over frequency: the (block-)modal sum of :mod:`mimoilc.core.evaluate`
        (points on the unit circle, so ``1/z = conj(z)``), else a triangular solve per point
        on the complex Schur form.

        Parameters
        ----------
        w : array_like, shape (n_freq,)
            Frequencies [rad/sample].

        Returns
        -------
        ndarray of complex, shape (n_freq, p, q)
        """
        w = np.atleast_1d(np.asarray(w, dtype=float))
        if w.ndim != 1:
            raise ShapeError(f"frequency grid must be 1-D, got shape {w.shape}")
        if not np.all(np.isfinite(w)):
            raise NonFiniteError("frequency grid contains NaN or inf")
        z = np.empty(w.size, dtype=complex)  # e^{jw}: cos and sin are faster than exp
        np.cos(w, out=z.real)
        np.sin(w, out=z.imag)
        if self.n_states and self._modal is not None:
            return evaluate_modal(self._modal, self.D, z, unit=True)
        return self.evaluate(z)

    def evaluate(self, z: Any) -> np.ndarray:
        """Transfer matrix ``C (zI - A)^-1 B + D`` at complex points ``z``, shape (n_z, p, q).

        Two routes, chosen per model: with a well-conditioned eigenvector basis of ``A`` (the
        usual case) the modal form ``C V diag(1/(z - lambda)) V^-1 B`` costs ``O(n p q)`` per
        point; otherwise (Jordan blocks such as delay chains, or eigenvector condition number
        above ``1e6``) a triangular solve on the complex Schur form, ``O(n^2 q)`` per point,
        vectorised over the points.
        """
        z = np.atleast_1d(np.asarray(z, dtype=complex))
        if self.n_states == 0:
            return np.broadcast_to(self.D.astype(complex), (z.size,) + self.shape).copy()
        modal = self._modal
        if modal is not None:
            return evaluate_modal(*modal, self.D, z)
        return evaluate_schur(*self._schur, self.D, z)

    @functools.cached_property
    def _modal(self):
        """``(lambda, C V, V^-1 B)`` if ``A`` has a well-conditioned eigenbasis, else ``None``."""
        return modal_form(self.A, self.B, self.C)

    def simulate(self, u: Any) -> np.ndarray:
        """Response to the input ``u`` from zero initial state, exact up to rounding.

        With the (block-)modal form of :meth:`evaluate` the response is a sum of first-order
        recursions (one banded triangular solve per pole, conjugate pairs once); otherwise the
        complex Schur form ``A = Z T Z^H`` is solved state by state from the last. No Python
        loop over samples; Jordan blocks (repeated poles, e.g. delay chains) are handled exactly.

        Parameters
        ----------
        u : array_like, shape (N, q)
            Input samples.

        Returns
        -------
        ndarray, shape (N, p)
        """
        u = check_signal(u, self.n_inputs, "input")
        if self.n_states == 0:
            return u @ self.D.T
        modal = self._modal
        if modal is not None:
            return simulate_modal(modal, self.D, u)
        return simulate_schur(*self._schur, self.D, u)

    @functools.cached_property
    def _schur(self):
        """Complex Schur form ``A = Z T Z^H`` with ``Z^H B`` and ``C Z`` (cached; A is frozen)."""
        return schur_form(self.A, self.B, self.C)

    def markov(self, n_samples: int) -> np.ndarray:
        """Impulse response (Markov parameters) ``h[0] = D, h[k] = C A^(k-1) B``.

        Returns
        -------
        ndarray, shape (n_samples, p, q)
        """
        q = self.n_inputs
        imp = np.zeros((n_samples, q))
        h = np.empty((n_samples, self.n_outputs, q))
        for j in range(q):
            imp[:] = 0.0
            imp[0, j] = 1.0
            h[:, :, j] = self.simulate(imp)
        return h

    # ------------------------------------------------------- conversions
    def to_control(self):
        """This model as a ``control.StateSpace`` with ``dt = Ts``."""
        import control  # python-control: slow to import (about a second), needed only here

        return control.ss(self.A, self.B, self.C, self.D, self.Ts)

    def minimal(self, tol: float | None = None) -> StateSpaceModel:
        """A minimal realisation (controllable and observable part), via SLICOT TB01PD."""
        if self.n_states == 0:
            return self

        n, p, q = self.n_states, self.n_outputs, self.n_inputs
        A, B, C = self.A.copy(), self.B.copy(), self.C.copy()
        if B.size == 0 or C.size == 0:
            return StateSpaceModel(np.zeros((0, 0)), np.zeros((0, q)), np.zeros((p, 0)),
                                   self.D, self.Ts)
        # tb01pd overwrites its inputs and wants B, C padded to max(p, q) columns/rows.
        m = max(p, q)
        Bp = np.zeros((n, m))
        Bp[:, :q] = B
        Cp = np.zeros((m, n))
        Cp[:p] = C
        out = tb01pd(n, q, p, A, Bp, Cp, tol=0.0 if tol is None else tol)
        Ar, Br, Cr, nr = out[0], out[1], out[2], out[3]
        return StateSpaceModel(Ar[:nr, :nr], Br[:nr, :q], Cr[:p, :nr], self.D, self.Ts)

    # --------------------------------------------------------- algebra
    def series(self, other: StateSpaceModel) -> StateSpaceModel:
        """``self @ other``: the system ``u -> self(other(u))`` (other applied first)."""
        check_same_ts(self.Ts, other.Ts)
        if other.n_outputs != self.n_inputs:
            raise ShapeError(
                f"cannot connect a {other.shape} system into a {self.shape} one"
            )
        n1, n2 = self.n_states, other.n_states
        A = np.block([
            [self.A, self.B @ other.C],
            [np.zeros((n2, n1)), other.A],
        ])
        B = np.vstack([self.B @ other.D, other.B])
        C = np.hstack([self.C, self.D @ other.C])
        D = self.D @ other.D
        return StateSpaceModel(A, B, C, D, self.Ts)

    def __matmul__(self, other: StateSpaceModel) -> StateSpaceModel:
        return self.series(other)

    def parallel(self, other: StateSpaceModel, sign: float = 1.0) -> StateSpaceModel:
        """``self + sign * other`` (same shape and ``Ts``)."""
        check_same_ts(self.Ts, other.Ts)
        if self.shape != other.shape:
            raise ShapeError(f"cannot add a {self.shape} system to a {other.shape} one")
        A = scipy.linalg.block_diag(self.A, other.A)
        B = np.vstack([self.B, other.B])
        C = np.hstack([self.C, sign * other.C])
        return StateSpaceModel(A, B, C, self.D + sign * other.D, self.Ts)

    def append(self, other: StateSpaceModel) -> StateSpaceModel:
        """Block-diagonal combination ``diag(self, other)``."""
        check_same_ts(self.Ts, other.Ts)
        return StateSpaceModel(
            scipy.linalg.block_diag(self.A, other.A),
            scipy.linalg.block_diag(self.B, other.B),
            scipy.linalg.block_diag(self.C, other.C),
            scipy.linalg.block_diag(self.D, other.D),
            self.Ts,
        )

    @staticmethod
    def from_blocks(rows: list[list[StateSpaceModel]]) -> StateSpaceModel:
        """Transfer matrix from blocks, ``[[G11, G12], [G21, G22]]``, as a minimal realisation."""
        def hcat(a, b):
            check_same_ts(a.Ts, b.Ts)
            if a.n_outputs != b.n_outputs:
                raise ShapeError("blocks in a row must have the same number of outputs")
            return StateSpaceModel(scipy.linalg.block_diag(a.A, b.A),
                                   scipy.linalg.block_diag(a.B, b.B),
                                   np.hstack([a.C, b.C]), np.hstack([a.D, b.D]), a.Ts)

        def vcat(a, b):
            check_same_ts(a.Ts, b.Ts)
            if a.n_inputs != b.n_inputs:
                raise ShapeError("blocks in a column must have the same number of inputs")
            return StateSpaceModel(scipy.linalg.block_diag(a.A, b.A), np.vstack([a.B, b.B]),
                                   scipy.linalg.block_diag(a.C, b.C), np.vstack([a.D, b.D]),
                                   a.Ts)

        if not rows or not all(rows):
            raise ShapeError("no blocks given")
        out_rows = []
        for row in rows:
            r = as_model(row[0])
            for blk in row[1:]:
                r = hcat(r, as_model(blk))
            out_rows.append(r)
        out = out_rows[0]
        for r in out_rows[1:]:
            out = vcat(out, r)
        return out.minimal()

    def subsystem(self, i: int, j: int) -> StateSpaceModel:
        """The SISO element ``G_ij`` (output ``i``, input ``j``), minimal."""
        return StateSpaceModel(self.A, self.B[:, [j]], self.C[[i], :], self.D[[i]][:, [j]],
                               self.Ts).minimal()

    def scaled(self, gain: float) -> StateSpaceModel:
        """``gain * self``."""
        return StateSpaceModel(self.A, self.B, gain * self.C, gain * self.D, self.Ts)

    @staticmethod
    def gain(D: Any, Ts: float) -> StateSpaceModel:
        """A static gain ``D`` with no states."""
        D = np.atleast_2d(np.asarray(D, dtype=float))
        p, q = D.shape
        return StateSpaceModel(np.zeros((0, 0)), np.zeros((0, q)), np.zeros((p, 0)), D, Ts)

    @staticmethod
    def from_zpk(zeros: Any, poles: Any, gain: float, Ts: float) -> StateSpaceModel:
        """SISO ``gain * prod(z - zeros) / prod(z - poles)`` as a cascade of real sections.

        Avoids expanding high-order polynomials: conjugate roots are paired into second-order
        sections, each realised with at most two states (controllable canonical form,
        :func:`mimoilc.core.sections.tf2ss`) and connected in
        series. Needs ``len(zeros) <= len(poles)`` (proper).
        """
        out = None
        for num, den in zpk_sections(zeros, poles, gain):
            sec = (StateSpaceModel(*tf2ss(num, den), Ts) if den.size > 1
                   else StateSpaceModel.gain(num[0] / den[0], Ts))
            out = sec if out is None else sec @ out
        return out

    @staticmethod
    def delay(n_samples: int, n_channels: int, Ts: float) -> StateSpaceModel:
        """``z^-n_samples I`` of size ``n_channels`` (a shift register per channel)."""
        k, m = int(n_samples), int(n_channels)
        if k < 0:
            raise ShapeError("delay must be >= 0 samples")
        if k == 0:
            return StateSpaceModel.gain(np.eye(m), Ts)
        A1 = np.eye(k, k=-1)
        B1 = np.zeros((k, 1))
        B1[0, 0] = 1.0
        C1 = np.zeros((1, k))
        C1[0, -1] = 1.0
        eye = np.eye(m)
        return StateSpaceModel(np.kron(eye, A1), np.kron(eye, B1), np.kron(eye, C1),
                               np.zeros((m, m)), Ts)


def as_model(sys: Any, Ts: float | None = None) -> StateSpaceModel:
    """Convert a model to a :class:`StateSpaceModel`, refusing continuous time.

    Parameters
    ----------
    sys : StateSpaceModel, control.StateSpace, control.TransferFunction, scipy.signal.dlti,
        or tuple ``(A, B, C, D)``
        The model. A tuple needs ``Ts``.
    Ts : float, optional
        Expected sampling time [s]; a model with another sampling time raises
        :class:`SamplingTimeError`.

    Raises
    ------
    ContinuousTimeError
        Continuous-time model (``dt = 0``) or a model with unspecified sampling time.
    SamplingTimeError
        ``Ts`` given and different from the model's.

    Examples
    --------
    >>> import control
    >>> import mimoilc as mi
    >>> m = mi.as_model(control.tf([0.5], [1.0, -0.5], 1e-3))
    >>> m.shape, m.Ts, m.n_states
    ((1, 1), 0.001, 1)
    >>> mi.as_model(control.tf([1.0], [1.0, 1.0]))
    Traceback (most recent call last):
    ...
    mimoilc.errors.ContinuousTimeError: ...
    """
    if isinstance(sys, StateSpaceModel):
        if Ts is not None:
            check_same_ts(sys.Ts, Ts)
        return sys
    if isinstance(sys, tuple) and len(sys) == 4:
        if Ts is None:
            raise ContinuousTimeError("an (A, B, C, D) tuple needs an explicit sampling time Ts")
        return StateSpaceModel(*sys, Ts=Ts)
    converted = foreign_matrices(sys)
    if converted is not None:
        A, B, C, D, dt, minimise = converted
        model = StateSpaceModel(A, B, C, D, dt)
        if minimise:
            model = model.minimal()
        if Ts is not None:
            check_same_ts(model.Ts, Ts)
        return model
    raise ShapeError(f"cannot interpret {type(sys).__name__} as a discrete-time model")
