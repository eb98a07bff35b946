"""``frf check --uncertainty K``: the joint coverage is stated only where the union bound says
something. ``1 - n exp(-K^2)`` for ``n`` entries is printed when positive (checked against that
formula); below zero it was printed as "with at least 0", now the line says the bound cannot
bound the probability from below.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import mimoilc as mi
from mimoilc.cli import main
from mimoilc.ident.frffile import write_frf
from mimoilc.studies.example7.model import example7_plant


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("frf_cov")
    g = example7_plant()
    plant = d / "ex7.npz"
    np.savez(plant, A=g.A, B=g.B, C=g.C, D=g.D, Ts=g.Ts)
    w = np.linspace(0.01, 3.1, 300)
    H = g.freqresp(w)
    write_frf(d / "a.npz", mi.FRF(w, H, g.Ts, 0.01 * np.abs(H) + 1e-4))
    law = d / "law.npz"
    assert main(["design", str(plant), "--method", "mimo-zpetc", "--q-order", "2", "--q-tune",
                 "--save", str(law)]) == 0
    return d / "a.npz", law


def _box_line(out):
    return next(ln for ln in out.splitlines() if "-std box" in ln)


def test_union_bound_below_zero_is_not_printed_as_a_probability(capsys, files):
    frf, law = files
    capsys.readouterr()
    assert main(["frf", "check", str(frf), "--filter", str(law), "--uncertainty", "2"]) == 0
    line = _box_line(capsys.readouterr().out)
    n = 300 * 4
    assert 1 - n * math.exp(-4) < 0
    assert "at least" not in line and "cannot bound from below" in line


def test_positive_union_bound_is_printed(capsys, files):
    frf, law = files
    capsys.readouterr()
    assert main(["frf", "check", str(frf), "--filter", str(law), "--uncertainty", "3"]) == 0
    line = _box_line(capsys.readouterr().out)
    expected = 1 - 300 * 4 * math.exp(-9)
    value = float(line.split("jointly with at least ")[1].split()[0])
    assert value == pytest.approx(expected, rel=1e-5)
