"""Fleets and sweeps: design and certify many plants, serially or on Dask (one machine or a
cluster). ``engine`` runs tasks, ``table`` is the per-input design-and-verify row and the table,
``robust`` tunes one law over a set of inputs."""

from mimoilc.fleet.engine import SCHEDULERS, TaskFailure, run_tasks
from mimoilc.fleet.robust import RobustLaw, robust_q
from mimoilc.fleet.table import (
    COLUMNS,
    SweepSpec,
    expand_inputs,
    summarise,
    sweep,
    sweep_row,
    write_table,
)

__all__ = [
    "SCHEDULERS", "TaskFailure", "run_tasks", "RobustLaw", "robust_q", "COLUMNS",
    "SweepSpec", "expand_inputs", "summarise", "sweep", "sweep_row", "write_table",
]
