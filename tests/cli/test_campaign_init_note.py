"""``campaign init`` says when the law file does not record convergence on trials of the
campaign's length (a design without ``--trial-length``, or checked for another length), and is
silent when the design showed it for exactly that length; the JSON carries the same note."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mimoilc.cli import main
from mimoilc.learning import load_law


@pytest.fixture(scope="module")
def laws(tmp_path_factory):
    d = tmp_path_factory.mktemp("laws")
    np.savez(d / "sp.npz", A=[[0.5]], B=[[1.0]], C=[[0.5]], D=[[0.0]], Ts=1e-3)
    common = ["design", str(d / "sp.npz"), "--method", "mimo-zpetc", "--q-order", "2",
              "--q-cutoff", "1.0"]
    assert main(common + ["--save", str(d / "plain.npz")]) == 0
    assert main(common + ["--trial-length", "60", "--save", str(d / "n60.npz")]) == 0
    return d


def _init(d, law, n, capsys, name):
    assert main(["campaign", "init", str(d / name), "--law", str(d / law), "--trial-length",
                 str(n), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_note_unless_the_design_showed_convergence_for_that_length(laws, capsys):
    assert load_law(laws / "n60.npz").provenance["verdict"]["converges"] is True
    assert _init(laws, "n60.npz", 60, capsys, "a")["finite_trial_note"] == ""
    other = _init(laws, "n60.npz", 80, capsys, "b")["finite_trial_note"]
    assert "not shown to converge on trials of 80 samples" in other
    assert "checked trials of 60 samples" in other and "--trial-length 80" in other
    plain = _init(laws, "plain.npz", 60, capsys, "c")["finite_trial_note"]
    assert "checked no finite trial" in plain


def test_note_printed(laws, capsys):
    assert main(["campaign", "init", str(laws / "d"), "--law", str(laws / "plain.npz"),
                 "--trial-length", "60"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[-1].startswith("note: the law was not shown to converge on trials of 60 samples")
