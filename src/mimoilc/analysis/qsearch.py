"""The cut-off search of :func:`mimoilc.analysis.qtuning.limit_for_finite_trials`: spectral
radii of the finite-trial map ``Q_N (I - L_N SP_N)`` (E2) for candidate cut-offs, by dense
eigenvalues, by Arnoldi estimates that only guide, and by proofs
(:mod:`mimoilc.analysis.radius`).
"""

from __future__ import annotations

import contextlib
import sys

import numpy as np

from mimoilc import _validate
from mimoilc.analysis.lifted import lifted_model, lifted_preview, lifted_zero_phase
from mimoilc.analysis.radius import dense_map, dense_radius_facts, stein_certificate
from mimoilc.analysis.trialmap import TrialMap
from mimoilc.core.filters import ZeroPhaseFilter
from mimoilc.errors import DesignError, ResourceError

__all__: list[str] = []  # private helpers of mimoilc.analysis.qtuning

#: Largest ``N q`` of a dense check (the value of
#: :data:`mimoilc.analysis.criteria.MAX_DENSE_LIFTED_ORDER`, passed in by the caller).
_DENSE_DEFAULT = 4000

#: ``N q`` up to which dense eigenvalues are tried before the Stein certificate (CPU time on
#: an Example 7 candidate, one BLAS thread: 0.33 s against 0.41 s at ``N q = 400``, equal at
#: 600, 1.95 s against 0.88 s at 800).
DENSE_FIRST = 600


def _make(order, wc, n, Ts, squared, passes="forward-backward"):
    return ZeroPhaseFilter.butterworth(order, wc, n, Ts, passes, squared)


def _bisect(rho, tuning, n_samples, n_bisect, bound):
    """The halving-then-bisection search with ``rho(wc) -> (Q, spectral radius)``.

    Returns ``(Q, rho, wc, hi, tuned_kept)``: ``hi`` is the last failing cut-off above ``wc``
    (``None`` when the tuned cut-off is kept).
    """
    qf, r = rho(tuning.cutoff)
    if r < bound:
        return qf, r, tuning.cutoff, None, True
    hi, lo = tuning.cutoff, tuning.cutoff
    while True:
        lo = lo / 2
        if lo < tuning.cutoff / 1000:
            raise _nothing_converges(n_samples, bound, lo, r, tuning.cutoff)
        ql, rl = rho(lo)
        if rl < bound:
            break
        hi = lo
    return _narrow(rho, (ql, rl, lo), hi, n_bisect, bound)


def _narrow(rho, best, hi, steps, bound):
    """``steps`` geometric bisections between the proved ``best = (Q, rho, wc)`` and the
    failing ``hi``; returns what :func:`_bisect` returns, with ``tuned_kept`` false."""
    lo = best[2]
    for _ in range(steps):
        mid = np.sqrt(lo * hi)
        qm, rm = rho(mid)
        if rm < bound:
            lo, best = mid, (qm, rm, mid)
        else:
            hi = mid
    return best[0], best[1], best[2], hi, False


def _nothing_converges(n_samples, bound, lo, r, cutoff):
    return DesignError(
        f"the finite-trial map (N = {n_samples}) is not shown to converge with spectral "
        f"radius below {bound:.7g} for any cut-off down to {lo:.3g} rad/sample "
        + (f"(spectral radius {r:.4g} at {cutoff:.4g})" if np.isfinite(r) else
           "(no proof found: no dense eigenvalues at this size, and neither the norm "
           "bound nor a Stein certificate shows it)"))


def _step_down(rho, wc, tuning, n_samples, n_bisect, bound):
    """Below a cut-off ``wc`` that was not proved: the next lower proved cut-off.

    Steps down by the factors ``2^(-2^(k - n_bisect))``, ``k = 0, 1, ...`` (the first is the
    bisection's resolution) until ``rho`` proves one, then bisects between it and the last
    step that failed down to that resolution. Returns what :func:`_bisect` returns, with
    ``tuned_kept`` false.
    """
    hi, k = wc, 0
    while True:
        lo = wc * 2.0 ** (-(2.0 ** (k - n_bisect)))
        if lo < tuning.cutoff / 1000:
            raise _nothing_converges(n_samples, bound, lo, np.inf, tuning.cutoff)
        ql, rl = rho(lo)
        if rl < bound:
            break
        hi, k = lo, k + 1
    # the bracket [lo, hi] spans 2^(2^(k - 1 - n_bisect))
    return _narrow(rho, (ql, rl, lo), hi, max(k - 1, 0), bound)


class _FiniteTrialSearch:
    """Spectral radii of ``Q_N (I - L_N SP_N)`` for candidate cut-offs, both pass orders.

    ``exact``: dense eigenvalues (``I - L_N SP_N`` formed once), ``O((N q)^3)`` per call.
    ``fast``: Arnoldi estimates on the ``O(N)`` operator (:mod:`mimoilc.analysis.trialmap`, the
    Markov parameters of ``Lbar SP`` computed once), which prove nothing. :meth:`prove`: a
    proof that a ``Q`` converges (norm bound, Stein certificate, dense eigenvalues where
    allowed); :meth:`verify` proves the fast search's outcome, :meth:`certified` decides a
    candidate by proofs only. ``facts[id(Q)]`` is ``(finite_check, radius_below)``.
    """

    def __init__(self, model, L, tuning, n_samples, passes, bound, tick, *,
                 dense_limit=_DENSE_DEFAULT, guided_from=200):
        self.model, self.L, self.N, self.passes, self.bound = model, L, n_samples, passes, bound
        self.order, self.squared = tuning.order, tuning.squared
        self.q, self.Ts = tuning.filter.n_channels, tuning.filter.Ts
        self.tick = tick
        n = n_samples * self.q
        try:
            _validate.require_memory(6.0 * 8 * n * n, "the dense finite-trial check")
            self.dense_ok = n <= dense_limit
        except ResourceError:
            self.dense_ok = False
        self.exact_mode = self.dense_ok and n <= guided_from
        self._A = None
        self._base = None
        self.facts = {}
        self._estimates = {}
        self._bounds = {}
        self._keep = []  # every filter keyed by id() above, kept alive

    def _filters(self, wc):
        return [(x, _make(self.order, wc, self.q, self.Ts, self.squared, x)) for x in self.passes]

    @staticmethod
    def _pick(rs):
        best = None  # the better pass order, the first listed (forward-backward) on a tie
        for qf, r in rs:
            if best is None or r < best[1] - 1e-12:
                best = (qf, r)
        return best

    def _map(self, qf):
        if self._base is None:
            self._base = TrialMap(self.model, self.L, None, self.N)
        return self._base.with_q(qf)

    def _estimate(self, qf):
        tm = self._map(qf)
        r = tm.spectral_radius_estimate(1e-8, max_restarts=3)
        if r is None:  # clustered top eigenvalues: seek six at once
            r = tm.spectral_radius_estimate(1e-8, k=6)
        if r is None and self._norm_bound(qf) < self.bound:
            r = self._norm_bound(qf)  # no estimate, but the certified bound decides it
        # still unknown: counts as failing, so the search goes lower; proofs accept a cut-off
        r = np.inf if r is None else float(r)
        self._estimates[id(qf)] = r
        self._keep.append(qf)  # its id stays its own (no reuse by a later filter)
        return r

    def _norm_bound(self, qf):
        """The certified norm bound of a ``Q``'s map (either pass order; computed once)."""
        if id(qf) not in self._bounds:
            self._bounds[id(qf)] = self._map(qf).norm_bound()
            self._keep.append(qf)
        return self._bounds[id(qf)]

    def fast(self, wc):
        out = [(qf, self._estimate(qf)) for _, qf in self._filters(wc)]
        self.tick()
        return self._pick(out)

    def prove(self, qf, dense=True):
        """Spectral radius of a ``Q`` shown to converge (``< bound``), or ``None``.

        The norm bound first; then, where the estimate is below the bound, the Stein
        certificate and (with ``dense``, where allowed) the dense eigenvalues, the cheaper
        first (dense up to ``N q =`` :data:`DENSE_FIRST`).
        """
        est = self._estimate_of(qf)
        nb = self._norm_bound(qf)
        if nb < self.bound:
            self.facts[id(qf)] = ("bound", float(nb))
            return float(min(est, nb))
        if not est < self.bound:  # the estimate says no: a proof is not sought (a cut-off
            return None           # may be lost, never claimed)
        proofs = [self._stein, self._dense] if self.dense_ok and dense else [self._stein]
        if self.N * self.q <= DENSE_FIRST:
            proofs.reverse()
        for proof in proofs:
            r = proof(qf, est)
            if r is not None:
                return r
        return None

    def _stein(self, qf, est):
        if stein_certificate(self._map(qf), self.bound) is not None:
            self.facts[id(qf)] = ("bound", float(self.bound))
            return est
        return None

    def _dense(self, qf, est):
        f = dense_radius_facts(dense_map(self._map(qf)), self.q,  # decides with its accuracy
                               level=self.bound)
        if f["check"] == "structure" and f["spectral_radius"] < self.bound:
            self.facts[id(qf)] = ("structure", None)
            return f["spectral_radius"]
        if f["below"] is not None and f["below"] <= self.bound:
            self.facts[id(qf)] = ("dense", f["below"])
            return f["spectral_radius"]
        return None

    def certified(self, wc):
        """The first pass order (by the estimates, the lower first) whose ``Q`` is proved,
        with its radius, else ``(Q, inf)``. Dense eigenvalues only for the first (the other's
        estimate is not lower: a cut-off may be lost this way, none is claimed)."""
        qfs = sorted((qf for _, qf in self._filters(wc)), key=self._estimate_of)
        for i, qf in enumerate(qfs):
            r = self.prove(qf, dense=i == 0)
            if r is not None:
                self.tick()
                return qf, r
        self.tick()
        return qfs[0], np.inf

    def _estimate_of(self, qf):
        est = self._estimates.get(id(qf))
        return self._estimate(qf) if est is None else est

    def verify(self, found):
        """``(Q, spectral radius)`` at the fast search's cut-off, proved to converge (the
        estimates' pass order first, the only one tried with dense eigenvalues), or ``None``
        when no proof is found."""
        qf0, _, wc, _, _ = found
        order = [qf0] + [qf for _, qf in self._filters(wc) if qf.passes != qf0.passes]
        for qf in order:
            r = self.prove(qf, dense=qf is qf0)
            if r is not None:
                return qf, r
        return None

    def _exact_one(self, qf):
        if self._A is None:
            self._A = (np.eye(self.N * self.q)
                       - lifted_preview(self.L, self.N) @ lifted_model(self.model, self.N))
        M = lifted_zero_phase(qf, self.N) @ self._A
        return float(np.max(np.abs(np.linalg.eigvals(M))))

    def exact(self, wc):
        best = self._pick([(qf, self._exact_one(qf)) for _, qf in self._filters(wc)])
        self.tick()
        return best


@contextlib.contextmanager
def _progress(desc):
    """A tqdm counter on stderr when it is a terminal (else nothing); yields ``tick()``."""
    if not sys.stderr.isatty():
        yield lambda: None
        return
    from tqdm import tqdm  # a slow import (~40 ms): only when a bar is drawn

    bar = tqdm(desc=desc, unit="cut-off", file=sys.stderr, leave=False)
    try:
        yield bar.update
    finally:
        bar.close()
