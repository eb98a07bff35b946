"""A law checked on a plant or FRF of another sampling time is refused in one line that names
both sampling times and the file (it said only "Sampling time mismatch: 0.002 s vs 0.001 s")."""

from __future__ import annotations

import numpy as np
import pytest

import mimoilc as mi
from mimoilc.cli import main
from mimoilc.ident.frffile import write_frf


@pytest.fixture
def files(tmp_path):
    g = mi.StateSpaceModel.from_zpk([], [0.5], 0.5, 1e-3)
    plant = tmp_path / "sp.npz"
    np.savez(plant, A=g.A, B=g.B, C=g.C, D=g.D, Ts=1e-3)
    slow = tmp_path / "sp_slow.npz"
    np.savez(slow, A=g.A, B=g.B, C=g.C, D=g.D, Ts=2e-3)
    w = np.linspace(0.01, 3.0, 50)
    write_frf(tmp_path / "f.npz", mi.FRF(w, g.freqresp(w), 1e-3))
    write_frf(tmp_path / "f_slow.npz", mi.FRF(w, g.freqresp(w), 2e-3))
    law = tmp_path / "law.npz"
    assert main(["design", str(plant), "--method", "mimo-zpetc", "--save", str(law)]) == 0
    return tmp_path, law


def _one_line(capsys):
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1
    return err


def test_check_on_a_model_of_another_sampling_time(capsys, files):
    d, law = files
    capsys.readouterr()
    assert main(["check", str(d / "sp_slow.npz"), "--filter", str(law)]) == 2
    err = _one_line(capsys)
    assert "Ts = 0.001 s" in err and "sp_slow.npz at 0.002 s" in err


def test_frf_check_names_the_frf(capsys, files):
    d, law = files
    capsys.readouterr()
    assert main(["frf", "check", str(d / "f.npz"), str(d / "f_slow.npz"), "--filter",
                 str(law)]) == 2
    err = _one_line(capsys)
    assert "Ts = 0.001 s" in err and "f_slow.npz at 0.002 s" in err
    assert main(["frf", "check", str(d / "f.npz"), "--filter", str(law)]) == 0
