"""The printer's decentralised lead feedback (the source's published bandwidths): 6.0 Hz on x, 5.5 Hz on phi."""

from __future__ import annotations

from typing import Any

from mimoilc.core.feedback import lead_controller
from mimoilc.core.systems import StateSpaceModel
from mimoilc.studies.printer.model import printer_plant

__all__ = ["printer_feedback", "PRINTER_CROSSOVER_HZ", "PRINTER_PHASE_LEAD_DEG"]


#: The printer's loop crossovers [Hz]: x and phi (the source's published bandwidths).
PRINTER_CROSSOVER_HZ = (6.0, 5.5)
#: Phase lead of the printer's lead filters [deg].
PRINTER_PHASE_LEAD_DEG = 50.0


def printer_feedback(plant: Any = None) -> StateSpaceModel:
    """The printer's diagonal lead feedback, tuned on the true plant.

    Parameters
    ----------
    plant : StateSpaceModel, optional
        Plant to tune on; default :func:`mimoilc.studies.printer.model.printer_plant` (the true machine,
        ``Ts = 1 ms``), as a machine's loops are tuned on the machine itself.

    Returns
    -------
    StateSpaceModel
        2x2 diagonal, 2 states: ``lead_controller(plant, (6.0, 5.5), 50.0)``.

    Examples
    --------
    >>> printer_feedback()
    StateSpaceModel(p=2, q=2, n=2, Ts=0.001)
    """
    if plant is None:
        plant = printer_plant()
    return lead_controller(plant, PRINTER_CROSSOVER_HZ, PRINTER_PHASE_LEAD_DEG)
