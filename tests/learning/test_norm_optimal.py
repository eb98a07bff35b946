"""Norm-optimal ILC: the O(N) Riccati solution against the dense lifted normal equations, the
lifted solve against an independently built G, the monotone cost on the design model, the law
file and the design method."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import naive_lifted, naive_simulate, random_stable_model

import mimoilc as mi
from mimoilc.errors import OptionError, ResourceError, ShapeError
from mimoilc.learning.law import LAW_TYPES
from mimoilc.learning.norm_optimal import NormOptimalLaw, RiccatiSolver, lifted_update
from mimoilc.learning.norm_optimal_design import change_weight_basis, design_norm_optimal

EPS = np.finfo(float).eps


def dense_system(m, N, we, wd, wf):
    G = naive_lifted(m, N)
    We = np.diag(np.tile(we, N))
    M = G.T @ We @ G + np.diag(np.tile(wd + wf, N))
    return G, We, M


@pytest.mark.parametrize("n,p,q,N,with_d", [(4, 2, 2, 40, True), (5, 3, 2, 50, False),
                                            (3, 2, 3, 30, True), (0, 2, 2, 12, True),
                                            (1, 1, 1, 25, False)])
def test_lifted_update_solves_the_normal_equations(rng, n, p, q, N, with_d):
    m = (random_stable_model(rng, n, p, q, with_d=with_d) if n
         else mi.StateSpaceModel.gain(rng.standard_normal((p, q)), 1e-3))
    we, wd, wf = rng.uniform(0.5, 2, p), rng.uniform(0.1, 1, q), rng.uniform(0, 0.5, q)
    f, e = rng.standard_normal((N, q)), rng.standard_normal((N, p))
    G, We, M = dense_system(m, N, we, wd, wf)
    df = lifted_update(m, f, e, we, wd, wf).ravel()
    rhs = G.T @ We @ e.ravel() - np.tile(wf, N) * f.ravel()
    assert np.linalg.norm(M @ df - rhs) <= 1e3 * EPS * np.linalg.norm(M, 2) * np.linalg.norm(df)


@pytest.mark.parametrize("seed", range(6))
def test_riccati_equals_lifted_on_random_mimo(seed):
    rng = np.random.default_rng(seed)
    n, p, q = int(rng.integers(1, 7)), int(rng.integers(1, 4)), int(rng.integers(1, 4))
    N = int(rng.integers(20, 90))
    m = random_stable_model(rng, n, p, q, radius=float(rng.uniform(0.5, 0.98)),
                            with_d=bool(seed % 2))
    we, wd = rng.uniform(0.2, 3, p), rng.uniform(0.05, 2, q)
    wf = rng.uniform(0, 0.3, q) if seed % 3 else np.zeros(q)
    f, e = rng.standard_normal((N, q)), rng.standard_normal((N, p))
    _, _, M = dense_system(m, N, we, wd, wf)
    ref = lifted_update(m, f, e, we, wd, wf)
    solver = RiccatiSolver(m, N, we, wd, wf)
    out = solver.update(f, e)
    rel = np.linalg.norm(out - ref) / np.linalg.norm(ref)
    cond = np.linalg.cond(M)
    assert rel <= max(1e-12, 1e3 * EPS * cond)
    if cond < 1e4:  # well-conditioned weights
        assert rel <= 1e-8


def test_riccati_stationary_part_and_tail(rng):
    """A trial longer than the gains' transient: both the LTI sweeps and the tail loop run."""
    m = random_stable_model(rng, 4, 2, 2, radius=0.8)
    N = 400
    solver = RiccatiSolver(m, N, [1, 2], [0.5, 0.3], [0.0, 0.1])
    assert 0 < solver.n_tail < N
    f, e = rng.standard_normal((N, 2)), rng.standard_normal((N, 2))
    ref = lifted_update(m, f, e, [1, 2], [0.5, 0.3], [0.0, 0.1])
    assert np.linalg.norm(solver.update(f, e) - ref) <= 1e-9 * np.linalg.norm(ref)


@pytest.mark.parametrize("seed", range(4))
def test_cost_does_not_increase_on_the_design_model(seed):
    rng = np.random.default_rng(100 + seed)
    p, q = 2, 2
    m = random_stable_model(rng, 5, p, q, radius=0.9, with_d=bool(seed % 2))
    N = 150
    we, wd = rng.uniform(0.5, 2, p), rng.uniform(0.01, 1, q)
    wf = rng.uniform(0, 0.2, q) if seed % 2 else np.zeros(q)
    law = NormOptimalLaw(m, N, we, wd, wf)
    e0 = np.cumsum(rng.standard_normal((N, p)), axis=0)
    f = np.zeros((N, q))
    costs = []
    for j in range(12):
        e = e0 - naive_simulate(m.A, m.B, m.C, m.D, f)
        costs.append(np.sum(we * e ** 2) + np.sum(wf * f ** 2))
        f = law.update(f, e, j)
    costs = np.array(costs)
    assert np.all(np.diff(costs) <= 1e-10 * costs[0])
    assert costs[-1] < 0.8 * costs[0]  # and it learns


def test_law_fields_round_trip_and_law_file(tmp_path, rng):
    m = random_stable_model(rng, 3, 2, 1)
    law = NormOptimalLaw(m, 60, [1.0, 0.5], 0.2, 0.01, e_names=("x", "y"), f_units=("N",))
    assert LAW_TYPES["norm-optimal"] is NormOptimalLaw
    back = NormOptimalLaw.from_fields(law.to_fields())
    f, e = rng.standard_normal((60, 1)), rng.standard_normal((60, 2))
    np.testing.assert_array_equal(back.update(f, e, 0), law.update(f, e, 0))
    assert back.n_samples == 60 and back.e_names == ("x", "y") and back.f_units == ("N",)
    from mimoilc.learning.lawfile import load_law, save_law

    save_law(tmp_path / "law.npz", law)
    loaded = load_law(tmp_path / "law.npz")
    assert isinstance(loaded, NormOptimalLaw)
    np.testing.assert_array_equal(loaded.update(f, e, 3), law.update(f, e, 3))


def test_lifted_solver_option_matches_riccati(rng):
    m = random_stable_model(rng, 3, 1, 1)
    a = NormOptimalLaw(m, 40, 1.0, 0.1, solver="lifted")
    b = NormOptimalLaw(m, 40, 1.0, 0.1)
    f, e = rng.standard_normal((40, 1)), rng.standard_normal((40, 1))
    np.testing.assert_allclose(a.update(f, e, 0), b.update(f, e, 0), rtol=0, atol=1e-10)


def test_bad_input_is_refused(rng):
    m = random_stable_model(rng, 2, 2, 2)
    with pytest.raises(OptionError):
        NormOptimalLaw(m, 10, 1.0, [0.1, 0.2, 0.3])
    with pytest.raises(OptionError):
        NormOptimalLaw(m, 10, 1.0, [-0.1, 0.2])
    with pytest.raises(OptionError):
        NormOptimalLaw(m, 10, 1.0, 0.0, 0.0)
    law = NormOptimalLaw(m, 10)
    with pytest.raises(ShapeError):
        law.update(np.zeros((11, 2)), np.zeros((11, 2)), 0)
    with pytest.raises(ResourceError):  # refused before allocating ~ 10^13 bytes
        lifted_update(m, np.zeros((10**6, 2)), np.zeros((10**6, 2)))
    with pytest.raises(mi.errors.UnstableSystemError):
        NormOptimalLaw(mi.StateSpaceModel([[1.1]], [[1]], [[1]], [[0]], 1e-3), 10)


def test_design_defaults_and_gain_bound(rng):
    m = random_stable_model(rng, 4, 2, 2, radius=0.9)
    N = 60
    we = np.array([1.0, 4.0])
    basis = change_weight_basis(m, we)
    G = naive_lifted(m, N)
    for j in range(2):  # the bound holds for the lifted column block of every length
        Gj = G[:, j::2]
        lam = np.max(np.linalg.eigvalsh(Gj.T @ (np.tile(we, N)[:, None] * Gj)))
        assert lam <= basis[j] * (1 + 1e-6)
    d = design_norm_optimal(m, N, weight_error=we)
    np.testing.assert_allclose(d.weight_change, 0.1 * basis)
    np.testing.assert_array_equal(d.weight_input, [0.0, 0.0])
    assert 0 < d.contraction_fastest <= d.contraction_slowest < 1
    assert d.contraction_lifted is not None and d.contraction_lifted < 1


def test_design_contraction_matches_simulated_rate(rng):
    """The exact lifted factor bounds, and is approached by, the per-trial ratio of
    ||f_j - f_inf||_Wd on the design model."""
    # minimum phase and biproper: G is well conditioned for every N (an unstable zero would
    # give singular values decaying like |z|^-N, directions that practically cannot be learnt)
    m = mi.StateSpaceModel.from_zpk([0.5, -0.3], [0.7, 0.4], 1.0, 1e-3)
    N = 80
    d = design_norm_optimal(m, N, weight_change=5.0)
    G = naive_lifted(m, N)
    e0 = rng.standard_normal(N)
    finf = np.linalg.solve(G.T @ G, G.T @ e0)
    f = np.zeros(N)
    ratios = []
    for j in range(20):
        e = e0 - G @ f
        f1 = d.law.update(f[:, None], e[:, None], j)[:, 0]
        ratios.append(np.linalg.norm(f1 - finf) / np.linalg.norm(f - finf))
        f = f1
    assert np.all(np.array(ratios) <= d.contraction_lifted + 1e-9)
    assert max(ratios) >= 0.9 * d.contraction_lifted


def test_design_registry_and_options(rng):
    m = random_stable_model(rng, 2, 1, 1)
    d = mi.design(m, "norm-optimal", trial_length=30, weight_change=0.3)
    assert d.law.n_samples == 30 and d.weight_change[0] == 0.3
    spec = mi.methods.method_spec("norm-optimal")
    assert not spec.lti and not spec.uses_preview
    with pytest.raises(OptionError):
        mi.design(m, "norm-optimal")
    with pytest.raises(OptionError):
        mi.design(m, "norm-optimal", trial_length=30, preview=2)


def test_cli_design_save_and_campaign_simulate_with_noise(tmp_path, capsys):
    import json

    from mimoilc.cli import main
    from mimoilc.learning.lawfile import load_law
    from mimoilc.studies.example7.model import example7_plant

    g = example7_plant()
    plant = tmp_path / "ex7.npz"
    np.savez(plant, A=g.A, B=g.B, C=g.C, D=g.D, Ts=g.Ts)
    law_file = tmp_path / "law.npz"
    assert main(["design", str(plant), "--method", "norm-optimal", "--trial-length", "120",
                 "--weight-change", "0.2", "0.3", "--save", str(law_file), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["weight_change"] == [0.2, 0.3] and out["weight_error"] == [1.0, 1.0]
    assert 0 < out["contraction_fastest"] <= out["contraction_slowest"] < 1
    law = load_law(law_file)
    assert isinstance(law, NormOptimalLaw) and law.n_samples == 120
    np.testing.assert_array_equal(law.weight_change, [0.2, 0.3])
    assert main(["design", str(plant), "--method", "norm-optimal"]) == 2  # no --trial-length
    capsys.readouterr()
    norms = []
    for name in ("c1", "c2"):
        assert main(["campaign", "init", str(tmp_path / name), "--law", str(law_file),
                     "--trial-length", "120"]) == 0
        assert main(["campaign", "simulate", str(tmp_path / name), "--plant", str(plant),
                     "--trials", "4", "--noise-std", "0.01", "--disturbance-std", "0.02",
                     "--disturbance-filter", "SP", "--seed", "5", "--json"]) == 0
        capsys.readouterr()
        assert main(["campaign", "status", str(tmp_path / name), "--json"]) == 0
        norms.append(json.loads(capsys.readouterr().out)["error_norm"])
    assert norms[0] == norms[1] and norms[0][-1] < 0.5 * norms[0][0]
