"""Realisation of the Smith-form learning filters ``L = P(z) / (z^K s(z)) = z^preview Lbar`` (E10).

Two routes (:func:`realise_filter` chooses and says which in the design's ``realisation``):

- *balanced* (the default with ``minimal=True``): the exact rational ``Lbar`` balanced and
  truncated in extended precision (:func:`mimoilc.inversion.balanced.realise_balanced`): the
  states with Hankel singular values below ``1e-7`` (else ``1e-10``, ``1e-13``) of the largest
  dropped, ``|A| <= 1``, ``B`` and ``C`` of the size of the square roots of the Hankel singular
  values;
- *shift register* (:func:`realise`, :func:`finish`): an FIR shift register on ``P`` in series
  with first/second-order sections of the rounded roots of ``s``, optionally reduced by TB01PD.
  Kept as the fallback and for ``minimal=False``.

The balanced route is kept only if it does what balanced truncation promises: against
``P / (z^n0 s)`` evaluated in ball arithmetic (:func:`mimoilc.inversion.balanced.exact_response`)
on a check grid (129 points plus the angles of the roots of ``s``), its largest error is within
the truncation bound ``2 sum HSV_truncated`` plus :data:`CHECK_RTOL` of ``max|Lbar|``; and when
the truncation bound itself exceeds :data:`CHECK_RTOL` (states of the exact filter were really
dropped), the bound is at most :data:`TRUNCATION_RTOL` of ``max|Lbar|`` and the model is no
further from the exact filter than the shift register is (largest error and error relative to
the response at each frequency). Else the next level of :data:`HSV_TOLS` (more states), else the
shift register. On the printer the balanced ``Lbar`` (20 states, the ``1e-7`` level) is closer to
the exact filter than the shift register (58 states): ``1.7e-8`` against ``8.5e-8`` of
``max|Lbar|``, ``4.4e-7`` against ``4e-6`` relative to the response at each frequency.
"""

from __future__ import annotations

import numpy as np

from mimoilc.core.filters import PreviewFilter
from mimoilc.core.systems import StateSpaceModel
from mimoilc.core.threads import one_blas_thread
from mimoilc.errors import DesignError
from mimoilc.inversion.balanced import check_grid, exact_response, realise_balanced
from mimoilc.inversion.polymatrix import ExactPolyMatrix, poly_to_float
from mimoilc.inversion.smith import poly_roots

__all__ = ["realise", "finish", "realise_filter", "response_errors", "HSV_TOLS",
           "TRUNCATION_RTOL", "CHECK_RTOL"]

#: Relative Hankel-singular-value levels tried in turn by the balanced route.
HSV_TOLS = (1e-7, 1e-10, 1e-13)

#: Largest accepted truncation bound ``2 sum HSV_truncated``, relative to ``max|Lbar|`` on the
#: check grid.
TRUNCATION_RTOL = 1e-6

#: Largest accepted excess of the balanced model's error over its truncation bound, relative to
#: ``max|Lbar|`` (anything more means the extended-precision computation went wrong).
CHECK_RTOL = 1e-10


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


def _direct_response(m: StateSpaceModel, w: np.ndarray) -> np.ndarray:
    """``C (zI - A)^-1 B + D`` by one LU solve per frequency (the check's own evaluation)."""
    z = np.exp(1j * w)
    if m.n_states == 0:
        return np.broadcast_to(m.D, (w.size,) + m.D.shape).astype(complex)
    X = np.linalg.solve(z[:, None, None] * np.eye(m.n_states) - m.A, m.B.astype(complex))
    return m.C @ X + m.D


def response_errors(resp: np.ndarray, ref: np.ndarray) -> tuple:
    """``(max|resp - ref| / max|ref|, max_w sigma(resp - ref) / sigma(ref))`` on one grid.

    Parameters
    ----------
    resp, ref : ndarray of complex, shape (n_freq, q, p)
        A realisation's response and the reference.

    Returns
    -------
    tuple of float
        The error relative to the largest response and the largest error relative to the
        response at the same frequency (``sigma`` the largest singular value).

    Examples
    --------
    >>> import numpy as np
    >>> ref = np.array([[[1.0]], [[0.01]]])
    >>> [float(round(e, 12)) for e in response_errors(ref + 1e-6, ref)]
    [1e-06, 0.0001]
    """
    diff = resp - ref
    scale = max(float(np.max(np.abs(ref))), np.finfo(float).tiny)
    big = np.linalg.norm(ref, ord=2, axis=(1, 2))
    small = np.linalg.norm(diff, ord=2, axis=(1, 2))
    pointwise = small / np.maximum(big, np.finfo(float).tiny)
    return float(np.max(np.abs(diff)) / scale), float(np.max(pointwise))


def realise_filter(P_exact: ExactPolyMatrix, s_poly, K: int, Ts: float, dps: int,
                   minimal: bool) -> tuple:
    """``L = P / (z^K s) = z^preview Lbar``, realised by the balanced route or the shift register.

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
        Decimal digits of the root isolation of ``s`` (shift-register route).
    minimal : bool
        Try the balanced route (then TB01PD on the shift register); ``False``: the shift
        register, not reduced.

    Returns
    -------
    filt : PreviewFilter
        ``z^preview Lbar``, checked stable (:func:`finish`).
    preview : int
        [samples].
    realisation : str
        Which route was used, the state count, the error against the exact ``P / (z^n0 s)`` on
        the check grid and (balanced) the truncation bound; for a fallback, why.

    Raises
    ------
    DesignError
        ``Lbar`` has a pole on or outside the unit circle.

    Examples
    --------
    >>> from flint import fmpq_poly
    >>> P = ExactPolyMatrix.from_rows([[fmpq_poly([0, 0, 1])]])  # z^2 / (2 z - 1)
    >>> filt, preview, how = realise_filter(P, fmpq_poly([-1, 2]), 0, 1.0, 30, True)
    >>> preview, filt.lbar.n_states, how.split(":")[0]
    (1, 1, 'balanced (modal Gramians, 192 bits)')
    """
    full, preview = realise(P_exact, s_poly, K, Ts, dps)
    if not minimal:
        return finish(full, preview, False), preview, f"shift register: {full.n_states} states"
    with one_blas_thread():  # small dense algebra: one thread
        return _realise_checked(P_exact, s_poly, K, Ts, full, preview)


def _realise_checked(P_exact, s_poly, K: int, Ts: float, full: StateSpaceModel,
                     preview: int) -> tuple:
    """The balanced route, checked against the exact response; else the shift register."""
    n0 = K + preview
    w = check_grid(s_poly)
    ref = exact_response(P_exact, s_poly, n0, w)
    scale = max(float(np.max(np.abs(ref))), np.finfo(float).tiny)
    why = ""
    try:
        models, hsv, route = realise_balanced(P_exact, s_poly, n0, Ts, hsv_tols=HSV_TOLS)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:  # fall back, say why
        models, hsv, route, why = [], np.zeros(0), "", f"{type(exc).__name__}: {exc}"
    e_old = None  # the shift register's error, computed only when a truncation needs it
    for bal in models:
        if bal.n_states >= full.n_states or not bal.is_stable():
            continue
        bound = 2.0 * float(np.sum(hsv[bal.n_states:])) if hsv.size else 0.0
        e_new = response_errors(_direct_response(bal, w), ref)
        ok = e_new[0] * scale <= bound + CHECK_RTOL * scale  # what balanced truncation promises
        if ok and bound > CHECK_RTOL * scale:  # a real truncation: no worse than the old route
            if e_old is None:
                e_old = response_errors(_direct_response(full, w), ref)
            ok = bound <= TRUNCATION_RTOL * scale and all(
                en <= max(eo, CHECK_RTOL) for en, eo in zip(e_new, e_old))
        if ok:
            how = (f"balanced ({route} Gramians, 192 bits): {bal.n_states} of {hsv.size} states "
                   f"(shift register {full.n_states}); error vs exact {e_new[0]:.2g} of max|Lbar| "
                   f"(pointwise {e_new[1]:.2g}), truncation bound {bound / scale:.2g}"
                   + ("" if e_old is None else
                      f"; shift register {e_old[0]:.2g} (pointwise {e_old[1]:.2g})"))
            return finish(bal, preview, False), preview, how
        why = why or (f"balanced {bal.n_states} states missed the check: error {e_new[0]:.2g}, "
                      f"truncation bound {bound / scale:.2g} of max|Lbar|")
    filt = finish(full, preview, True)
    e_old = response_errors(_direct_response(filt.lbar, w), ref)
    why = why or ("balanced route unavailable (extended-precision Gramians failed)" if route
                  else "balanced route unavailable")
    return filt, preview, (f"shift register, TB01PD: {filt.lbar.n_states} states; error vs exact "
                           f"{e_old[0]:.2g} (pointwise {e_old[1]:.2g}); {why}")
