"""The industrial printer surrogate: model, lead feedback, reference and the study."""

from mimoilc.studies.printer.feedback import printer_feedback
from mimoilc.studies.printer.model import measured_frf, perturbed_parameters, printer_plant
from mimoilc.studies.printer.reference import printer_reference

__all__ = [
    "printer_feedback", "measured_frf", "perturbed_parameters", "printer_plant",
    "printer_reference",
]
