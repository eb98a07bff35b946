"""E6 in ``frf check`` (and ``check F1 F2 ...``): a verdict only for a diagonal ``L``.

As in ``mimoilc check``: ``--criterion E6`` for a non-diagonal law (MIMO ZPETC, the
frf-inverse law) is bad input (exit 2, one line, nothing on stdout); beside another criterion,
E6 is printed per FRF, for a non-diagonal law as "informative only, not a promise" (JSON
``E6_applies: false`` with ``E6_note``), for a diagonal one as a verdict. The E6 values are
checked against an independent per-line SVD (scipy's Butterworth for ``Q``).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.signal

import mimoilc as mi
from mimoilc.cli import main
from mimoilc.ident.frffile import write_frf
from mimoilc.learning import load_law


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def files(example7_frf_files):
    """The session's Example 7 FRF files and laws (tests/conftest.py)."""
    return example7_frf_files


def _independent_e6(w, H, Lw, Q):
    """``max_k sigma_max(q_k (I - L_k diag(SP_k)))`` on the measured lines, q = |butter|^2."""
    b, a = scipy.signal.butter(int(Q.order), float(Q.cutoff) / np.pi)
    q = np.abs(scipy.signal.freqz(b, a, worN=w)[1]) ** 2
    return max(qk * np.linalg.svd(np.eye(2) - Lk @ np.diag(np.diag(Hk)), compute_uv=False)[0]
               for qk, Hk, Lk in zip(q, H, Lw))


@pytest.mark.parametrize("law", ["mimo-zpetc", "frf-inverse"])
def test_criterion_e6_for_a_non_diagonal_law_is_refused(capsys, files, law):
    code, out, err = run(capsys, "frf", "check", files["a"], files["b"], "--filter", files[law],
                         "--criterion", "E6")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith("mimoilc: error: --criterion E6") and "not diagonal" in err
    # refused before the tuning runs, too
    code, out, err = run(capsys, "frf", "check", files["a"], "--filter", files[law],
                         "--criterion", "E6", "--q-tune", "2")
    assert code == 2 and out == "" and "not diagonal" in err and err.count("\n") == 1


def test_check_of_several_frfs_refuses_e6_too(capsys, files):
    code, out, err = run(capsys, "check", files["a"], files["b"], "--filter",
                         files["mimo-zpetc"], "--criterion", "E6")
    assert code == 2 and out == "" and err.count("\n") == 1 and "not diagonal" in err


def test_e6_beside_e3_is_informative_for_a_mimo_law(capsys, files):
    code, out, err = run(capsys, "frf", "check", files["a"], files["b"], "--filter",
                         files["mimo-zpetc"])
    assert code == 0, err
    e6 = [ln.strip() for ln in out.splitlines() if ln.strip().startswith("E6")]
    assert len(e6) == 2  # one per FRF
    for ln in e6:
        assert "informative only, not a promise" in ln and "not diagonal" in ln
        assert "holds" not in ln and "fails" not in ln
    code, out, err = run(capsys, "frf", "check", files["a"], files["b"], "--filter",
                         files["mimo-zpetc"], "--json")
    d = json.loads(out)
    assert d["E6_applies"] is False and "not diagonal" in d["E6_note"]
    law = load_law(files["mimo-zpetc"])
    Lw = law.L.freqresp(files["w"])
    for row, scale in zip(d["frfs"], (1.0, 1.05)):
        assert row["E6_applies"] is False
        ref = _independent_e6(files["w"], scale * files["H"], Lw, law.Q)
        assert row["E6_max"] == pytest.approx(ref, rel=1e-9)


def test_e6_of_the_frf_inverse_law_is_informative(capsys, files):
    code, out, err = run(capsys, "frf", "check", files["a"], "--filter", files["frf-inverse"],
                         "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["E6_applies"] is False and d["frfs"][0]["E6_applies"] is False


def test_diagonal_law_keeps_e6_as_its_verdict(capsys, files):
    code, out, err = run(capsys, "frf", "check", files["a"], "--filter",
                         files["multiloop-zpetc"], "--criterion", "E6", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["E6_applies"] is True and "E6_note" not in d
    law = load_law(files["multiloop-zpetc"])
    ref = _independent_e6(files["w"], files["H"], law.L.freqresp(files["w"]), law.Q)
    assert d["worst_max"] == pytest.approx(ref, rel=1e-9)
    assert d["frfs"][0]["E6_max"] == pytest.approx(ref, rel=1e-9)
    code, out, err = run(capsys, "frf", "check", files["a"], "--filter",
                         files["multiloop-zpetc"])
    e6 = [ln.strip() for ln in out.splitlines() if ln.strip().startswith("E6")]
    assert len(e6) == 1 and "informative" not in e6[0]  # a verdict line beside E3


def test_design_frf_inverse_refuses_e6_for_a_coupled_frf(capsys, files, tmp_path):
    save = tmp_path / "inv.npz"
    code, out, err = run(capsys, "design", files["a"], "--method", "frf-inverse", "--q-order",
                         "2", "--q-tune", "--criterion", "E6", "--save", save)
    assert code == 2 and out == "" and err.count("\n") == 1 and "not diagonal" in err
    assert not save.exists()
    # one channel: the inverse is diagonal, E6 is its verdict (E6 = E3 there)
    g = mi.StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0)
    w = np.linspace(0.01, 3.1, 100)
    write_frf(tmp_path / "siso.npz", mi.FRF(w, g.freqresp(w), 1.0))
    code, out, err = run(capsys, "design", tmp_path / "siso.npz", "--method", "frf-inverse",
                         "--q-order", "2", "--q-tune", "--criterion", "E6", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["criterion_holds"] is True and d["criterion_max"] < 1
