"""The comparison engine of frequency-domain designs against norm-optimal ILC, on a small SISO
problem with a model error (fast; the study-sized runs are the stand-alone entries)."""

from __future__ import annotations

import numpy as np

from mimoilc import PreviewFilter, StateSpaceModel, ZeroPhaseFilter
from mimoilc.analysis.noise import TrialNoise, white_noise
from mimoilc.analysis.trials import IlcProblem, run_trials
from mimoilc.studies.compare_norm_optimal import (
    compare_with_norm_optimal,
    norm_optimal_e3,
    table_markdown,
)

TS = 1e-3


def test_norm_optimal_e3_closed_form_siso():
    g = StateSpaceModel.from_zpk([0.0], [0.8, 0.5], 0.2, TS)
    w = np.linspace(0, np.pi, 50)
    G = g.freqresp(w)
    got = norm_optimal_e3(G, G, np.ones(1), np.array([0.3]), np.zeros(1))
    np.testing.assert_allclose(got, 0.3 / (np.abs(G[:, 0, 0]) ** 2 + 0.3), rtol=1e-12)
    # with an input weight: 1 - (|G|^2 + wf) / (|G|^2 + wd + wf)
    got = norm_optimal_e3(G, G, np.ones(1), np.array([0.3]), np.array([0.1]))
    np.testing.assert_allclose(got, 0.3 / (np.abs(G[:, 0, 0]) ** 2 + 0.4), rtol=1e-12)


def test_compare_matches_robustness_and_reports(tmp_path):
    model = StateSpaceModel.from_zpk([0.0], [0.8, 0.5], 0.2, TS)
    true = StateSpaceModel.from_zpk([0.0], [0.82, 0.45, 0.3], 0.2 * 0.7, TS)  # extra lag
    r = np.sin(np.linspace(0, 2 * np.pi, 300)) ** 2
    prob = IlcProblem(true, r[:, None])
    dc = 0.2 / ((1 - 0.8) * (1 - 0.5))
    L = PreviewFilter(StateSpaceModel.gain(0.5 / dc, TS), 1)
    Q = ZeroPhaseFilter.butterworth(2, 0.3, 1, TS)
    w = np.linspace(0, np.pi, 400)
    h = run_trials(prob, L, Q, 15)
    noise = TrialNoise(white_noise(1e-3, 1), white_noise(1e-3, 1))
    res = compare_with_norm_optimal(prob, model, w, true.freqresp(w), {"lti": (L, Q, h)}, 15,
                                    reference="lti", match=True, out_dir=tmp_path,
                                    prefix="t_", say=lambda s: None, noise=noise)
    rows = {r["design"]: r for r in res["table"]}
    lti, no = rows["lti"], rows["norm-optimal"]
    assert lti["asymptotic_error_norm"] == h.error_norm[-1]
    j = lti["trials_to_2x_asymptote"]
    assert h.error_norm[j] <= 2 * h.error_norm[-1] and (j == 0 or
                                                        h.error_norm[j - 1] > 2 * h.error_norm[-1])
    assert no["e3_on_check"] <= lti["e3_on_check"] * (1 + 1e-12)  # matched robustness
    assert no["noise_rms_floor"][0] >= no["noise_rms_no_learning"][0]
    assert sorted(res["figures"]) == sorted(p.name for p in tmp_path.iterdir())
    assert "| norm-optimal |" in table_markdown(res["table"])
