"""``frf check --uncertainty K``: the joint coverage is stated only where the union bound says
something. ``1 - n exp(-K^2)`` for ``n`` entries is printed when positive (checked against that
formula); below zero it was printed as "with at least 0", now the line says the bound cannot
bound the probability from below.
"""

from __future__ import annotations

import math

import pytest

from mimoilc.cli import main


@pytest.fixture
def files(example7_frf_files):
    """Example 7's FRF and its MIMO ZPETC law (the session's files, tests/conftest.py)."""
    return example7_frf_files["a"], example7_frf_files["mimo-zpetc"]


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
