"""E6 (the multi-loop criterion, interaction ignored) is a verdict only for a diagonal ``L``.

``mimoilc check`` of a MIMO (non-diagonal) law prints E6 as informative, without "holds" or
"fails", and says why; JSON ``E6_applies: false`` with ``E6_note``. A diagonal (multi-loop)
law keeps its E6 verdict line. ``--criterion E6`` for a non-diagonal law is bad input (exit 2,
one line), in ``design`` before any tuning and in ``check``. The E6 value is checked against an
independent per-frequency SVD (scipy's Butterworth for ``Q``).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.signal

from mimoilc.cli import main
from mimoilc.cli._checks import is_diagonal_law
from mimoilc.learning import load_law
from mimoilc.studies.example7.model import example7_plant


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def laws(tmp_path_factory):
    d = tmp_path_factory.mktemp("e6")
    g = example7_plant()
    plant = str(d / "ex7.npz")
    np.savez(plant, A=g.A, B=g.B, C=g.C, D=g.D, Ts=g.Ts)
    out = {"plant": plant}
    for method in ("mimo-zpetc", "multiloop-zpetc"):
        out[method] = str(d / f"{method}.npz")
        assert main(["design", plant, "--method", method, "--q-order", "2", "--q-tune",
                     "--save", out[method]]) == 0
    return out


def _independent_e6(g, law, w):
    """``sigma_max(Q (I - L diag(SP)))`` at ``w``, Q from scipy's Butterworth (|q_c|^2)."""
    b, a = scipy.signal.butter(int(law.Q.order), float(law.Q.cutoff) / np.pi)
    q = np.abs(scipy.signal.freqz(b, a, worN=np.atleast_1d(w))[1]) ** 2
    G = g.freqresp(np.atleast_1d(w))
    Lw = law.L.freqresp(np.atleast_1d(w))
    out = []
    for k in range(G.shape[0]):
        M = q[k] * (np.eye(2) - Lw[k] @ np.diag(np.diag(G[k])))
        out.append(np.linalg.svd(M, compute_uv=False)[0])
    return np.array(out)


def test_mimo_law_e6_is_informative(capsys, laws):
    code, out, err = run(capsys, "check", laws["plant"], "--filter", laws["mimo-zpetc"])
    assert code == 0, err
    e6_lines = [ln for ln in out.splitlines() if ln.startswith("E6")]
    assert len(e6_lines) == 1
    assert "informative only, not a promise" in e6_lines[0]
    assert "not diagonal" in e6_lines[0]
    assert "holds" not in e6_lines[0] and "fails" not in e6_lines[0]

    code, out, err = run(capsys, "check", laws["plant"], "--filter", laws["mimo-zpetc"],
                         "--json")
    assert code == 0
    d = json.loads(out)
    assert d["E6_applies"] is False and "not diagonal" in d["E6_note"]
    law = load_law(laws["mimo-zpetc"])
    ref = _independent_e6(example7_plant(), law, d["E6_worst_w"])[0]
    assert d["E6_max"] == pytest.approx(ref, rel=1e-6)
    grid = np.linspace(1e-3, np.pi, 400)
    assert d["E6_max"] >= np.max(_independent_e6(example7_plant(), law, grid)) * (1 - 1e-9)
    assert d["E6_max"] > 1  # the case of the report: a MIMO law whose E6 "fails"


def test_diagonal_law_keeps_its_e6_verdict(capsys, laws):
    code, out, err = run(capsys, "check", laws["plant"], "--filter", laws["multiloop-zpetc"],
                         "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["E6_applies"] is True and "E6_note" not in d
    assert d["E6_max"] < 1e-9  # multi-loop ZPETC on its own model: 1 - L_i SP_ii = 0
    code, out, _ = run(capsys, "check", laws["plant"], "--filter", laws["multiloop-zpetc"])
    assert any(ln.startswith("E6 holds on the model") for ln in out.splitlines())


def test_criterion_e6_for_a_mimo_law_is_refused(capsys, laws, tmp_path):
    code, out, err = run(capsys, "check", laws["plant"], "--filter", laws["mimo-zpetc"],
                         "--criterion", "E6")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith("mimoilc: error: --criterion E6") and "not diagonal" in err
    save = tmp_path / "law.npz"
    code, out, err = run(capsys, "design", laws["plant"], "--method", "mimo-zpetc",
                         "--q-order", "2", "--q-tune", "--criterion", "E6", "--save", str(save))
    assert code == 2 and "not diagonal" in err and not save.exists()
    # a diagonal law may still be tuned to E6 (the source's multi-loop design)
    code, out, err = run(capsys, "design", laws["plant"], "--method", "multiloop-zpetc",
                         "--q-order", "2", "--q-tune", "--criterion", "E6", "--json",
                         "--allow-nonconvergent")
    assert code == 0, err
    assert json.loads(out)["criterion"] == "E6"


def test_is_diagonal_law(laws):
    assert is_diagonal_law(load_law(laws["multiloop-zpetc"]).L)
    assert not is_diagonal_law(load_law(laws["mimo-zpetc"]).L)
