"""The printer study's figures (the source's Figures 6-11), given to a renderer as soon as their
data is known.

Three groups, by what they need: :func:`setup_figures` (the plant's FRF and models, the
references: right after the set-up), :func:`comparison_figures` (MIMO ZPETC against H-infinity
with the same ``Q``: once both are designed) and :func:`trial_figures` (error norms and errors
of every design: after the last one's trials). A
:class:`~mimoilc.studies._render.FigureRenderer` draws them in a worker process while the
study computes the next design; :data:`FIGURES` is the order they are listed in the outputs.
"""

from __future__ import annotations

import numpy as np

from mimoilc.analysis import criteria as analysis
from mimoilc.plots import plot_bode, plot_curves, plot_signals, plot_trial_norms
from mimoilc.studies.printer.model import INPUT_NAMES, OUTPUT_NAMES

__all__ = ["FIGURES", "LABELS", "TRIAL_SHOWN", "setup_figures", "comparison_figures",
           "trial_figures"]

#: The figures' file names, in the order the study lists them (those drawn).
FIGURES = ("fig6_bode_frf_P_Phat.png", "fig7_bode_Linv_vs_SPhat.png", "fig8_references.png",
           "fig9_error_norms.png", "fig10_errors_trial12.png",
           "fig10b_errors_trial12_diverging.png", "fig11_zpetc_vs_hinf_same_q.png")
#: The trial whose errors Figure 10 shows.
TRIAL_SHOWN = 12
#: The designs' legend labels.
LABELS = {"multiloop_ignoring": "multi-loop, Q = I (E6)",
          "multiloop_robust": "multi-loop, robust (E8)",
          "mimo_zpetc": "MIMO ZPETC (E10)", "mimo_hinf": "MIMO H-inf (E11)",
          "mimo_hinf_comp": "MIMO H-inf, ZPETC's Q"}


def _hz(su) -> np.ndarray:
    return su.w / (2 * np.pi * su.Ts)


def setup_figures(fig, su) -> list[str]:
    """Figures 6 (FRF, true plant and design model) and 8 (references).

    Parameters
    ----------
    fig : FigureRenderer
        Draws them (:meth:`~mimoilc.studies._render.FigureRenderer.draw`).
    su : PrinterSetup
        The study's set-up.

    Returns
    -------
    list of str
        The file names given to ``fig``.

    Examples
    --------
    A stand-in for the renderer that names what it is given, and a first-order stand-in for
    the printer's set-up:

    >>> import types
    >>> import numpy as np
    >>> import mimoilc as mi
    >>> class Names:
    ...     def draw(self, name, plot, *args, **kwargs):
    ...         print(name, plot.__name__)
    >>> sp = mi.StateSpaceModel([[0.5]], [[1.0]], [[0.5]], [[0.0]], 1e-3)
    >>> w = np.linspace(0.01, np.pi, 20)
    >>> su = types.SimpleNamespace(w=w, Ts=1e-3, P=sp, P_model=sp, reference=np.ones((50, 1)),
    ...                            frf_P=mi.FRF(w, sp.freqresp(w), 1e-3))
    >>> setup_figures(Names(), su)
    fig6_bode_frf_P_Phat.png plot_bode
    fig8_references.png plot_signals
    ['fig6_bode_frf_P_Phat.png', 'fig8_references.png']
    """
    w = su.w
    fig.draw(FIGURES[0], plot_bode, _hz(su), {
        "FRF measurement": su.frf_P.data, "P (true)": su.P.freqresp(w),
        "P^ (design model)": su.P_model.freqresp(w)},
        in_names=INPUT_NAMES, out_names=OUTPUT_NAMES, mag_unit="[output/input]",
        title="Printer: FRF, true plant P and design model P^")
    t = np.arange(su.reference.shape[0]) * su.Ts
    fig.draw(FIGURES[2], plot_signals, t, {"reference": su.reference},
             ylabels=("x [m]", "phi [rad]"), title="Fourth-order references")
    return [FIGURES[0], FIGURES[2]]


def comparison_figures(fig, su, filters: dict, hinf_comp_e3) -> list[str]:
    """Figures 7 (inverse learning filters against ``SP^``) and 11 (E3 of ZPETC and H-inf).

    Parameters
    ----------
    fig : FigureRenderer
    su : PrinterSetup
    filters : dict
        ``name -> (L, Q)``, at least ``mimo_zpetc`` and ``mimo_hinf_comp``.
    hinf_comp_e3 : CriterionResult
        E3 of ``mimo_hinf_comp`` on the measured FRF, as its design step computed it (reused,
        not recomputed).

    Returns
    -------
    list of str

    Examples
    --------
    With a first-order stand-in for the printer (an exact inverse in both places):

    >>> import types
    >>> import numpy as np
    >>> import mimoilc as mi
    >>> class Names:
    ...     def draw(self, name, plot, *args, **kwargs):
    ...         print(name, plot.__name__)
    >>> sp = mi.StateSpaceModel([[0.5]], [[1.0]], [[0.5]], [[0.0]], 1e-3)
    >>> L = mi.design(sp, "multiloop-zpetc").filter
    >>> w = np.linspace(0.01, np.pi, 20)
    >>> frf = mi.FRF(w, sp.freqresp(w), 1e-3)
    >>> su = types.SimpleNamespace(w=w, Ts=1e-3, sp_model=sp, frf_SP=frf)
    >>> comparison_figures(Names(), su, {"mimo_zpetc": (L, None), "mimo_hinf_comp": (L, None)},
    ...                    mi.e3(frf, L))
    fig7_bode_Linv_vs_SPhat.png plot_bode
    fig11_zpetc_vs_hinf_same_q.png plot_curves
    ['fig7_bode_Linv_vs_SPhat.png', 'fig11_zpetc_vs_hinf_same_q.png']
    """
    w = su.w
    resp = {"SP^ (design model)": su.sp_model.freqresp(w)}
    for name, label in (("mimo_zpetc", "L^-1, MIMO ZPETC"), ("mimo_hinf_comp", "L^-1, H-inf")):
        resp[label] = np.linalg.inv(filters[name][0].freqresp(w))
    fig.draw(FIGURES[1], plot_bode, _hz(su), resp,
             in_names=tuple("f" + n[1:] for n in INPUT_NAMES),
             out_names=OUTPUT_NAMES, mag_unit="[output/input]",
             title="Inverse learning filters against SP^")
    # MIMO ZPETC's own criterion comes from the Q tuning; E3 on the FRF is recomputed (6 ms)
    curves = {LABELS["mimo_zpetc"]: analysis.e3(su.frf_SP, *filters["mimo_zpetc"]).values,
              LABELS["mimo_hinf_comp"]: hinf_comp_e3.values}
    fig.draw(FIGURES[6], plot_curves, _hz(su), curves,
             ylabel="sigma_max(Q (I - L SP)) [-] on the FRF",
             title="ZPETC against H-inf with the same Q (E3)", hline=1.0, ylim=(1e-8, 10.0))
    return [FIGURES[1], FIGURES[6]]


def trial_figures(fig, su, hists: dict) -> list[str]:
    """Figures 9 (error norm over trials) and 10 (errors of trial :data:`TRIAL_SHOWN`).

    The designs that diverged get their own Figure 10b.

    Parameters
    ----------
    fig : FigureRenderer
    su : PrinterSetup
    hists : dict
        ``name -> TrialHistory`` of every design, in the study's order.

    Returns
    -------
    list of str

    Examples
    --------
    >>> import types
    >>> import numpy as np
    >>> import mimoilc as mi
    >>> class Names:
    ...     def draw(self, name, plot, *args, **kwargs):
    ...         print(name, plot.__name__)
    >>> sp = mi.StateSpaceModel([[0.5]], [[1.0]], [[0.5]], [[0.0]], 1e-3)
    >>> L = mi.design(sp, "multiloop-zpetc").filter
    >>> r = np.sin(np.linspace(0.0, np.pi, 50))[:, None]
    >>> hists = {"mimo_zpetc": mi.run_trials(mi.IlcProblem(sp, r), L, None, 13)}
    >>> trial_figures(Names(), types.SimpleNamespace(reference=r, Ts=1e-3), hists)
    fig9_error_norms.png plot_trial_norms
    fig10_errors_trial12.png plot_signals
    ['fig9_error_norms.png', 'fig10_errors_trial12.png']
    """
    names = []
    fig.draw(FIGURES[3], plot_trial_norms,
             {LABELS[k]: [float(x) for x in h.error_norm] for k, h in hists.items()},
             ylabel="||e_j||_2 = sigma_max(E_j) [m, rad]",
             title="Error norm over trials (true plant)")
    names.append(FIGURES[3])
    t = np.arange(su.reference.shape[0]) * su.Ts
    shown, wild = {}, {}
    for k, h in hists.items():
        if h.n_trials > TRIAL_SHOWN:
            (wild if h.first_trial_above(1.0) is not None else shown)[LABELS[k]] = \
                h.errors[TRIAL_SHOWN]
    if shown:
        fig.draw(FIGURES[4], plot_signals, t, shown, ylabels=("e_x [m]", "e_phi [rad]"),
                 title=f"Errors of trial {TRIAL_SHOWN} (converging designs)")
        names.append(FIGURES[4])
    if wild:
        fig.draw(FIGURES[5], plot_signals, t, wild, ylabels=("e_x [m]", "e_phi [rad]"),
                 title=f"Errors of trial {TRIAL_SHOWN} (diverging design)")
        names.append(FIGURES[5])
    return names
