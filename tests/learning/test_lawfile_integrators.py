"""The law file stores the integrator factor of an integrating loop's law (schema version 2):
criteria on a loaded law are those of the design (factored ``L SP = L~ G~``, exact at w = 0),
old (schema-1) files still load, and a damaged factor is refused."""

from __future__ import annotations

import numpy as np
import pytest

from mimoilc.analysis.criteria import criterion, e3
from mimoilc.core.filters import ZeroPhaseFilter
from mimoilc.core.integrators import split_integrators
from mimoilc.errors import FileFormatError
from mimoilc.learning import LtiLaw, load_law, save_law
from mimoilc.learning.lawfile import INTEGRATOR_FIELDS, SCHEMA_VERSION
from mimoilc.methods import design

W = np.concatenate([[0.0], np.geomspace(1e-7, 1e-3, 9), np.linspace(0.01, np.pi, 40)])


@pytest.fixture(scope="module")
def pid_law(pid_stage):
    sp = pid_stage.SP
    d = design(sp, "mimo-zpetc")
    assert d.filter.integrators is not None  # the PID stage integrates in both loops
    Q = ZeroPhaseFilter.butterworth(2, 0.3, 2, sp.Ts)
    return sp, LtiLaw(d.filter, Q, method="mimo-zpetc")


@pytest.mark.parametrize("suffix", [".npz", ".mat"])
def test_loaded_law_gives_the_design_criteria(tmp_path, pid_law, suffix):
    sp, law = pid_law
    path = save_law(tmp_path / f"law{suffix}", law)
    back = load_law(path)
    assert back.L.integrators.multiplicity == law.L.integrators.multiplicity
    ref = e3(sp, law.L, law.Q, W)
    got = e3(sp, back.L, back.Q, W)
    np.testing.assert_array_equal(got.values, ref.values)  # same arrays, same arithmetic
    assert np.all(np.isfinite(got.values))
    # at w = 0 (Q(1) = 1) the factored form is sigma_max(I - L~(1) G~(1)), computed here
    gt, _ = split_integrators(sp)
    Lt = back.L.tilde
    M = np.eye(2) - Lt.freqresp([0.0])[0] @ gt.freqresp([0.0])[0]
    assert got.values[0] == pytest.approx(np.linalg.svd(M, compute_uv=False)[0], rel=0,
                                          abs=1e-9)
    # the criterion the CLI reports (refined on the model) agrees as well
    a = criterion("E3", sp, law.L, law.Q)
    b = criterion("E3", sp, back.L, back.Q)
    assert b.max == a.max and b.worst_w == a.worst_w


def test_factor_is_in_the_file_and_schema_is_2(tmp_path, pid_law):
    _, law = pid_law
    path = save_law(tmp_path / "law.npz", law)
    with np.load(path) as z:
        assert set(INTEGRATOR_FIELDS) <= set(z.files)
        assert float(z["schema_version"]) == SCHEMA_VERSION == 2
        np.testing.assert_array_equal(z["Ltilde_A"], law.L.lbar_tilde.A)
        assert z["integrator_multiplicity"].tolist() == [1.0, 1.0]


def test_schema_1_file_without_factor_still_loads(tmp_path, pid_law):
    """A file written before the factor was stored: L loads (running sums and all), Q too."""
    _, law = pid_law
    path = save_law(tmp_path / "law.npz", law)
    with np.load(path) as z:
        fields = {k: z[k] for k in z.files if k not in INTEGRATOR_FIELDS}
    fields["schema_version"] = np.float64(1)
    old = tmp_path / "old.npz"
    np.savez(old, **fields)
    back = load_law(old)
    assert back.L.integrators is None
    np.testing.assert_array_equal(back.L.lbar.A, law.L.lbar.A)
    e = np.random.default_rng(0).standard_normal((50, 2))
    np.testing.assert_array_equal(back.update(np.zeros((50, 2)), e, 0),
                                  law.update(np.zeros((50, 2)), e, 0))


def test_damaged_or_incomplete_factor_is_refused(tmp_path, pid_law):
    _, law = pid_law
    path = save_law(tmp_path / "law.npz", law)
    with np.load(path) as z:
        fields = {k: z[k] for k in z.files}
    bad = dict(fields)
    del bad["Ltilde_C"]
    np.savez(tmp_path / "inc.npz", **bad)
    with pytest.raises(FileFormatError, match="incomplete integrator factor .*Ltilde_C"):
        load_law(tmp_path / "inc.npz")
    bad = dict(fields, Ltilde_D=fields["Ltilde_D"] + 1.0)
    np.savez(tmp_path / "edit.npz", **bad)
    with pytest.raises(FileFormatError, match="does not reproduce L"):
        load_law(tmp_path / "edit.npz")
    bad = dict(fields, integrator_multiplicity=np.array([1.0, 0.5]))
    np.savez(tmp_path / "mult.npz", **bad)
    with pytest.raises(FileFormatError, match="integrator_multiplicity"):
        load_law(tmp_path / "mult.npz")


def test_campaign_keeps_the_factor(tmp_path, pid_law):
    from mimoilc.learning.campaign import Campaign

    _, law = pid_law
    c = Campaign.create(tmp_path / "c", law, 40)
    c.close()
    with Campaign.open(tmp_path / "c") as c2:
        assert c2.law.L.integrators.multiplicity == (1, 1)
        np.testing.assert_array_equal(c2.law.L.lbar_tilde.B, law.L.lbar_tilde.B)
