"""Analysis: convergence criteria E3-E8, finite-trial (lifted) operators, norms, Q tuning, trials."""

from mimoilc.analysis.criteria import (
    CriterionResult,
    FixedPoint,
    LiftedConvergence,
    e3,
    e6,
    e7,
    e8,
    fixed_points,
    lifted_convergence,
    lifted_fixed_point,
)
from mimoilc.analysis.lifted import (
    lifted_model,
    lifted_operator,
    lifted_preview,
    lifted_zero_phase,
    toeplitz_from_markov,
)
from mimoilc.analysis.norms import NormResult, hamiltonian_check, linf_norm
from mimoilc.analysis.qtuning import QTuning, limit_for_finite_trials, tune_q
from mimoilc.analysis.trials import IlcProblem, TrialHistory, error_norm, run_trials

__all__ = [
    "CriterionResult", "FixedPoint", "LiftedConvergence", "e3", "e6", "e7", "e8",
    "fixed_points", "lifted_convergence", "lifted_fixed_point", "lifted_model",
    "lifted_operator", "lifted_preview", "lifted_zero_phase", "toeplitz_from_markov",
    "NormResult", "hamiltonian_check", "linf_norm", "QTuning", "limit_for_finite_trials",
    "tune_q", "IlcProblem", "TrialHistory", "error_norm", "run_trials",
]
