"""The source's numerical example end to end (the source's Figures 2 and 3; tutorial: Studies).

Designs, each with trial 0 at ``f = 0`` on ``G`` itself (``S = I``):

* multi-loop ZPETC with ``Q = I``: meets E6, fails E3, diverges;
* multi-loop ZPETC, robust: ``Q = q I``, ``q`` a zero-phase 2nd-order Butterworth whose cut-off
  is the highest for which E8 holds (derived here; the published value is shown beside it);
* MIMO ZPETC (E10) with ``Q = q^2 I``, cut-off the highest for which E3 holds;
* H-infinity with preview (E11) with the same ``Q`` as the MIMO ZPETC design, for comparison;
* beyond the source, MIMO ZMETC (:mod:`mimoilc.zmetc`) with its own ``Q = q^2 I``.

Every tuned cut-off is then checked on finite trials: E3 is the long-trial limit, and a learning
filter with a large high-frequency gain (the MIMO ZPETC filter here: ``|1 - phi|`` reaches about
420 at Nyquist for the zero at 1.1025) can make the lifted trial map diverge through its
start-of-trial modes although E3 holds. The cut-off is lowered until the lifted map for
``N = FINITE_N`` has spectral radius below ``1 - FINITE_MARGIN``, shown by dense eigenvalues with
their accuracy, the map's structure or a proved bound (each design's ``finite_trial_radius_check``
and ``finite_trial_basis`` say which); both cut-offs are reported. Both orders of the zero-phase
passes are tried
(forward-backward ``T^T T`` and backward-forward ``T T^T``: the same ``|Q|``); for the MIMO ZPETC
and H-infinity filters the backward-forward order keeps nearly the whole E3 cut-off.

The H-infinity design is checked with MIMO ZPETC's ``Q`` as it is (not tuned): its finite-trial
map at ``N = FINITE_N`` has norm about ``1.2e5``, in its last samples (``sigma_max(L)`` reaches
``3.4e6`` at 1.82 rad/sample, where ``Q`` is small on long trials) and a dense radius of about 0.106 whose accuracy (about ``2e4``,
eigenvector condition ``2e12``) decides nothing; the Stein certificate is tried then and finds
none: any ``P`` with ``P - M^T P M > 0`` has condition at least ``||M||^2 = 1.4e10``, and the
rounding of that check, about ``eps ||M||^4``, is far above its margin. So
``finite_trial_converges`` is ``None`` (not certified) and its basis says why.
"""

from __future__ import annotations

import numpy as np

from mimoilc.analysis import criteria as analysis
from mimoilc.analysis.qtuning import limit_for_finite_trials, tune_q
from mimoilc.analysis.trials import IlcProblem, run_trials
from mimoilc.core.result import jsonable
from mimoilc.errors import DesignError
from mimoilc.hinf.design import design_hinf
from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc
from mimoilc.inversion.zmetc import design_mimo_zmetc
from mimoilc.inversion.zpetc import design_multiloop_zpetc
from mimoilc.plots import plot_curves, plot_trial_norms
from mimoilc.studies.example7.model import PUBLISHED_CUTOFF, example7_plant, example7_reference
from mimoilc.studies.example7.norm_optimal import example7_norm_optimal
from mimoilc.studies.report import FINITE_N, RunOutputs, design_record

__all__ = ["run_example7"]

Q_ORDER = 2
#: Margin of the finite-trial (lifted, ``N = FINITE_N``) check of each tuned Q.
FINITE_MARGIN = 0.05


def _tune(g, L, criterion, w, squared=False, finite_trial=True):
    """Highest cut-off meeting the criterion, then lowered until the finite-trial map converges
    (without ``finite_trial``: the criterion's cut-off, not checked on a finite trial)."""
    t = tune_q(g, L, Q_ORDER, criterion=criterion, w=w, squared=squared)
    if not finite_trial:
        return t, t
    return t, limit_for_finite_trials(g, L, t, FINITE_N, margin=FINITE_MARGIN)


def _tuning_fields(freq, finite):
    """The criterion's own cut-off, before the finite-trial check lowered it."""
    return {"q_cutoff_e_criterion_rad_per_sample": float(freq.cutoff),
            "q_cutoff_e_criterion_hz": float(freq.cutoff_hz)}


def run_example7(out_dir=None, n_trials: int = 30, n_samples: int = 1000, progress=print,
                 norm_optimal: bool = True, finite_trial: bool = True) -> dict:
    """Run the example; write figures, data and ``summary.json`` to ``out_dir`` if given.

    With ``norm_optimal`` the designs are also compared with norm-optimal ILC
    (:mod:`mimoilc.studies.example7.norm_optimal`; summary key ``norm_optimal``, figures
    ``example7_no_*.png``).

    Parameters
    ----------
    out_dir : path or None
        Output folder; ``None`` writes nothing.
    n_trials : int
        Trials after trial 0.
    n_samples : int
        Samples per trial.
    progress : callable or None
        Receives one line per step.
    norm_optimal : bool
        Also run the norm-optimal comparison.
    finite_trial : bool
        Check every tuned cut-off on the lifted map of ``N = FINITE_N`` samples and lower it
        until that converges (most of the run time). ``False`` keeps the criterion's cut-offs
        (``finite_trial_n`` and ``finite_trial_spectral_radius`` are then ``None``).

    Returns
    -------
    dict
        The summary (also written as ``summary.json``).

    Examples
    --------
    A short run without the finite-trial check: the unstable transmission zero at ``z =
    1.1025`` (``ln z = 0.0311 pi``), multi-loop ZPETC with ``Q = I`` meeting E6 to rounding but
    failing E3 by a factor of ten, and the derived cut-offs in units of ``pi`` rad/sample (the
    README's "E-criterion cut-off" column):

    >>> import numpy as np
    >>> s = run_example7(n_trials=2, n_samples=200, progress=None, norm_optimal=False,
    ...                  finite_trial=False)
    >>> [round(re, 5) for re, im in s["unstable_zeros"]], round(s["unstable_zero_w_over_pi"][0], 4)
    ([1.1025], 0.0311)
    >>> d = s["designs"]["multiloop_q_identity"]
    >>> d["E6_max"] < 1e-12, d["criterion"], round(d["criterion_max"], 1), d["criterion_holds"]
    (True, 'E3', 10.2, False)
    >>> {k: round(d["q_cutoff_rad_per_sample"] / np.pi, 4) for k, d in s["designs"].items()
    ...  if d["q_cutoff_rad_per_sample"] is not None}
    {'multiloop_robust': 0.0469, 'mimo_zpetc': 0.0545, 'mimo_zmetc': 0.0417, 'mimo_hinf_same_q': 0.0545}
    """
    say = progress or (lambda s: None)
    g = example7_plant()
    zu = g.unstable_zeros()
    w = analysis.default_grid(6000)
    r = example7_reference(n_samples)
    prob = IlcProblem(g, r)
    summary = {
        "Ts": g.Ts,
        "N": n_samples,
        "n_trials": n_trials,
        "unstable_zeros": [[float(z.real), float(z.imag)] for z in zu],
        "unstable_zero_w_over_pi": [float(np.abs(np.log(z)) / np.pi) for z in zu],
        "zeros_of_elements": {f"G{i + 1}{j + 1}": [[float(z.real), float(z.imag)] for z in
                                                   g.subsystem(i, j).zeros()]
                              for i in range(2) for j in range(2)},
        "published_q_cutoff_rad_per_sample": PUBLISHED_CUTOFF,
        "designs": {},
    }
    say(f"Example 7: unstable transmission zero(s) {np.round(zu, 5)} "
        f"(w = {summary['unstable_zero_w_over_pi'][0]:.4f} pi rad/sample), none in any element")

    ml = design_multiloop_zpetc(g)
    L_ml = ml.filter
    c6 = analysis.e6(g, L_ml, None, w)
    c3 = analysis.e3(g, L_ml, None, w)
    h = run_trials(prob, L_ml, None, n_trials)
    summary["designs"]["multiloop_q_identity"] = design_record(
        L_ml, None, c3, h, fixed_point_model=g, w=w, extra={"E6_max": c6.max}).as_dict()
    say(f"multi-loop ZPETC, Q = I: {c6.describe()}; {c3.describe()}; {h.message}")

    t8_freq, t8 = _tune(g, L_ml, "E8", w, finite_trial=finite_trial)
    q8 = t8.filter
    c8 = analysis.e3(g, L_ml, q8, w)
    h8 = run_trials(prob, L_ml, q8, n_trials)
    no_designs = {"multiloop_robust": (L_ml, q8, h8)}  # for the norm-optimal comparison
    summary["designs"]["multiloop_robust"] = design_record(
        L_ml, q8, c8, h8, finite_n=t8.finite_n, finite_spectral_radius=t8.finite_spectral_radius,
        finite_check=t8.finite_check, finite_radius_below=t8.finite_radius_below,
        fixed_point_model=g, w=w, lifted_problem=prob,
        published={"q_cutoff_rad_per_sample": PUBLISHED_CUTOFF},
        extra=_tuning_fields(t8_freq, t8)).as_dict()
    say(f"multi-loop robust: E8 cut-off {t8_freq.cutoff / np.pi:.4f} pi rad/sample, after the "
        f"finite-trial check {t8.cutoff / np.pi:.4f} pi (published: "
        f"{PUBLISHED_CUTOFF / np.pi:.2f} pi); {c8.describe()}; {h8.message}")

    Gw = g.freqresp(w)  # once: every mismatch curve below is sigma_max(I - L(w) G(w))

    def mismatch(L):
        return analysis.sigma_max(np.eye(2) - L.freqresp(w) @ Gw)

    def record(name, label, L, Q, crit, hist, extra, finite):
        summary["designs"][name] = design_record(
            L, Q, crit, hist, fixed_point_model=g, w=w, lifted_problem=prob, extra=extra,
            **finite).as_dict()
        curves[label] = mismatch(L)
        norms[label + ", Q = q^2 I"] = hist.error_norm

    curves = {"multi-loop ZPETC": mismatch(L_ml)}
    norms = {"multi-loop, Q = I": h.error_norm, "multi-loop, robust (E8)": h8.error_norm}

    # MIMO ZPETC (E10) and, beyond the source, MIMO ZMETC (|1 - psi| <= 2 at all frequencies):
    # Q = q^2 I with the highest E3 cut-off that also passes the finite-trial check
    qm = None
    for name, label, design in (("mimo_zpetc", "MIMO ZPETC (E10)", design_mimo_zpetc),
                                ("mimo_zmetc", "MIMO ZMETC (beyond the source)",
                                 design_mimo_zmetc)):
        L_m = design(g).filter
        t_freq, t = _tune(g, L_m, "E3", w, squared=True, finite_trial=finite_trial)
        cm = analysis.e3(g, L_m, t.filter, w)
        hm = run_trials(prob, L_m, t.filter, n_trials)
        record(name, label, L_m, t.filter, cm, hm, _tuning_fields(t_freq, t),
               {"finite_n": t.finite_n, "finite_spectral_radius": t.finite_spectral_radius,
                "finite_check": t.finite_check, "finite_radius_below": t.finite_radius_below})
        qm = t.filter if qm is None else qm  # the H-infinity comparison uses ZPETC's Q
        if name == "mimo_zpetc":
            no_designs[name] = (L_m, t.filter, hm)
        say(f"{label}: Q = q^2, E3 cut-off {t_freq.cutoff / np.pi:.4f} pi rad/sample, after "
            f"the finite-trial check {t.cutoff / np.pi:.4f} pi; {cm.describe()}; {hm.message}")

    # H-infinity with preview (E11), with the MIMO ZPETC design's Q
    preview = max(1, summary["designs"]["mimo_zpetc"]["preview"])
    try:
        hd = design_hinf(g, preview, qm)
    except DesignError as exc:  # reported, not hidden: the comparison is then missing
        summary["designs"]["mimo_hinf_same_q"] = {"error": str(exc), "preview": preview}
        say(f"H-inf (same Q, preview {preview}) failed: {exc}")
    else:
        ch = analysis.e3(g, hd.filter, qm, w)
        hh = run_trials(prob, hd.filter, qm, n_trials)
        no_designs["mimo_hinf_same_q"] = (hd.filter, qm, hh)
        record("mimo_hinf_same_q", f"H-inf, preview {preview} (E11)", hd.filter, qm, ch, hh,
               {"gamma": float(hd.gamma), "achieved_norm": float(hd.achieved_norm)},
               {"finite_model": g if finite_trial else None})
        say(f"H-inf (same Q, preview {preview}): gamma {hd.gamma:.4g}; {ch.describe()}; "
            f"{hh.message}")

    out = RunOutputs(out_dir, say) if out_dir is not None else None
    if norm_optimal:
        no = example7_norm_optimal(prob, g, w, no_designs, n_trials, out, say)
        summary["norm_optimal"] = jsonable({k: v for k, v in no.items() if k != "table_markdown"})
    if out is not None:
        wz = float(np.abs(np.log(zu[0]))) if zu.size else None
        with out.path("fig2_sigma_I_minus_LG.png") as tmp:
            plot_curves(tmp, w / np.pi, curves,
                        xlabel="frequency w / pi [-]  (w in rad/sample)",
                        ylabel="sigma_max(I - L G) [-]",
                        title="Example 7: learning-filter mismatch", hline=1.0,
                        vlines=None if wz is None else {"unstable zero": wz / np.pi})
        with out.path("fig3_error_norms.png") as tmp:
            plot_trial_norms(tmp, norms, ylabel="||e_j||_2 = sigma_max(E_j) [-]",
                             title="Example 7: error norm over trials")
        with out.path("example7_data.npz") as tmp:
            np.savez(tmp, w=w, **{k.replace(" ", "_"): v for k, v in curves.items()})
        out.write_manifest(summary)
        say("wrote " + ", ".join(summary["outputs"]))
    return summary
