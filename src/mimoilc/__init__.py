"""mimoilc: multivariable iterative learning control in the frequency domain.

The API map (module -> what it exports); equation numbers refer to THEORY.md.
"""

from .analysis import (  # E3-E8
    CriterionResult,
    FixedPoint,
    LiftedConvergence,
    default_grid,
    e3,
    e6,
    e7,
    e8,
    fixed_points,
    lifted_convergence,
    sigma_max,
)
from .closedloop import ClosedLoop, closed_loop  # S, SP (E1)
from .errors import (  # typed errors
    ContinuousTimeError,
    DesignError,
    DivergenceError,
    FileFormatError,
    ImproperSystemError,
    MimoIlcError,
    NonFiniteError,
    NotSquareError,
    SamplingTimeError,
    ShapeError,
    UnstableSystemError,
)
from .filters import PreviewFilter, ZeroPhaseFilter  # L = z^p Lbar, Q = q_c~ q_c
from .frf import FRF  # frequency response data
from .hinf import HinfDesign, design_hinf  # E11, state space (SB10DD)
from .hinf_convex import design_hinf_convex  # E11, convex, also from FRF data
from .io import load_filter, load_plant, save_filter
from .lifted import lifted_model, lifted_operator, lifted_preview, lifted_zero_phase
from .mfd import RightMFD, right_mfd  # irreducible right MFD
from .mimo_zpetc import MimoZpetcDesign, design_mimo_zpetc  # E10
from .norms import NormResult, linf_norm  # verified L-infinity norms
from .polymatrix import ExactPolyMatrix, PolyMatrix  # polynomial matrices (E10)
from .qtuning import QTuning, limit_for_finite_trials, tune_q
from .smith import SmithForm, smith_form  # exact Smith form
from .systems import StateSpaceModel, as_model  # discrete models
from .trials import IlcProblem, TrialHistory, error_norm, run_trials  # E1, E2
from .zmetc import MimoZmetcDesign, ZmetcDesign, design_mimo_zmetc, design_zmetc  # ZMETC
from .zpetc import (  # E9
    MultiloopZpetcDesign,
    ZpetcDesign,
    design_multiloop_zpetc,
    design_zpetc,
)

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
    "load_filter", "load_plant", "save_filter",
]
