"""The printer case study end to end (issue: `mimoilc printer`), run once through the CLI.

Checks the summary's required fields, that every figure and the CSV were written, the published
properties the surrogate must keep, and that the convergence verdicts agree with simulation on
the true plant: E3 holding on the measured FRF is sufficient, so a design whose criterion holds
must not diverge; the multi-loop design that ignores interaction must diverge.
"""

import csv
import json

import numpy as np
import pytest

from mimoilc.cli import main

#: the printer case-study regressions are slow (deselect with -m "not slow")
pytestmark = pytest.mark.slow

NAMES = ["multiloop_ignoring", "multiloop_robust", "mimo_zpetc", "mimo_hinf", "mimo_hinf_comp"]
N_TRIALS = 13


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("printer")
    import io
    from contextlib import redirect_stderr, redirect_stdout

    buf, err = io.StringIO(), io.StringIO()
    with redirect_stdout(buf), redirect_stderr(err):
        rc = main(["printer", "--out", str(out), "--trials", str(N_TRIALS), "--json"])
    assert rc == 0, err.getvalue()
    return out, json.loads(buf.getvalue()), err.getvalue()


def test_summary_fields(study):
    out, s, _ = study
    for key in ("Ts", "N", "sp_model_unstable_zeros", "designs"):
        assert key in s
    assert s["Ts"] == pytest.approx(1e-3)
    assert s["N"] == 2001
    assert set(NAMES) <= set(s["designs"])
    for name in NAMES:
        d = s["designs"][name]
        for key in ("q_order", "q_cutoff_hz", "preview", "criterion_max", "converges",
                    "error_norm", "asymptotic_error_norm", "diverged_at_trial"):
            assert key in d, (name, key)
        assert len(d["error_norm"]) == N_TRIALS + 1
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["designs"]["mimo_zpetc"]["error_norm"] == s["designs"]["mimo_zpetc"][
        "error_norm"]


def test_outputs_written(study):
    out, s, err = study
    for f in ("fig6_bode_frf_P_Phat.png", "fig7_bode_Linv_vs_SPhat.png", "fig8_references.png",
              "fig9_error_norms.png", "fig10_errors_trial12.png",
              "fig11_zpetc_vs_hinf_same_q.png", "error_norms.csv", "summary.json"):
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    with open(out / "error_norms.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["trial"] + list(s["designs"])
    assert len(rows) == N_TRIALS + 2
    assert float(rows[1][1]) == pytest.approx(s["designs"][rows[0][1]]["error_norm"][0])
    assert "outputs" in err  # progress went to stderr, JSON alone to stdout


def test_published_properties(study):
    _, s, _ = study
    z = np.array([complex(*p) for p in s["sp_model_unstable_zeros"]])
    assert z.size == 2
    assert np.all(np.abs(z + 1.44) < 0.05)
    assert s["designs"]["mimo_zpetc"]["preview"] == 3
    assert s["designs"]["mimo_hinf"]["preview"] == 3


def test_verdicts_agree_with_simulation(study):
    _, s, _ = study
    d = s["designs"]
    # multi-loop ignoring interaction: meets E6 on the model, fails E3, diverges on P
    assert d["multiloop_ignoring"]["E6_max"] < 1
    assert not d["multiloop_ignoring"]["converges"]
    assert d["multiloop_ignoring"]["diverged_at_trial"] is not None
    for name in NAMES:
        if d[name]["converges"]:  # E3 on the FRF holds: sufficient for convergence
            assert d[name]["diverged_at_trial"] is None, name
            e = np.array(d[name]["error_norm"])
            assert e[-1] < 0.05 * e[0], name
    assert d["mimo_zpetc"]["converges"] and d["multiloop_robust"]["converges"]


def test_trial_zero_has_no_feedforward(study):
    """All designs start from f = 0, so trial 0's error is the same for all of them."""
    _, s, _ = study
    e0 = [s["designs"][n]["error_norm"][0] for n in NAMES]
    assert np.allclose(e0, e0[0], rtol=1e-12)


def test_existing_output_folder_is_announced_not_wiped(tmp_path):
    from mimoilc.io import prepare_output_dir

    keep = tmp_path / "user_notes.txt"
    keep.write_text("mine")
    said = []
    prepare_output_dir(tmp_path, said.append)
    assert said and "already exists" in said[0]
    assert keep.read_text() == "mine"
