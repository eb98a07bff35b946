"""mimoilc: multivariable iterative learning control in the frequency domain.

The API map (subpackage.module -> what it exports); equation numbers E1..E11 refer to the
theory pages of the documentation. Layers, lowest first: ``errors`` -> ``core`` -> ``analysis``
-> ``inversion``, ``hinf`` -> ``design``, ``io`` -> ``studies`` -> ``cli``.

The names are loaded on first use (PEP 562 module ``__getattr__``): ``import mimoilc`` is quick
and imports neither numpy nor scipy, so that the ``mimoilc`` command can answer Ctrl-C during
its start-up with one line. ``from mimoilc import design``, ``mimoilc.design``, ``dir(mimoilc)``
and ``__all__`` see every name as before.
"""

from __future__ import annotations

import importlib

from mimoilc.errors import (  # typed errors (light: no numpy), loaded at once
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

__version__ = "0.1.0"

#: The API map: module -> the public names it gives ``mimoilc`` (imported on first access).
API_MAP: dict[str, tuple[str, ...]] = {
    "mimoilc.analysis.criteria": (  # E3-E8
        "CriterionResult", "FixedPoint", "LiftedConvergence", "e3", "e6", "e7", "e8",
        "fixed_points", "lifted_convergence",
    ),
    "mimoilc.analysis.lifted": (
        "lifted_model", "lifted_operator", "lifted_preview", "lifted_zero_phase",
    ),
    "mimoilc.analysis.norms": ("NormResult", "linf_norm"),  # verified L-infinity norms
    "mimoilc.analysis.qtuning": ("QTuning", "limit_for_finite_trials", "tune_q"),
    "mimoilc.analysis.robust": ("check_frfs", "robust_criterion", "tune_q_worst"),  # data_std box
    "mimoilc.analysis.trials": (  # E1, E2
        "IlcProblem", "TrialHistory", "error_norm", "run_trials",
    ),
    "mimoilc.core.closedloop": ("ClosedLoop", "closed_loop"),  # S, SP (E1)
    "mimoilc.core.filters": ("PreviewFilter", "ZeroPhaseFilter"),  # L = z^p Lbar, Q = q_c~ q_c
    "mimoilc.core.frf": ("FRF",),  # frequency response data
    "mimoilc.core.linalg": ("default_grid", "sigma_max"),  # shared numerics
    "mimoilc.core.systems": ("StateSpaceModel", "as_model"),  # discrete models
    "mimoilc.hinf.convex": ("design_hinf_convex",),  # E11, convex, also from FRF data
    "mimoilc.hinf.design": ("HinfDesign", "design_hinf"),  # E11, state space (SB10DD)
    "mimoilc.ident": (  # measured FRFs: excitation, estimation, files, fit
        "estimate_frf", "fit_frf", "multisine", "write_frf",
    ),
    "mimoilc.inversion.mfd": ("RightMFD", "right_mfd"),  # irreducible right MFD
    "mimoilc.inversion.mimo_zpetc": ("MimoZpetcDesign", "design_mimo_zpetc"),  # E10
    "mimoilc.inversion.polymatrix": (  # polynomial matrices (E10)
        "ExactPolyMatrix", "PolyMatrix",
    ),
    "mimoilc.inversion.smith": ("SmithForm", "smith_form"),  # exact Smith form
    "mimoilc.inversion.zmetc": (  # ZMETC
        "MimoZmetcDesign", "ZmetcDesign", "design_mimo_zmetc", "design_zmetc",
    ),
    "mimoilc.inversion.zpetc": (  # E9
        "MultiloopZpetcDesign", "ZpetcDesign", "design_multiloop_zpetc", "design_zpetc",
    ),
    "mimoilc.io": ("load_filter", "load_plant", "read_frf", "save_filter"),
    "mimoilc.learning": (  # learning-law files, campaigns on the machine
        "Campaign", "CampaignHistory", "CampaignStatus", "LtiLaw", "load_law", "save_law",
    ),
    "mimoilc.methods": ("available_methods", "design"),  # one design entry point
}

_WHERE = {name: module for module, names in API_MAP.items() for name in names}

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


def __getattr__(name: str):
    """Import the module that defines ``name`` on first access and cache the name (PEP 562).

    A subpackage or module of ``mimoilc`` (``mimoilc.core``, ``mimoilc.io``...) is imported too
    when it is asked for as an attribute.
    """
    module = _WHERE.get(name)
    if module is not None:
        value = getattr(importlib.import_module(module), name)
        globals()[name] = value
        return value
    if not name.startswith("__"):
        try:
            return importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{name}":
                raise
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    """The module's own names and every public name of the API map."""
    return sorted(set(globals()) | set(__all__))
