"""Frequency-domain ILC designs against norm-optimal ILC on a study's problem (shared by the
printer and Example 7 comparisons).

For each design the table reports, from trials on the study's (true) loop:

* ``asymptotic_error_norm``: ``||e||_2 = sigma_max(E)`` of the last trial;
* ``trials_to_2x_asymptote``: the first trial whose error norm is within twice that;
* ``e3_on_check``: E3, ``sup_w sigma_max(A(w))`` of the trial map against the response the study
  checks robustness on (the printer: the measured FRF of the true plant; Example 7: ``G``
  itself). For norm-optimal ILC the long-trial map is ``A = I - M^-1 (SP^^H We SP + Wf)`` with
  ``M = SP^^H We SP^ + Wd + Wf`` (``SP^`` the design model, ``SP`` the checked response);
* ``update_time_ms``: median wall time of one update ``f_j -> f_{j+1}`` for the trial length;
* ``edge_rms_ratio_start``, ``edge_rms_ratio_end``: RMS of the last trial's error over the first
  and the last ``EDGE_FRACTION`` of the samples, divided by its RMS over the whole trial;
* with a noise model (:class:`~mimoilc.analysis.noise.TrialNoise`): the predicted stationary
  noise floor of the true error on the true loop (``noise_rms_floor`` per channel, against
  ``noise_rms_no_learning``), the largest amplification ``tr Phi_e / tr Phi_d`` and the bands
  where it exceeds 2 (:func:`mimoilc.analysis.noise.stationary_floor`; for norm-optimal ILC the
  long-trial maps ``A = I - M^-1 (SP^^H We SP + Wf)``, ``B = M^-1 SP^^H We``).

Matched robustness: when the checked response differs from the design model, the norm-optimal
law keeps the default change weight (``0.1 ||We^{1/2} SP^_j||_inf^2``) and gets the smallest
input weight ``Wf`` (a multiple of the same scale, found by bisection in log scale) for which its
E3 on the checked response is not above the reference design's E3; ``Wf = 0`` if that already
holds. Without model error (``match=False``) the default weights are used.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from mimoilc._files import atomic_path
from mimoilc.analysis.noise import lti_maps, stationary_floor
from mimoilc.analysis.trials import ilc_update, run_trials
from mimoilc.core.linalg import sigma_max
from mimoilc.learning.norm_optimal import NormOptimalLaw
from mimoilc.learning.norm_optimal_design import (
    DEFAULT_CHANGE_RATIO,
    change_weight_basis,
    frequency_contraction,
)
from mimoilc.plots import plot_curves, plot_signals, plot_trial_norms

__all__ = ["compare_with_norm_optimal", "norm_optimal_e3", "EDGE_FRACTION"]

EDGE_FRACTION = 0.05


def norm_optimal_e3(G_model: np.ndarray, G_check: np.ndarray, we, wd, wf) -> np.ndarray:
    """``sigma_max(I - M^-1 (SP^^H We SP + Wf))`` per frequency (long-trial map, see module).

    Parameters
    ----------
    G_model : ndarray, shape (n_freq, p, q)
        Design model ``SP^``.
    G_check : ndarray, shape (n_freq, p, q)
        The response checked (true plant's FRF, or ``SP^`` itself).
    we, wd, wf : ndarray
        Diagonals of ``We`` (p), ``Wd`` (q), ``Wf`` (q).

    Returns
    -------
    ndarray, shape (n_freq,)

    Examples
    --------
    A unit gain checked on itself with ``We = Wd = 1``, ``Wf = 0``: ``1 - 1 / 2 = 0.5``:

    >>> import numpy as np
    >>> G = np.ones((3, 1, 1), dtype=complex)
    >>> one, zero = np.array([1.0]), np.array([0.0])
    >>> norm_optimal_e3(G, G, one, one, zero)
    array([0.5, 0.5, 0.5])
    """
    GH = np.conj(np.swapaxes(G_model, 1, 2)) * we[None, None, :]
    M = GH @ G_model + np.diag(wd + wf)[None]
    q = G_model.shape[2]
    A = np.eye(q)[None] - np.linalg.solve(M, GH @ G_check + np.diag(wf)[None])
    return sigma_max(A)


def _match_wf(G_model, G_check, we, wd, basis, target):
    zero = np.zeros_like(wd)
    if norm_optimal_e3(G_model, G_check, we, wd, zero).max() <= target:
        return zero
    lo, hi = -8.0, 2.0  # log10 of Wf / basis
    if norm_optimal_e3(G_model, G_check, we, wd, 10 ** hi * basis).max() > target:
        return None
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if norm_optimal_e3(G_model, G_check, we, wd, 10 ** mid * basis).max() <= target:
            hi = mid
        else:
            lo = mid
    return 10 ** hi * basis


def _metrics(h, n_samples) -> dict:
    en = np.asarray(h.error_norm, float)
    last = h.errors[-1]
    k = max(1, int(round(EDGE_FRACTION * n_samples)))
    rms = np.sqrt(np.mean(last ** 2))
    reach = np.flatnonzero(en <= 2 * en[-1])
    return {"asymptotic_error_norm": float(en[-1]),
            "trials_to_2x_asymptote": int(reach[0]) if reach.size else None,
            "diverged_at_trial": h.diverged_at_trial,
            "edge_rms_ratio_start": float(np.sqrt(np.mean(last[:k] ** 2)) / rms) if rms else None,
            "edge_rms_ratio_end": float(np.sqrt(np.mean(last[-k:] ** 2)) / rms) if rms else None}


def _floor(sp, A, B, noise, w) -> dict:
    fl = stationary_floor(sp, A, B, noise, w)
    d = fl.as_dict()
    bands = d["amplified_bands_hz"]
    return {"noise_rms_floor": fl.rms_true.tolist(),
            "noise_rms_no_learning": fl.rms_no_learning.tolist(),
            "noise_max_amplification": d["max_amplification"],
            "noise_max_amplification_hz": d["max_amplification_hz"],
            "noise_amplified_bands_hz": bands[:6] + ([("...", len(bands))] if len(bands) > 6
                                                     else []),
            "noise_floor_stationary": d["stationary"]}


class _Folder:
    """A plain output folder with the ``path(name)`` interface of the studies' ``RunOutputs``."""

    def __init__(self, out_dir) -> None:
        from pathlib import Path

        self.dir = Path(out_dir)
        self.dir.mkdir(parents=True, exist_ok=True)

    def path(self, name: str):
        return atomic_path(self.dir / name)


def _time_update(fn, n_rep=5) -> float:
    ts = []
    for _ in range(n_rep):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1e3 * float(np.median(ts))


def compare_with_norm_optimal(problem, sp_model, w: np.ndarray, G_check: np.ndarray,
                              designs: dict[str, tuple], n_trials: int, *,
                              reference: str, match: bool, out_dir=None, prefix: str = "",
                              labels: dict | None = None, ylabels=(), say=print,
                              noise=None) -> dict:
    """Norm-optimal ILC beside the study's frequency-domain designs (see module docstring).

    Parameters
    ----------
    problem : IlcProblem
        The study's (true) loop and reference; trials run on it.
    sp_model : StateSpaceModel
        The design model ``SP^``.
    w : ndarray, shape (n_freq,)
        Frequencies [rad/sample] of ``G_check``.
    G_check : ndarray, shape (n_freq, p, q)
        The response robustness is checked on (measured FRF of the true plant, or ``SP^``).
    designs : dict
        ``name -> (L, Q, TrialHistory)`` of the study's designs (trials already run).
    n_trials : int
        Trials after trial 0 for the norm-optimal run.
    reference : str
        Name of the design whose E3 sets the matched robustness.
    match : bool
        Match robustness (model error present) or use the default weights.
    out_dir : path or RunOutputs, optional
        Folder (or a study's :class:`~mimoilc.studies.report.RunOutputs`, which records the
        files in its manifest) for the figures (``prefix`` + ``no_*.png``); ``None``: none.
    prefix : str
        File name prefix of the figures.
    labels : dict, optional
        Display names of the designs.
    ylabels : sequence of str
        Channel labels with units for the signal figure.
    say : callable
    noise : TrialNoise, optional
        Trial-varying noise for the predicted error floor of each design.

    Returns
    -------
    dict
        ``table`` (one row per design, norm-optimal last), ``norm_optimal`` (weights, E3,
        predicted contraction), ``figures`` (file names).

    Examples
    --------
    Example 7 (no model error, so the default weights): norm-optimal ILC's long-trial E3 is
    0.4439 (the README's), equal to its slowest predicted contraction per trial, and after 10
    trials its error is below that of the robust multi-loop design it is compared with:

    >>> import numpy as np
    >>> import mimoilc as mi
    >>> from mimoilc.studies.example7 import example7_plant, example7_reference
    >>> g = example7_plant()
    >>> problem = mi.IlcProblem(g, example7_reference(200))
    >>> w = np.linspace(0, np.pi, 1000)
    >>> L = mi.design_multiloop_zpetc(g).filter
    >>> Q = mi.tune_q(g, L, 2, criterion="E8", w=w).filter
    >>> hist = mi.run_trials(problem, L, Q, 10)
    >>> out = compare_with_norm_optimal(problem, g, w, g.freqresp(w), {"ml": (L, Q, hist)}, 10,
    ...                                 reference="ml", match=False, say=lambda line: None)
    >>> ml, no = out["table"]
    >>> no["design"], round(no["e3_on_check"], 4)
    ('norm-optimal', 0.4439)
    >>> round(out["norm_optimal"]["predicted_contraction_slowest"], 4), ml["e3_on_check"] < 1
    (0.4439, True)
    >>> no["asymptotic_error_norm"] < ml["asymptotic_error_norm"], out["figures"]
    (True, [])
    """
    labels = dict(labels or {})
    N = problem.n_samples
    Gm = sp_model.freqresp(w)
    rows, e3s = {}, {}
    rng = np.random.default_rng(0)
    f_t, e_t = rng.standard_normal((N, sp_model.n_inputs)), rng.standard_normal((N, sp_model.n_outputs))
    for name, (L, Q, h) in designs.items():
        A = np.eye(Gm.shape[2])[None] - L.freqresp(w) @ G_check
        if Q is not None:
            A = Q.freqresp(w) @ A
        e3s[name] = sigma_max(A)
        rows[name] = {"design": labels.get(name, name), "e3_on_check": float(e3s[name].max()),
                      **_metrics(h, N),
                      "update_time_ms": _time_update(lambda L=L, Q=Q: ilc_update(f_t, e_t, L, Q))}
    we = np.ones(sp_model.n_outputs)
    basis = change_weight_basis(sp_model, we)
    wd = DEFAULT_CHANGE_RATIO * basis
    target = rows[reference]["e3_on_check"]
    wf = _match_wf(Gm, G_check, we, wd, basis, target) if match else np.zeros_like(wd)
    note = ""
    if wf is None:
        wf = np.zeros_like(wd)
        note = f"no input weight up to 100 x the gain scale matches {reference}'s E3"
    law = NormOptimalLaw(sp_model, N, we, wd, wf)
    t = time.perf_counter()
    law.riccati  # noqa: B018 - the gains, once per law
    t_gains = time.perf_counter() - t
    h = run_trials(problem, law, None, n_trials)
    e3_no = norm_optimal_e3(Gm, G_check, we, wd, wf)
    _, c = frequency_contraction(sp_model, we, wd, wf, w)
    rows["norm_optimal"] = {"design": labels.get("norm_optimal", "norm-optimal"),
                            "e3_on_check": float(e3_no.max()), **_metrics(h, N),
                            "update_time_ms": _time_update(lambda: law.update(f_t, e_t, 0))}
    if noise is not None:
        Gt = problem.sp.freqresp(w)
        for name, (L, Q, _) in designs.items():
            rows[name].update(_floor(problem.sp, *lti_maps(problem.sp, L, Q, w), noise, w))
        GH = np.conj(np.swapaxes(Gm, 1, 2)) * we[None, None, :]
        M = GH @ Gm + np.diag(wd + wf)[None]
        A = np.eye(Gm.shape[2])[None] - np.linalg.solve(M, GH @ Gt + np.diag(wf)[None])
        rows["norm_optimal"].update(_floor(problem.sp, A, np.linalg.solve(M, GH), noise, w))
    info = {"weight_error": we, "weight_change": wd, "weight_input": wf,
            "matched_to": reference if match else None, "target_e3": target if match else None,
            "gains_time_ms": 1e3 * t_gains, "n_tail": law.riccati.n_tail,
            "predicted_contraction_slowest": float(c.max()),
            "predicted_contraction_fastest": float(c.min()), "note": note,
            "message": h.message}
    say(f"norm-optimal: Wd {np.round(wd, 12).tolist()}, Wf {np.round(wf, 12).tolist()}, "
        f"E3 on the check {e3_no.max():.7g} (target {target:.7g}); {h.message}")
    figures = []
    if out_dir is not None:
        writer = out_dir if hasattr(out_dir, "path") else _Folder(out_dir)
        hz = w / (2 * np.pi * problem.Ts)
        norms = {labels.get(k, k): v[2].error_norm for k, v in designs.items()}
        norms[rows["norm_optimal"]["design"]] = h.error_norm
        name = f"{prefix}no_error_norms.png"
        with writer.path(name) as tmp:
            plot_trial_norms(tmp, norms, ylabel="||e_j||_2 = sigma_max(E_j)",
                             title="Error norm over trials: frequency-domain vs norm-optimal")
        figures.append(name)
        curves = {labels.get(k, k): v for k, v in e3s.items()}
        curves[rows["norm_optimal"]["design"]] = e3_no
        name = f"{prefix}no_e3_on_check.png"
        with writer.path(name) as tmp:
            plot_curves(tmp, hz, curves, ylabel="sigma_max of the long-trial map [-]",
                        title="E3 against the robustness check response", hline=1.0,
                        ylim=(1e-4, 10.0))
        figures.append(name)
        tt = np.arange(N) * problem.Ts
        sig = {labels.get(k, k): v[2].errors[-1] for k, v in designs.items()
               if v[2].diverged_at_trial is None}
        sig[rows["norm_optimal"]["design"]] = h.errors[-1]
        name = f"{prefix}no_last_trial_errors.png"
        with writer.path(name) as tmp:
            plot_signals(tmp, tt, sig, ylabels=tuple(ylabels),
                         title="Last trial's error (edges: first and last samples)")
        figures.append(name)
    return {"table": list(rows.values()), "norm_optimal": info, "figures": figures}


def table_markdown(table: list[dict[str, Any]]) -> str:
    """The comparison table as Markdown (the README's format)."""
    head = ("| design | E3 on check | asympt. ||e||_2 | trials to 2x | update [ms] | "
            "edge RMS start/end |")
    lines = [head, "|---|---|---|---|---|---|"]
    for r in table:
        reach = "-" if r["trials_to_2x_asymptote"] is None else str(r["trials_to_2x_asymptote"])
        es, ee = r["edge_rms_ratio_start"], r["edge_rms_ratio_end"]
        lines.append(f"| {r['design']} | {r['e3_on_check']:.7g} | "
                     f"{r['asymptotic_error_norm']:.4g} | {reach} | "
                     f"{r['update_time_ms']:.3g} | "
                     f"{'-' if es is None else f'{es:.3g}'} / {'-' if ee is None else f'{ee:.3g}'} |")
    return "\n".join(lines)
