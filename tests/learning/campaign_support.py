"""Helpers of the campaign tests: small laws, a design model and a different "machine", the
CLI run in-process, and the full content of a campaign store for before/after comparisons."""

from __future__ import annotations

import contextlib
import io
import sqlite3
from pathlib import Path

import numpy as np
from conftest import naive_simulate

from mimoilc import StateSpaceModel
from mimoilc.cli import main
from mimoilc.core.filters import ZeroPhaseFilter
from mimoilc.learning import LearningLaw, LtiLaw, register_law, save_law
from mimoilc.methods import design

TS = 1e-3


@register_law
class MatrixLaw(LearningLaw):
    """``f_{j+1} = f_j + e_j K^T`` (K is q x p): a law written for the tests, square or not."""

    law_type = "test-matrix"

    def __init__(self, K, n_samples=None):
        self.K = np.atleast_2d(np.asarray(K, dtype=float))
        self._n = n_samples

    n_inputs = property(lambda self: self.K.shape[0])
    n_outputs = property(lambda self: self.K.shape[1])
    Ts = property(lambda self: TS)
    n_samples = property(lambda self: self._n)

    def update(self, f, e, trial):
        return f + e @ self.K.T

    def to_fields(self):
        return {"law_type": self.law_type, "K": self.K,
                "n": -1.0 if self._n is None else float(self._n)}

    @classmethod
    def from_fields(cls, d):
        n = float(np.asarray(d["n"]))
        return cls(np.asarray(d["K"]), None if n < 0 else int(n))


# ----------------------------------------------------------------------------- models
#: The model the law is designed on (2 x 2, one-sample delay) ...
A_MODEL = np.diag([0.9, 0.8])
B_MODEL = np.array([[0.1, 0.02], [0.01, 0.2]])
#: ... and the machine it runs on: other poles, 10 % more gain.
A_TRUE = np.diag([0.91, 0.78])
B_TRUE = 1.1 * B_MODEL
C2, D2 = np.eye(2), np.zeros((2, 2))


def model() -> StateSpaceModel:
    return StateSpaceModel(A_MODEL, B_MODEL, C2, D2, TS)


def lti_law(names: bool = True) -> LtiLaw:
    """MIMO ZPETC of the model with a 2nd-order Butterworth Q at 0.5 rad/sample."""
    d = design(model(), "mimo-zpetc")
    kw = dict(e_names=["x", "y"], e_units=["m", "m"], f_names=["Fx", "Fy"],
              f_units=["N", "N"]) if names else {}
    return LtiLaw(d.filter, ZeroPhaseFilter.butterworth(2, 0.5, 2, TS), method="mimo-zpetc",
                  **kw)


def write_files(folder: Path, law: LearningLaw | None = None) -> dict[str, Path]:
    """The model (SP file), the machine (SP file) and the law file in ``folder``."""
    folder = Path(folder)
    paths = {"model": folder / "model.npz", "true": folder / "true.npz",
             "law": folder / "law.npz"}
    np.savez(paths["model"], A=A_MODEL, B=B_MODEL, C=C2, D=D2, Ts=TS)
    np.savez(paths["true"], A=A_TRUE, B=B_TRUE, C=C2, D=D2, Ts=TS)
    save_law(paths["law"], law if law is not None else lti_law())
    return paths


def smooth_e0(n: int, p: int = 2) -> np.ndarray:
    """A trial-0 error: smooth moves of different sizes per channel."""
    x = np.linspace(0.0, 1.0, n)
    s = x ** 3 * (10 - 15 * x + 6 * x ** 2)
    return np.column_stack([s * (1.0 + 0.5 * i) for i in range(p)])


def machine(e0: np.ndarray):
    """The true machine ``e = e_0 - SP_true f``, simulated sample by sample (not by mimoilc)."""
    return lambda f: e0 - naive_simulate(A_TRUE, B_TRUE, C2, D2, f)


# ----------------------------------------------------------------------------- CLI, store
def cli(*args) -> tuple[int, str, str]:
    """``mimoilc ARGS`` in this process: (exit status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main([str(a) for a in args])
        except SystemExit as exc:  # argparse errors
            rc = exc.code
    return rc, out.getvalue(), err.getvalue()


def dump(folder: Path) -> list[str]:
    """Every table row of the campaign store (SQL text), to compare before and after."""
    con = sqlite3.connect(str(Path(folder) / "campaign.sqlite"))
    try:
        return list(con.iterdump())
    finally:
        con.close()


def write_csv(path: Path, x: np.ndarray, header: str | None = None) -> Path:
    """A CSV as an engineer's tool writes it (17 digits: float64 exact)."""
    with open(path, "w") as fh:
        if header:
            fh.write(header + "\n")
        np.savetxt(fh, x, fmt="%.17g", delimiter=",")
    return path
