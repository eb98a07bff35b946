"""H-infinity optimal learning filter with finite preview (E11): state-space synthesis through
SLICOT SB10DD (``design``, generalised plants in ``plant``) and a convex FIR/fixed-pole route
that also designs from FRF data (``convex``)."""

from mimoilc.hinf.convex import basis_generator, design_hinf_convex
from mimoilc.hinf.design import (
    HinfAccuracyWarning,
    HinfDesign,
    HinfRegularisation,
    design_hinf,
    regularised_weight,
)

__all__ = [
    "basis_generator", "design_hinf_convex", "HinfAccuracyWarning", "HinfDesign",
    "HinfRegularisation", "design_hinf", "regularised_weight",
]
