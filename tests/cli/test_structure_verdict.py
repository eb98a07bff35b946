"""A finite-trial verdict decided by structure (Q = I with a preview: an eigenvalue exactly 1).

The MIMO ZPETC of a minimum-phase plant is its exact inverse with a preview (state-space route),
so without Q the lifted trial map has the eigenvalue 1 (the last ``preview`` samples never
learn): the iteration does not converge, but nothing grows either. The command line must say
"do not converge" (not "diverge"), exit 2 and write nothing; with ``--allow-nonconvergent
--json`` the radius is null with its reason and the lower bound 1 is given. The dense lifted
matrix is the independent check of the eigenvalue 1.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from mimoilc import StateSpaceModel
from mimoilc.analysis.criteria import lifted_convergence
from mimoilc.analysis.lifted import lifted_operator
from mimoilc.cli import main
from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc


def _plant():
    """A 2x2 minimum-phase plant with CB invertible (preview 1): zeros at 0.3 and 0.5."""
    A = np.diag([0.9, 0.8, 0.7])
    B = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    C = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.2]])
    return StateSpaceModel(A, B, C, np.zeros((2, 2)), 1e-3)


def test_plant_is_minimum_phase_and_takes_the_state_space_route():
    g = _plant()
    assert np.all(np.abs(g.zeros()) < 1)
    d = design_mimo_zpetc(g)
    assert d.route == "state-space" and d.filter.preview == 1


def test_eigenvalue_one_is_real():
    """Dense lifted map at a small N: its spectral radius is 1 (to rounding), as the structure
    verdict says; the operator verdict says 'does not converge', never 'diverges'."""
    g = _plant()
    L = design_mimo_zpetc(g).filter
    n = 40
    M = lifted_operator(g, L, None, n)
    rho = np.max(np.abs(np.linalg.eigvals(M)))
    assert abs(rho - 1.0) < 1e-8
    lc = lifted_convergence(g, L, None, n, method="operator")
    assert lc.converges is False and lc.radius_at_least == 1.0
    text = lc.describe()
    assert "does not converge" in text and "diverges" not in text


def test_cli_says_do_not_converge_and_writes_nothing(tmp_path, capsys):
    g = _plant()
    p = tmp_path / "p.npz"
    np.savez(p, A=g.A, B=g.B, C=g.C, D=g.D, Ts=g.Ts)
    law = tmp_path / "law.npz"
    code = main(["design", str(p), "--method", "mimo-zpetc", "--trial-length", "200",
                 "--save", str(law)])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "do not converge" in err and "diverge " not in err
    assert "Traceback" not in err and not law.exists()


@pytest.mark.parametrize("n", [200, 2000])
def test_cli_json_gives_the_bound_and_the_reason(tmp_path, capsys, n):
    """N = 200: dense eigenvalues (radius 1); N = 2000: the operator route, decided by the
    structure (radius null with its reason, at least 1)."""
    g = _plant()
    p = tmp_path / "p.npz"
    np.savez(p, A=g.A, B=g.B, C=g.C, D=g.D, Ts=g.Ts)
    code = main(["design", str(p), "--method", "mimo-zpetc", "--trial-length", str(n), "--json",
                 "--allow-nonconvergent"])
    out, _ = capsys.readouterr()
    d = json.loads(out)
    assert code == 0
    assert d["converges"] is False and d["finite_trial_converges"] is False
    assert d["finite_trial_monotonic"] is not True or d["finite_trial_norm"] < 1
    if d["finite_trial_method"] == "dense":
        assert n == 200 and abs(d["finite_trial_spectral_radius"] - 1.0) < 1e-9
    else:
        assert n == 2000 and d["finite_trial_spectral_radius"] is None
        assert "eigenvalue 1" in d["finite_trial_spectral_radius_reason"]
        assert d["finite_trial_radius_at_least"] == 1.0
        assert d["finite_trial_radius_check"] == "structure"


def test_text_never_calls_an_eigenvalue_one_monotonic_convergence(tmp_path, capsys):
    """N = 350 (as at N = 500): a dense map whose radius 1 the structure check of the dense
    matrix does not see, decided by the dense eigenvalues, with a norm that rounds below 1
    (0.9999999999999998): the case where "monotonic" could slip in."""
    g = _plant()
    p = tmp_path / "p.npz"
    np.savez(p, A=g.A, B=g.B, C=g.C, D=g.D, Ts=g.Ts)
    code = main(["design", str(p), "--method", "mimo-zpetc", "--trial-length", "350",
                 "--allow-nonconvergent"])
    out, _ = capsys.readouterr()
    assert code == 0
    assert "DOES NOT CONVERGE" in out or "does not converge" in out
    assert "monotonically" not in out and "DIVERGES" not in out
