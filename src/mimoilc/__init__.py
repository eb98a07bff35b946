"""mimoilc: multivariable iterative learning control in the frequency domain.

The API map (subpackage.module -> what it exports); equation numbers E1..E11 refer to the
theory pages of the documentation. Layers, lowest first: ``errors`` -> ``core`` -> ``analysis``
-> ``inversion``, ``hinf`` -> ``design``, ``io`` -> ``studies`` -> ``cli``.
"""

from mimoilc.analysis.criteria import (  # E3-E8
    CriterionResult,
    FixedPoint,
    LiftedConvergence,
    e3,
    e6,
    e7,
    e8,
    fixed_points,
    lifted_convergence,
)
from mimoilc.analysis.lifted import lifted_model, lifted_operator, lifted_preview, lifted_zero_phase
from mimoilc.analysis.norms import NormResult, linf_norm  # verified L-infinity norms
from mimoilc.analysis.qtuning import QTuning, limit_for_finite_trials, tune_q
from mimoilc.analysis.robust import check_frfs, robust_criterion, tune_q_worst  # data_std box
from mimoilc.analysis.trials import IlcProblem, TrialHistory, error_norm, run_trials  # E1, E2
from mimoilc.core.closedloop import ClosedLoop, closed_loop  # S, SP (E1)
from mimoilc.core.filters import PreviewFilter, ZeroPhaseFilter  # L = z^p Lbar, Q = q_c~ q_c
from mimoilc.core.frf import FRF  # frequency response data
from mimoilc.core.linalg import default_grid, sigma_max  # shared numerics
from mimoilc.core.systems import StateSpaceModel, as_model  # discrete models
from mimoilc.errors import (  # typed errors
    ContinuousTimeError,
    DesignError,
    DivergenceError,
    FileFormatError,
    ImproperSystemError,
    MimoIlcError,
    NonFiniteError,
    NotSquareError,
    OptionError,
    ResourceError,
    SamplingTimeError,
    ShapeError,
    UnstableSystemError,
)
from mimoilc.hinf.convex import design_hinf_convex  # E11, convex, also from FRF data
from mimoilc.hinf.design import HinfDesign, design_hinf  # E11, state space (SB10DD)
from mimoilc.ident import (  # measured FRFs: excitation, estimation, files, fit
    estimate_frf,
    fit_frf,
    multisine,
    write_frf,
)
from mimoilc.inversion.mfd import RightMFD, right_mfd  # irreducible right MFD
from mimoilc.inversion.mimo_zpetc import MimoZpetcDesign, design_mimo_zpetc  # E10
from mimoilc.inversion.polymatrix import ExactPolyMatrix, PolyMatrix  # polynomial matrices (E10)
from mimoilc.inversion.smith import SmithForm, smith_form  # exact Smith form
from mimoilc.inversion.zmetc import (  # ZMETC
    MimoZmetcDesign,
    ZmetcDesign,
    design_mimo_zmetc,
    design_zmetc,
)
from mimoilc.inversion.zpetc import (  # E9
    MultiloopZpetcDesign,
    ZpetcDesign,
    design_multiloop_zpetc,
    design_zpetc,
)
from mimoilc.io import load_filter, load_plant, read_frf, save_filter
from mimoilc.learning import (  # learning-law files, campaigns on the machine
    Campaign,
    CampaignHistory,
    CampaignStatus,
    LtiLaw,
    load_law,
    save_law,
)
from mimoilc.methods import available_methods, design  # one design entry point

__version__ = "0.1.0"

__all__ = [
    "ContinuousTimeError", "DesignError", "DivergenceError", "FileFormatError",
    "ImproperSystemError", "MimoIlcError", "NonFiniteError", "NotSquareError",
    "SamplingTimeError", "ShapeError", "UnstableSystemError",
    "StateSpaceModel", "as_model", "FRF", "PreviewFilter", "ZeroPhaseFilter",
    "ClosedLoop", "closed_loop", "IlcProblem", "TrialHistory", "run_trials", "error_norm",
    "CriterionResult", "FixedPoint", "LiftedConvergence", "default_grid", "e3", "e6", "e7",
    "e8", "fixed_points", "lifted_convergence", "sigma_max",
    "lifted_model", "lifted_operator", "lifted_preview", "lifted_zero_phase",
    "MultiloopZpetcDesign", "ZpetcDesign", "design_multiloop_zpetc", "design_zpetc",
    "QTuning", "tune_q", "limit_for_finite_trials",
    "ExactPolyMatrix", "PolyMatrix", "RightMFD", "right_mfd", "SmithForm", "smith_form",
    "MimoZpetcDesign", "design_mimo_zpetc",
    "MimoZmetcDesign", "ZmetcDesign", "design_mimo_zmetc", "design_zmetc", "NormResult", "linf_norm",
    "HinfDesign", "design_hinf", "design_hinf_convex",
    "load_filter", "load_plant", "save_filter", "design", "available_methods",
    "OptionError", "ResourceError",
    "LtiLaw", "load_law", "save_law",
    "Campaign", "CampaignHistory", "CampaignStatus",
    "multisine", "estimate_frf", "read_frf", "write_frf", "fit_frf",
    "robust_criterion", "check_frfs", "tune_q_worst",
]
