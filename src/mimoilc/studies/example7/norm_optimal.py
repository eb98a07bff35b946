"""Example 7: frequency-domain designs against norm-optimal ILC.

:func:`example7_norm_optimal` takes the study's problem and designs (``L``, ``Q`` and trial
history each) and returns the table of :mod:`mimoilc.studies.compare_norm_optimal`. Example 7
has no model error (the designs and the trials use the same ``G``), so robustness is E3 on ``G``
and the norm-optimal law keeps its default weights (``We = 1``, ``Wd = 0.1 ||G_j||_inf^2``,
``Wf = 0``). Its finite-trial finding (edge modes of the MIMO ZPETC filter that E3 cannot see)
is what the lifted cost handles by construction: the norm-optimal update is the exact minimiser
over the trial, edges included.

Stand-alone::

    python -m mimoilc.studies.example7.norm_optimal --out DIR [--trials K]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from mimoilc._files import atomic_write_text
from mimoilc.analysis.noise import TrialNoise, white_noise
from mimoilc.core.result import jsonable
from mimoilc.studies.compare_norm_optimal import compare_with_norm_optimal, table_markdown

__all__ = ["example7_norm_optimal", "main"]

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
    """
    out = compare_with_norm_optimal(problem, g, w, g.freqresp(w), designs, n_trials,
                                    reference="mimo_zpetc", match=False, out_dir=out_dir,
                                    prefix="example7_", labels=LABELS,
                                    ylabels=("e_1 [-]", "e_2 [-]"), say=say, noise=NOISE)
    out["model_error"] = "none: Example 7 designs and runs on the same G (E3 on G)"
    out["table_markdown"] = table_markdown(out["table"])
    return out


def main(argv=None) -> int:
    """Stand-alone run: the Example 7 designs the comparison needs, then the comparison.

    Parameters
    ----------
    argv : list of str, optional
        ``--out DIR [--trials K]`` (default: the process arguments).

    Returns
    -------
    int
        Exit code.
    """
    from mimoilc.analysis import criteria as analysis
    from mimoilc.analysis.trials import IlcProblem, run_trials
    from mimoilc.hinf.design import design_hinf
    from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc
    from mimoilc.inversion.zpetc import design_multiloop_zpetc
    from mimoilc.studies.example7.model import example7_plant, example7_reference
    from mimoilc.studies.example7.study import _tune

    ap = argparse.ArgumentParser(prog="python -m mimoilc.studies.example7.norm_optimal",
                                 description="Example 7: frequency-domain vs norm-optimal ILC")
    ap.add_argument("--out", required=True, type=Path, metavar="DIR")
    ap.add_argument("--trials", type=int, default=30)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    g = example7_plant()
    w = analysis.default_grid(6000)
    prob = IlcProblem(g, example7_reference(1000))
    designs = {}
    L_ml = design_multiloop_zpetc(g).filter
    _, t8 = _tune(g, L_ml, "E8", w)
    designs["multiloop_robust"] = (L_ml, t8.filter, run_trials(prob, L_ml, t8.filter,
                                                               args.trials))
    mz = design_mimo_zpetc(g)
    _, t = _tune(g, mz.filter, "E3", w, squared=True)
    designs["mimo_zpetc"] = (mz.filter, t.filter, run_trials(prob, mz.filter, t.filter,
                                                             args.trials))
    hd = design_hinf(g, max(1, mz.filter.preview), t.filter)
    designs["mimo_hinf_same_q"] = (hd.filter, t.filter, run_trials(prob, hd.filter, t.filter,
                                                                   args.trials))
    res = example7_norm_optimal(prob, g, w, designs, args.trials, args.out)
    atomic_write_text(args.out / "example7_norm_optimal.json",
                      json.dumps(jsonable({k: v for k, v in res.items()
                                           if k != "table_markdown"}), indent=1,
                                 allow_nan=False))
    atomic_write_text(args.out / "example7_norm_optimal.md", res["table_markdown"] + "\n")
    print(res["table_markdown"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
