"""H-infinity optimal learning filter with finite preview (E11): state-space synthesis through
SLICOT SB10DD (``design``: route choice and the single-block route; ``two_block``: the default
route for Butterworth weights; generalised plants in ``plant``), a convex FIR/fixed-pole route
that also designs from FRF data (``convex``), and the shared result types (``result``)."""

from mimoilc.hinf.convex import basis_generator, design_hinf_convex
from mimoilc.hinf.design import design_hinf
from mimoilc.hinf.plant import regularised_weight
from mimoilc.hinf.result import HinfAccuracyWarning, HinfDesign, HinfRegularisation

__all__ = [
    "basis_generator", "design_hinf_convex", "HinfAccuracyWarning", "HinfDesign",
    "HinfRegularisation", "design_hinf", "regularised_weight",
]
