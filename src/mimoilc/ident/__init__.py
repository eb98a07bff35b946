"""Identification: excitation design, FRF estimation with uncertainty, FRF files, model fits.

* :func:`multisine`: random-phase or Schroeder multisines, orthogonal across experiments.
* :func:`estimate_frf`: the FRF of periodic experiments, with the standard deviation of every
  entry (``FRF.data_std``) and the dropped lines.
* :func:`read_frf_csv`, :func:`write_frf_csv`, :func:`write_frf`: FRF files (CSV, ``.mat``,
  ``.npz``).
* :func:`fit_frf`: a stable parametric model with a common pole set, from an FRF.
"""

from mimoilc.ident.estimate import FrfEstimate, NonPeriodicError, estimate_frf
from mimoilc.ident.excitation import Excitation, excited_lines, multisine, orthogonal_matrix
from mimoilc.ident.fit import FrfFit, fit_frf
from mimoilc.ident.frffile import read_frf_csv, write_frf, write_frf_csv

__all__ = ["multisine", "Excitation", "excited_lines", "orthogonal_matrix", "estimate_frf",
           "FrfEstimate", "NonPeriodicError", "fit_frf", "FrfFit", "read_frf_csv",
           "write_frf", "write_frf_csv"]
