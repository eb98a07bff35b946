"""Example 7: frequency-domain designs against norm-optimal ILC.

:func:`example7_norm_optimal` takes the study's problem and designs (``L``, ``Q`` and trial
history each) and returns the table of :mod:`mimoilc.studies.compare_norm_optimal`. Example 7
has no model error (the designs and the trials use the same ``G``), so robustness is E3 on ``G``
and the norm-optimal law keeps its default weights (``We = 1``, ``Wd = 0.1 ||G_j||_inf^2``,
``Wf = 0``). Its finite-trial finding (edge modes of the MIMO ZPETC filter that E3 cannot see)
is what the lifted cost handles by construction: the norm-optimal update is the exact minimiser
over the trial, edges included. ``mimoilc example7 --out DIR`` runs it (summary key
``norm_optimal``).
"""

from __future__ import annotations

from mimoilc.analysis.noise import TrialNoise, white_noise
from mimoilc.studies.compare_norm_optimal import compare_with_norm_optimal, table_markdown

__all__ = ["example7_norm_optimal"]

#: Noise of the error-floor report: white measurement noise and a white trial-varying part of
#: the error, 1e-3 each (the reference moves by 1).
NOISE = TrialNoise(white_noise(1e-3, 2), white_noise(1e-3, 2), seed=0)

LABELS = {"multiloop_robust": "multi-loop ZPETC, robust (E8)", "mimo_zpetc": "MIMO ZPETC (E10)",
          "mimo_hinf_same_q": "H-inf, ZPETC's Q (E11)", "norm_optimal": "norm-optimal (default)"}


def example7_norm_optimal(problem, g, w, designs: dict, n_trials: int, out_dir=None,
                          say=print) -> dict:
    """The comparison on Example 7.

    Parameters
    ----------
    problem : IlcProblem
        The study's problem (``G``, its reference, ``S = I``).
    g : StateSpaceModel
        ``G`` (design model and plant).
    w : ndarray
        Frequency grid [rad/sample].
    designs : dict
        ``name -> (L, Q, TrialHistory)`` (at least ``mimo_zpetc``).
    n_trials : int
    out_dir : path or RunOutputs, optional
        Where the figures go (``example7_no_*.png``).
    say : callable

    Returns
    -------
    dict
        ``table``, ``norm_optimal``, ``figures``, ``table_markdown``.

    Examples
    --------
    Against MIMO ZPETC (``Q = q^2 I`` tuned to E3, applied backward then forward so that the
    finite trial converges): norm-optimal ILC ends lower, and what is left of its error sits at
    the trial's start, not at its end (the README's edge RMS columns):

    >>> import numpy as np
    >>> import mimoilc as mi
    >>> from mimoilc.studies.example7 import example7_plant, example7_reference
    >>> g = example7_plant()
    >>> problem = mi.IlcProblem(g, example7_reference(200))
    >>> w = np.linspace(0, np.pi, 1000)
    >>> L = mi.design_mimo_zpetc(g).filter
    >>> t = mi.tune_q(g, L, 2, criterion="E3", w=w, squared=True)
    >>> Q = t.filter.with_passes("backward-forward")
    >>> hist = mi.run_trials(problem, L, Q, 10)
    >>> out = example7_norm_optimal(problem, g, w, {"mimo_zpetc": (L, Q, hist)}, 10,
    ...                             say=lambda line: None)
    >>> out["model_error"]
    'none: Example 7 designs and runs on the same G (E3 on G)'
    >>> zp, no = out["table"]
    >>> zp["design"], zp["e3_on_check"] < 1, no["design"], round(no["e3_on_check"], 4)
    ('MIMO ZPETC (E10)', True, 'norm-optimal (default)', 0.4439)
    >>> no["asymptotic_error_norm"] < zp["asymptotic_error_norm"]
    True
    >>> no["edge_rms_ratio_start"] > 1 > no["edge_rms_ratio_end"]
    True
    """
    out = compare_with_norm_optimal(problem, g, w, g.freqresp(w), designs, n_trials,
                                    reference="mimo_zpetc", match=False, out_dir=out_dir,
                                    prefix="example7_", labels=LABELS,
                                    ylabels=("e_1 [-]", "e_2 [-]"), say=say, noise=NOISE)
    out["model_error"] = "none: Example 7 designs and runs on the same G (E3 on G)"
    out["table_markdown"] = table_markdown(out["table"])
    return out
