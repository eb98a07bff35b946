"""The command line on a plant the project was not designed around: a 3 x 3 chain of masses
with lead loops (tests/conftest.py ``mass_chain_sp``), strongly coupled at low frequencies.

References: the plant's DC gain ``SP(1) = C (I - A)^-1 B + D`` by a dense solve; a multi-loop
ZPETC inverts each loop exactly at DC, so there ``I - L SP = I - diag(SP(1))^-1 SP(1)``.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from conftest import mass_chain_sp

from mimoilc.cli import main


@pytest.fixture(scope="module")
def chain_file(tmp_path_factory):
    sp = mass_chain_sp()
    path = tmp_path_factory.mktemp("chain") / "chain.npz"
    np.savez(path, A=sp.A, B=sp.B, C=sp.C, D=sp.D, Ts=sp.Ts)
    return path, sp


def test_unmeetable_e3_names_the_mismatch_with_its_digits(chain_file, capsys):
    """Multi-loop ZPETC with --q-tune: E3 cannot hold at DC (the coupling); the refusal gives
    sigma_max(I - L SP) there with the digits that matter (it printed "there is 1")."""
    path, sp = chain_file
    code = main(["design", str(path), "--method", "multiloop-zpetc", "--q-order", "2",
                 "--q-tune"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("mimoilc: error: E3 cannot be met")
    G1 = sp.C @ np.linalg.solve(np.eye(sp.n_states) - sp.A, sp.B) + sp.D
    ref = np.linalg.svd(np.eye(3) - np.diag(1 / np.diag(G1)) @ G1, compute_uv=False)[0]
    assert 1 < ref < 1.001  # the premise: above 1 by less than what 4 digits show
    shown = re.search(r"sigma_max\(I - L SP\) there is ([0-9.e+-]+)", err).group(1)
    assert float(shown) == pytest.approx(ref, rel=1e-6) and float(shown) > 1


def test_e6_holds_while_e3_of_the_coupled_plant_fails(chain_file, tmp_path, capsys):
    """The multi-loop law designed on E6 meets it to rounding; ``check`` reports E3 of the
    coupled plant (far above 1) beside it: different criteria (the docs say so)."""
    path, sp = chain_file
    law = tmp_path / "ml.npz"
    assert main(["design", str(path), "--method", "multiloop-zpetc", "--q-order", "2",
                 "--q-tune", "--criterion", "E6", "--save", str(law)]) == 0
    capsys.readouterr()
    assert main(["check", str(path), "--filter", str(law), "--criterion", "E3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["criterion"] == "E3" and out["criterion_holds"] is False
    assert out["criterion_max"] > 1.5
    assert out["E6_applies"] is True and out["E6_max"] < 1e-9
    # E3 at its reported frequency, independently: one dense solve for SP, the law's L
    from mimoilc.learning import load_law

    w = out["criterion_worst_w"]
    z = np.exp(1j * w)
    G = sp.C @ np.linalg.solve(z * np.eye(sp.n_states) - sp.A, sp.B) + sp.D
    lw = load_law(law)
    lb = lw.L.lbar
    Lz = z ** lw.L.preview * (lb.C @ np.linalg.solve(z * np.eye(lb.n_states) - lb.A, lb.B)
                              + lb.D)
    q = float(lw.Q.scalar_response(np.array([w]))[0])
    e3 = q * np.linalg.svd(np.eye(3) - Lz @ G, compute_uv=False)[0]
    assert e3 == pytest.approx(out["criterion_max"], rel=1e-9)
