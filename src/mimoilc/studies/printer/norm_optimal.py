"""The printer surrogate: frequency-domain designs against norm-optimal ILC, and the textbook
MIMO ZPETC (per invariant factor) beside the default common-factor one.

:func:`printer_norm_optimal` takes what the printer study computed (its setup, each design's
``L``, ``Q`` and trial history) and returns the comparison table of
:mod:`mimoilc.studies.compare_norm_optimal` (robustness checked on the measured FRF of the true
plant, norm-optimal matched to the MIMO ZPETC design's E3) plus the per-factor ZPETC report.
``mimoilc printer --out DIR`` runs it (summary key ``norm_optimal``).

Per-factor ZPETC: ``design_mimo_zpetc(SP^, zero_phase="per-factor")``, ``Q`` by the study's rule
(highest Butterworth cut-off, orders 1-4, for which E3 holds on the FRF). On this ``SP^`` the
per-factor filter's error ``sigma_max(I - L SP)`` is multiplied by the conditioning of
``T = D_R V`` (about ``1e13`` with our least-degree ``U, V``; see
:mod:`mimoilc.inversion.mimo_zpetc`), so no Butterworth ``Q`` with its cut-off inside the FRF's
band meets E3 and the H-infinity comparison against it cannot be made with a learning filter:
the report says so with the numbers rather than inventing a percentage.
"""

from __future__ import annotations

import numpy as np

from mimoilc.analysis.noise import TrialNoise, white_noise
from mimoilc.analysis.trials import run_trials
from mimoilc.core.linalg import sigma_max
from mimoilc.errors import DesignError
from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc
from mimoilc.studies.compare_norm_optimal import compare_with_norm_optimal, table_markdown
from mimoilc.studies.printer.qrule import select_q

__all__ = ["printer_norm_optimal"]

#: Noise of the error-floor report: white measurement noise (encoder-like) and a white
#: trial-varying part of the error, 0.5 um / 0.1 urad each.
NOISE = TrialNoise(white_noise([5e-7, 1e-7], 2), white_noise([5e-7, 1e-7], 2), seed=0)

LABELS = {"multiloop_robust": "multi-loop ZPETC, robust (E8)", "mimo_zpetc": "MIMO ZPETC (E10)",
          "mimo_hinf_comp": "MIMO H-inf, ZPETC's Q", "mimo_hinf": "MIMO H-inf (E11)",
          "norm_optimal": "norm-optimal (matched E3)"}


def per_factor_zpetc_report(su, hinf_comp_norm: float | None, zpetc_norm: float | None) -> dict:
    """The textbook per-factor MIMO ZPETC on the printer: E3 without Q, the Q rule, H-inf vs it.

    Parameters
    ----------
    su : PrinterSetup
    hinf_comp_norm, zpetc_norm : float or None
        Asymptotic error norms of the study's H-infinity (ZPETC's Q) and common-factor ZPETC.
    """
    mz = design_mimo_zpetc(su.sp_model, zero_phase="per-factor")
    s = sigma_max(np.eye(2)[None] - mz.filter.freqresp(su.w) @ su.frf_SP.data)
    out = {"preview": int(mz.filter.preview), "n_states": int(mz.filter.lbar.n_states),
           "sigma_max_I_minus_L_SP_on_frf_median": float(np.median(s)),
           "sigma_max_I_minus_L_SP_on_frf_min": float(np.min(s))}
    try:
        t, _ = select_q(su.frf_SP, mz.filter, criterion="E3")
        out.update({"q_order": int(t.order), "q_cutoff_hz": float(t.cutoff_hz)})
        h = run_trials(su.problem, mz.filter, t.filter, 30)
        a = float(h.error_norm[-1])
        out["asymptotic_error_norm"] = a
        out["hinf_vs_per_factor_reduction_percent"] = None  # needs its own H-inf synthesis
    except DesignError as exc:
        out["q_rule"] = f"{exc} (on the measured FRF)"
        out["hinf_vs_per_factor_reduction_percent"] = None
    out["hinf_vs_common_factor_reduction_percent"] = (
        None if (hinf_comp_norm is None or zpetc_norm is None)
        else 100.0 * (1 - hinf_comp_norm / zpetc_norm))
    lowest_hz = float(np.min(su.w[su.w > 0])) / (2 * np.pi * su.sp_model.Ts)
    if "q_cutoff_hz" not in out:
        why = "no Q meets E3"
    elif out["q_cutoff_hz"] < lowest_hz:
        why = (f"the only Q meeting E3 has its cut-off at {out['q_cutoff_hz']:.3g} Hz, below the "
               f"FRF's lowest line ({lowest_hz:.3g} Hz), so it learns nothing there")
    else:
        why = f"the Q meeting E3 has its cut-off at {out['q_cutoff_hz']:.3g} Hz"
    out["source_12_percent_is_against"] = (
        "the per-factor (textbook) MIMO ZPETC, which the source built with sympy's U, V; with our "
        f"U, V that filter is unusable on this SP^ ({why}), so the 12 % cannot be "
        "reproduced against it here: our reproduction compares against the common-factor "
        "ZPETC (hinf_vs_common_factor_reduction_percent)")
    return out


def printer_norm_optimal(su, filters: dict, hists: dict, n_trials: int, out_dir=None,
                         say=print) -> dict:
    """The comparison on the printer from the study's results.

    Parameters
    ----------
    su : PrinterSetup
    filters : dict
        ``name -> (L, Q)`` of the study's designs (at least ``mimo_zpetc``).
    hists : dict
        ``name -> TrialHistory`` of the same designs on the true loop.
    n_trials : int
    out_dir : path or RunOutputs, optional
        Where the figures go (``printer_no_*.png``).
    say : callable

    Returns
    -------
    dict
        ``table``, ``norm_optimal``, ``figures``, ``per_factor_zpetc`` and ``table_markdown``.

    Examples
    --------
    With the study's MIMO ZPETC design only (two trials): matching its E3 on the measured FRF
    needs an input weight ``Wf > 0``, and MIMO ZPETC raises the noise floor 341-fold at 19.6 Hz
    (the README's numbers); the per-factor ZPETC report comes with the table:

    >>> import mimoilc as mi
    >>> from mimoilc.studies.printer.study import printer_setup, select_q
    >>> su = printer_setup()
    >>> L = mi.design_mimo_zpetc(su.sp_model).filter
    >>> Q = select_q(su.frf_SP, L, criterion="E3")[0].filter
    >>> hists = {"mimo_zpetc": mi.run_trials(su.problem, L, Q, 2)}
    >>> out = printer_norm_optimal(su, {"mimo_zpetc": (L, Q)}, hists, 2, say=lambda line: None)
    >>> zp, no = out["table"]
    >>> no["e3_on_check"] <= zp["e3_on_check"] < 1, bool(all(out["norm_optimal"]["weight_input"] > 0))
    (True, True)
    >>> round(zp["noise_max_amplification"]), round(zp["noise_max_amplification_hz"], 1)
    (341, 19.6)
    >>> sorted(out)
    ['figures', 'norm_optimal', 'per_factor_zpetc', 'table', 'table_markdown']
    """
    designs = {k: (*filters[k], hists[k]) for k in LABELS if k in filters and k in hists}
    out = compare_with_norm_optimal(
        su.problem, su.sp_model, su.w, su.frf_SP.data, designs, n_trials,
        reference="mimo_zpetc", match=True, out_dir=out_dir, prefix="printer_",
        labels=LABELS, ylabels=("e_x [m]", "e_phi [rad]"), say=say, noise=NOISE)
    norm = {r["design"]: r["asymptotic_error_norm"] for r in out["table"]}
    out["per_factor_zpetc"] = per_factor_zpetc_report(
        su, norm.get(LABELS["mimo_hinf_comp"]), norm.get(LABELS["mimo_zpetc"]))
    out["table_markdown"] = table_markdown(out["table"])
    return out
