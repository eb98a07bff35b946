"""``mimoilc design --method hinf --q-tune`` on the belt drive (tests/hinf/belt_plant.py): the
source's procedure (Q by the E3 rule on the MIMO ZPETC inverse, H-infinity with that Q, Q
re-tuned for the H-infinity L).

References: E3 of the saved law recomputed with python-control responses and scipy's
Butterworth (tests/hinf/test_hinf_belt.py ``e3_reference``); the starting Q's property (E3 of
the ZPETC inverse below 1 - margin at its cut-off, above it 1 % higher) from the same reference.
"""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from mimoilc.cli import main
from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc
from mimoilc.learning import load_law


def _load(name):
    spec = importlib.util.spec_from_file_location(
        name, Path(__file__).resolve().parents[1] / "hinf" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


belt = _load("belt_plant")


def _e3(sp, L, order, wc):
    import sys
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "hinf"))
    try:
        return _load("test_hinf_belt").e3_reference(sp, L, order, wc)
    finally:
        sys.path.pop(0)


@pytest.fixture(scope="module")
def belt_file(tmp_path_factory):
    sp = belt.belt_sp()
    path = tmp_path_factory.mktemp("belt") / "belt_sp.npz"
    np.savez(path, A=sp.A, B=sp.B, C=sp.C, D=sp.D, Ts=sp.Ts)
    return path, sp


def test_hinf_q_tune_follows_the_source_procedure(belt_file, tmp_path, capsys):
    path, sp = belt_file
    law = tmp_path / "law.npz"
    code = main(["design", str(path), "--method", "hinf", "--preview", "3", "--q-order", "3",
                 "--q-tune", "--json", "--save", str(law)])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["criterion_holds"] is True
    start = out["q_start"]
    assert start["rule"] == "E3 on the MIMO ZPETC inverse" and start["q_order"] == 3
    # the starting cut-off is the highest meeting E3 with the ZPETC inverse (1 - margin)
    zp = design_mimo_zpetc(sp).filter
    wc0 = start["q_cutoff_rad_per_sample"]
    assert np.max(_e3(sp, zp, 3, wc0)) < 1 - 1e-3
    if wc0 < 0.99 * np.pi:
        assert np.max(_e3(sp, zp, 3, min(1.01 * wc0, 0.999 * np.pi))) >= 1 - 1e-3
    # the H-infinity law with the re-tuned Q: E3 recomputed independently
    L = load_law(law)
    wc = out["q_cutoff_rad_per_sample"]
    ref = np.max(_e3(sp, L.L, 3, wc))
    assert ref < 1 - 1e-3 + 1e-6
    assert out["criterion_max"] == pytest.approx(ref, rel=1e-3)
    assert L.Q.cutoff == pytest.approx(wc)


def test_hinf_q_tune_says_what_was_done(belt_file, capsys):
    path, _ = belt_file
    assert main(["design", str(path), "--method", "hinf", "--preview", "3", "--q-order", "3",
                 "--q-tune"]) == 0
    text = capsys.readouterr().out
    assert "q-tune (hinf): Q started at Butterworth order 3" in text
    assert "MIMO ZPETC inverse; H-infinity designed with that Q, then Q re-tuned" in text
    assert "E3 holds on the model" in text
