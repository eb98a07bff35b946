"""The studies' shared report: one record type for both studies, atomic files, the manifest."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mimoilc import PreviewFilter, StateSpaceModel, ZeroPhaseFilter
from mimoilc.analysis import criteria
from mimoilc.analysis.lifted import lifted_model, lifted_preview, lifted_zero_phase
from mimoilc.analysis.trials import IlcProblem, run_trials
from mimoilc.errors import FileFormatError
from mimoilc.studies.report import FINITE_N, DesignRecord, RunOutputs, design_record

TS = 1e-3


def _design():
    g = StateSpaceModel.from_zpk([], [0.5], 0.5, TS)  # DC gain 1
    L = PreviewFilter(StateSpaceModel.gain(1.0, TS))
    Q = ZeroPhaseFilter.butterworth(2, 0.5, 1, TS)
    r = np.sin(np.linspace(0, 6, 60))[:, None]
    prob = IlcProblem(g, r)
    h = run_trials(prob, L, Q, 5)
    c = criteria.e3(g, L, Q, np.linspace(0, np.pi, 200))
    return g, L, Q, prob, h, c


def test_record_has_both_units_and_the_finite_trial_verdict():
    g, L, Q, prob, h, c = _design()
    rec = design_record(L, Q, c, h, finite_model=g, extra={"gamma": 0.5})
    d = rec.as_dict()
    assert d["q_cutoff_hz"] == pytest.approx(d["q_cutoff_rad_per_sample"] / (2 * np.pi * TS))
    assert d["finite_trial_n"] == FINITE_N
    # the spectral radius of the lifted map Q_N (I - L_N G_N), formed densely here
    N = FINITE_N
    A = lifted_zero_phase(Q, N) @ (np.eye(N) - lifted_preview(L, N) @ lifted_model(g, N))
    ref = float(np.max(np.abs(np.linalg.eigvals(A))))
    assert d["finite_trial_spectral_radius"] == pytest.approx(ref, rel=1e-9)
    assert d["gamma"] == 0.5
    assert d["error_norm"] == [float(x) for x in h.error_norm]
    assert d["criterion_holds"] == bool(c.max < 1)
    assert set(d) >= set(DesignRecord.__dataclass_fields__) - {"extra"}


def test_reused_finite_verdict_is_not_recomputed():
    g, L, Q, prob, h, c = _design()
    d = design_record(L, Q, c, h, finite_n=7, finite_spectral_radius=0.25).as_dict()
    assert (d["finite_trial_n"], d["finite_trial_spectral_radius"]) == (7, 0.25)


def test_manifest_lists_files_and_only_they_are_replaced(tmp_path):
    user = tmp_path / "my_notes.txt"
    user.write_text("mine")
    run = RunOutputs(tmp_path, lambda s: None)
    with run.path("a.csv") as tmp:
        tmp.write_text("1")
    with run.path("stale.png") as tmp:
        tmp.write_text("x")
    s = run.write_manifest({"value": float("nan")})
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["manifest"] == ["a.csv", "stale.png", "summary.json"]
    assert on_disk["value"] is None and s["manifest"] == on_disk["manifest"]
    said = []
    run2 = RunOutputs(tmp_path, said.append)  # the next run removes what the last one wrote
    assert not (tmp_path / "stale.png").exists() and not (tmp_path / "a.csv").exists()
    assert user.read_text() == "mine"
    assert any("removed 2 file(s)" in x for x in said)
    with run2.path("a.csv") as tmp:
        tmp.write_text("2")
    run2.write_manifest({})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "my_notes.txt", "summary.json"]


def test_manifest_names_outside_the_folder_are_ignored(tmp_path):
    outside = tmp_path / "outside.txt"
    outside.write_text("keep")
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "summary.json").write_text(json.dumps({"manifest": ["../outside.txt", "/etc/x"]}))
    RunOutputs(run_dir, lambda s: None)
    assert outside.read_text() == "keep"


def test_unreadable_previous_summary_is_refused(tmp_path):
    (tmp_path / "summary.json").write_text("{not json")
    with pytest.raises(FileFormatError):
        RunOutputs(tmp_path, lambda s: None)


def test_failed_write_leaves_no_file(tmp_path):
    run = RunOutputs(tmp_path, lambda s: None)
    with pytest.raises(RuntimeError), run.path("fig.png") as tmp:
        tmp.write_text("half")
        raise RuntimeError("plot failed")
    assert list(tmp_path.iterdir()) == [] and run.files == []
