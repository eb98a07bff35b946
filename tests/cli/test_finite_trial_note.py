"""``design`` / ``check`` without ``--trial-length``: the long-trial criterion is not sold as
convergence of the user's trials. Example 7 with MIMO ZPETC and a 0.1 rad/sample Q meets E3
(0.52) while trials of 150 samples diverge (shown here by running the law on the model)."""

from __future__ import annotations

import json

import numpy as np
from conftest import naive_simulate

from mimoilc.cli import main
from mimoilc.learning import load_law
from mimoilc.studies.example7.model import example7_plant

DESIGN = ["--method", "mimo-zpetc", "--q-order", "2", "--q-cutoff", "0.1"]


def _run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_without_trial_length_the_verdict_says_finite_trials_were_not_checked(capsys,
                                                                               tmp_path):
    g = example7_plant()
    plant = tmp_path / "ex7.npz"
    np.savez(plant, A=g.A, B=g.B, C=g.C, D=g.D, Ts=g.Ts)
    law_file = tmp_path / "law.npz"
    code, out, err = _run(capsys, "design", plant, *DESIGN, "--save", law_file)
    assert code == 0, err
    assert "E3 holds on the model" in out
    notes = [x for x in out.splitlines() if x.startswith("note: E3 is the long-trial condition")]
    assert len(notes) == 1 and "--trial-length N" in notes[0]
    code, out, err = _run(capsys, "design", plant, *DESIGN, "--json")
    res = json.loads(out)
    assert res["criterion_holds"] is True and 0.5 < res["criterion_max"] < 0.55
    assert res["finite_trial_checked"] is False and "converges" not in res
    code, out, err = _run(capsys, "check", plant, "--filter", law_file, "--json")
    res = json.loads(out)
    assert code == 0 and res["finite_trial_checked"] is False and "converges" not in res

    # the note is not idle: on 150-sample trials the saved law makes the error grow
    law = load_law(law_file)
    N = 150
    r = np.sin(2 * np.pi * np.arange(N) / N)[:, None] * np.array([[1.0, -0.5]])
    f = np.zeros((N, 2))
    norms = []
    for j in range(12):
        e = r - naive_simulate(g.A, g.B, g.C, g.D, f)
        norms.append(np.linalg.norm(e))
        f = law.update(f, e, j)
    assert norms[-1] > 1e3 * norms[0]
    # ... and with --trial-length 150 design says so and writes nothing
    never = tmp_path / "never.npz"
    code, out, err = _run(capsys, "design", plant, *DESIGN, "--trial-length", N,
                          "--save", never)
    assert code == 2 and "trials of 150 samples diverge" in err and not never.exists()
    code, out, err = _run(capsys, "check", plant, "--filter", law_file, "--trial-length", N,
                          "--json")
    res = json.loads(out)
    assert res["finite_trial_checked"] is True and res["converges"] is False
