"""The learning filter ``L(z) = z^p Lbar(z)`` on finite trials (E2; theory pages: The ILC loop).

:class:`PreviewFilter` holds a causal, proper ``Lbar`` and an integer preview ``p >= 0``.
Applied to a trial: run ``Lbar`` from zero state, then shift the output ``p`` samples earlier;
the last ``p`` samples, for which the future input is unknown, are padded with **zeros**. An
integrating loop's filter carries the exact factor ``D^-1`` (:mod:`mimoilc.core.integrators`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mimoilc.core.evaluate import unit_points
from mimoilc.core.integrators import IntegratorFactor, deflate
from mimoilc.core.systems import StateSpaceModel, as_model, check_signal
from mimoilc.errors import ShapeError

__all__ = ["PreviewFilter"]


@dataclass(frozen=True, eq=False)
class PreviewFilter:
    """Non-causal filter ``L(z) = z^preview Lbar(z)``.

    Parameters
    ----------
    lbar : StateSpaceModel
        Causal, proper part, shape ``(q, p)`` (maps errors to feedforward).
    preview : int
        Preview ``p >= 0`` [samples].
    integrators : IntegratorFactor, optional
        Set when ``L = L~ D^-1`` carries running sums that invert the zeros at ``z = 1`` of an
        integrating loop (:mod:`mimoilc.core.integrators`); build with
        :meth:`with_integrators`. Criteria then evaluate ``L SP = L~ (D^-1 SP)`` in factored
        form.
    lbar_tilde : StateSpaceModel, optional
        The causal part of ``L~`` (``lbar = lbar_tilde D^-1``), with ``integrators``.

    Examples
    --------
    >>> import numpy as np
    >>> from mimoilc.core.systems import StateSpaceModel
    >>> L = PreviewFilter(StateSpaceModel.gain(2.0, 1e-3), preview=1)   # L(z) = 2 z
    >>> bool(np.allclose(L.freqresp([0.5])[0, 0, 0], 2 * np.exp(0.5j)))
    True
    >>> PreviewFilter(StateSpaceModel.gain(2.0, 1e-3), preview=-1)
    Traceback (most recent call last):
    ...
    mimoilc.errors.ShapeError: preview must be an integer >= 0, got -1
    """

    lbar: StateSpaceModel
    preview: int = 0
    integrators: IntegratorFactor | None = None
    lbar_tilde: StateSpaceModel | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "lbar", as_model(self.lbar))
        if int(self.preview) != self.preview or self.preview < 0:
            raise ShapeError(f"preview must be an integer >= 0, got {self.preview!r}")
        object.__setattr__(self, "preview", int(self.preview))
        if (self.integrators is None) != (self.lbar_tilde is None):
            raise ShapeError("integrators and lbar_tilde are given together (with_integrators)")

    @staticmethod
    def with_integrators(tilde: PreviewFilter, factor: IntegratorFactor) -> PreviewFilter:
        """``L = L~ D^-1``: the running sums ``D^-1`` of ``factor`` before ``L~``.

        ``tilde`` is the filter designed for ``G~ = D^-1 SP``; a trivial factor returns it.
        """
        if factor is None or factor.is_trivial:
            return tilde
        if factor.n_channels != tilde.shape[1]:
            raise ShapeError(f"{factor.n_channels} integrator channels for a filter with "
                             f"{tilde.shape[1]} inputs")
        lbar = tilde.lbar @ factor.inverse_model()
        return PreviewFilter(lbar, tilde.preview, factor, tilde.lbar)

    @property
    def tilde(self) -> PreviewFilter:
        """``L~ = L D`` (the filter without its running sums; ``self`` if it has none)."""
        if self.integrators is None:
            return self
        return PreviewFilter(self.lbar_tilde, self.preview)

    @property
    def Ts(self) -> float:
        """Sampling time [s]."""
        return self.lbar.Ts

    @property
    def shape(self) -> tuple[int, int]:
        """``(n_outputs, n_inputs)`` of ``L``."""
        return self.lbar.shape

    def freqresp(self, w) -> np.ndarray:
        """``L(e^{jw}) = e^{j w p} Lbar(e^{jw})``, shape ``(n_freq, n_out, n_in)``."""
        w = np.atleast_1d(np.asarray(w, dtype=float))
        H = self.lbar.freqresp(w)
        if self.preview == 0:
            return H
        return unit_points(self.preview * w)[:, None, None] * H

    def apply(self, e) -> np.ndarray:
        """Apply ``L`` to a finite trial signal, zero state, zero padding of the last ``p`` samples.

        Parameters
        ----------
        e : array_like, shape (N, n_in)

        Returns
        -------
        ndarray, shape (N, n_out)
        """
        e = check_signal(e, self.lbar.n_inputs, "signal")
        y = self.lbar.simulate(e)
        p = self.preview
        if p == 0:
            return y
        out = np.zeros_like(y)
        if p < y.shape[0]:
            out[: y.shape[0] - p] = y[p:]
        return out

    def causal_product(self, model) -> StateSpaceModel:
        """``Lbar M`` as one causal model, in factored form ``Lbar~ (D^-1 M)`` for ``L = L~ D^-1``.

        For an integrating loop's filter the running sums ``D^-1`` meet the zeros of ``M`` at
        ``z = 1`` (``M = SP`` of the same loop): the product is formed from ``D^-1 M``
        (:func:`mimoilc.core.integrators.deflate`, exact), so it is stable, with no pole at
        ``z = 1`` cancelled only in exact arithmetic. Without running sums, or when a row of
        ``M`` does not vanish at ``z = 1``, it is ``Lbar @ M``.

        Parameters
        ----------
        model : model, shape (n_in, k)

        Returns
        -------
        StateSpaceModel, shape (n_out, k)

        Examples
        --------
        >>> from mimoilc.core.integrators import IntegratorFactor, deflate
        >>> sp = StateSpaceModel.from_zpk([1.0], [0.5], 1.0, 1e-3)       # (z - 1) / (z - 0.5)
        >>> tilde = PreviewFilter(StateSpaceModel.gain(0.5, 1e-3), 0)
        >>> L = PreviewFilter.with_integrators(tilde, IntegratorFactor((1,), Ts=1e-3))
        >>> bool(L.lbar.is_stable()), bool(L.causal_product(sp).is_stable())
        (False, True)
        """
        model = as_model(model)
        if self.integrators is not None:
            tilde = deflate(model, self.integrators)
            if tilde is not None:
                return self.lbar_tilde @ tilde
        return self.lbar @ model

    def is_stable(self) -> bool:
        """True if ``Lbar`` has all poles strictly inside the unit circle."""
        return self.lbar.is_stable()

    def to_npz_dict(self) -> dict:
        """Fields ``A, B, C, D, Ts, preview`` of the saved-filter file format."""
        return dict(A=self.lbar.A, B=self.lbar.B, C=self.lbar.C, D=self.lbar.D,
                    Ts=self.Ts, preview=self.preview)

    @staticmethod
    def diagonal(filters: list[PreviewFilter]) -> PreviewFilter:
        """Block-diagonal ``diag(L_1, ..., L_k)`` with a common preview ``max p_i``.

        A loop with smaller preview ``p_i`` gets ``z^-(p - p_i)`` appended to its ``Lbar_i``, so
        ``L`` is unchanged as a non-causal operator (apart from the zero padding at the tail).
        """
        if not filters:
            raise ShapeError("no filters to combine")
        if any(f.integrators is not None for f in filters):  # diag(L~_i) diag(D_i)^-1
            factor = IntegratorFactor.join(
                f.integrators if f.integrators is not None
                else IntegratorFactor((0,) * f.shape[1], f.Ts) for f in filters)
            return PreviewFilter.with_integrators(
                PreviewFilter.diagonal([f.tilde for f in filters]), factor)
        p = max(f.preview for f in filters)
        ts = filters[0].Ts
        blocks = []
        for f in filters:
            lb = f.lbar
            if f.preview < p:
                lb = StateSpaceModel.delay(p - f.preview, lb.n_outputs, ts) @ lb
            blocks.append(lb)
        out = blocks[0]
        for b in blocks[1:]:
            out = out.append(b)
        return PreviewFilter(out, p)
