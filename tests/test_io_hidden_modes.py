"""A PLANT file whose realisation is not minimal, with a hidden mode at z = 1 (an integrator that
a minimal-realisation tool left in: uncontrollable here, so it never reaches the output). The
transfer function is stable, so the file loads as its minimal realisation with a warning; the
library refuses the raw model with a message that says what is wrong and how to mend it. The
reference is exact: the hidden mode is exactly uncontrollable."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

import mimoilc as mi
from mimoilc import _validate
from mimoilc.cli import main
from mimoilc.io import load_plant
from mimoilc.io.models import HiddenModesWarning

TS = 1e-3
# modes 0.5 (controllable, observable) and 1.0 (uncontrollable: B has no component on it)
A = np.diag([0.5, 1.0])
B = np.array([[1.0], [0.0]])
C = np.array([[0.5, 1.0]])
D = np.array([[1.0]])  # SP = z / (z - 0.5): minimum phase


def test_the_raw_model_is_refused_with_the_mend(tmp_path):
    g = mi.StateSpaceModel(A, B, C, D, TS)
    with pytest.raises(mi.UnstableSystemError) as exc:
        _validate.require_stable(g, "SP")
    msg = str(exc.value)
    assert "largest pole modulus 1.0, not below 1 - 1e-10" in msg
    assert "minimal realisation (1 of 2 states)" in msg and "StateSpaceModel.minimal()" in msg
    # a pole just inside the circle is not called unstable; a truly unstable one keeps the
    # plain message, with its modulus
    with pytest.raises(mi.UnstableSystemError, match=r"SP is not stable with a margin "
                       r"\(largest pole modulus 0\.99999999999\d*, not below 1 - 1e-10\)"):
        _validate.require_stable(mi.StateSpaceModel.from_zpk([], [1 - 1e-11], 1.0, TS), "SP")
    with pytest.raises(mi.UnstableSystemError, match=r"modulus 1\.5 >= 1\): design"):
        _validate.require_stable(mi.StateSpaceModel.from_zpk([], [1.5], 1.0, TS), "SP")


def test_a_plant_file_loads_as_its_minimal_realisation(tmp_path):
    path = tmp_path / "sp.npz"
    np.savez(path, A=A, B=B, C=C, D=D, Ts=TS)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        g = load_plant(path)
    assert [c.category for c in caught] == [HiddenModesWarning]
    assert "1 of 2 states are uncontrollable or unobservable" in str(caught[0].message)
    assert g.n_states == 1 and g.is_stable()
    w = np.linspace(0.0, np.pi, 7)
    z = np.exp(1j * w)
    exact = 1.0 + 0.5 / (z - 0.5)  # the transfer function: the hidden mode contributes 0
    np.testing.assert_allclose(g.freqresp(w)[:, 0, 0], exact, rtol=1e-13)


def test_design_on_the_file_works_and_says_why(tmp_path, capsys):
    path = tmp_path / "sp.npz"
    np.savez(path, A=A, B=B, C=C, D=D, Ts=TS)
    code = main(["design", str(path), "--method", "mimo-zpetc", "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "uncontrollable or unobservable" in err and len(err.strip().splitlines()) == 1
    res = json.loads(out)
    assert res["criterion_holds"] is True and res["criterion_max"] < 1e-9  # exact inverse


def test_a_hidden_mode_outside_the_circle_is_refused(tmp_path):
    """An uncontrollable mode at z = 1.5 may be an unstable cancellation inside the loop: the
    file is not quietly reduced, and the design refuses it."""
    path = tmp_path / "sp.npz"
    np.savez(path, A=np.diag([0.5, 1.5]), B=B, C=C, D=D, Ts=TS)
    with warnings.catch_warnings():
        warnings.simplefilter("error", HiddenModesWarning)
        g = load_plant(path)
    assert g.n_states == 2
    with pytest.raises(mi.UnstableSystemError, match=r"modulus 1\.5 >= 1\): design"):
        mi.design(g, "mimo-zpetc")
