"""Inversion-based learning filters: SISO / multi-loop ZPETC (E9), MIMO ZPETC via an exact
Smith form of an irreducible right MFD (E10), and ZMETC (magnitude matching)."""

from mimoilc.inversion.mfd import RightMFD, controllability_indices, right_mfd
from mimoilc.inversion.mimo_zpetc import InvariantFactorSplit, MimoZpetcDesign, design_mimo_zpetc
from mimoilc.inversion.polymatrix import ExactPolyMatrix, PolyMatrix
from mimoilc.inversion.smith import SmithForm, smith_form, transmission_zeros_from_smith
from mimoilc.inversion.zmetc import (
    MimoZmetcDesign,
    ZmetcDesign,
    allpass_response,
    design_mimo_zmetc,
    design_zmetc,
)
from mimoilc.inversion.zpetc import (
    MultiloopZpetcDesign,
    ZpetcDesign,
    design_multiloop_zpetc,
    design_zpetc,
)

__all__ = [
    "RightMFD", "controllability_indices", "right_mfd", "InvariantFactorSplit",
    "MimoZpetcDesign", "design_mimo_zpetc", "ExactPolyMatrix", "PolyMatrix", "SmithForm",
    "smith_form", "transmission_zeros_from_smith", "MimoZmetcDesign", "ZmetcDesign",
    "allpass_response", "design_mimo_zmetc", "design_zmetc", "MultiloopZpetcDesign",
    "ZpetcDesign", "design_multiloop_zpetc", "design_zpetc",
]
