"""Law files: exact round trips of L and Q (squared, passes, diagonal), old filter files, refusals.

References are independent: the update is compared with a naive ``Q (f + L e)`` built from
dense lifted matrices written here from scipy's Butterworth coefficients, not from the library.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.io
import scipy.linalg
import scipy.signal
from conftest import random_stable_model

from mimoilc import (
    FileFormatError,
    LtiLaw,
    PreviewFilter,
    ShapeError,
    StateSpaceModel,
    ZeroPhaseFilter,
    load_law,
    run_trials,
    save_filter,
    save_law,
)
from mimoilc.analysis.trials import IlcProblem
from mimoilc.core.filters import DiagonalZeroPhaseFilter
from mimoilc.learning import LearningLaw


def _toeplitz(h):
    return scipy.linalg.toeplitz(h, np.r_[h[0], np.zeros(h.size - 1)])


def _dense_q(b_list, a_list, passes, N):
    """T^T T or T T^T of a cascade of (b, a) sections, from an impulse through scipy.lfilter."""
    imp = np.zeros(N)
    imp[0] = 1.0
    h = imp
    for b, a in zip(b_list, a_list, strict=True):
        h = scipy.signal.lfilter(b, a, h)
    T = _toeplitz(h)
    return T @ T.T if passes == "backward-forward" else T.T @ T


@pytest.fixture
def siso_L(rng):
    return PreviewFilter(random_stable_model(rng, 3, 1, 1, Ts=1e-3, radius=0.8), 2)


@pytest.mark.parametrize("suffix", [".npz", ".mat", ".NPZ"])
@pytest.mark.parametrize("squared", [False, True])
@pytest.mark.parametrize("passes", ["forward-backward", "backward-forward"])
def test_round_trip_is_exact_and_update_matches_dense(tmp_path, rng, siso_L, suffix, squared,
                                                      passes):
    Q = ZeroPhaseFilter.butterworth(2, 0.3, 1, 1e-3, passes, squared)
    law = LtiLaw(siso_L, Q, "test", f_names=["u"], f_units=["N"], e_names=["y"],
                 e_units=["m"], provenance={"plant_sha256": "ab" * 32, "opts": {"k": [1, 2]}})
    path = save_law(tmp_path / f"law{suffix}", law)
    assert [p.name for p in tmp_path.iterdir()] == [f"law{suffix}"]  # exactly there, no temp
    back = load_law(path)
    assert isinstance(back, LtiLaw) and back.law_type == "lti"
    assert back.Q.order == 2 and back.Q.cutoff == 0.3 and back.Q.is_squared == squared
    assert back.Q.passes == passes and back.method == "test"
    assert back.f_names == ("u",) and back.e_units == ("m",)
    assert back.provenance == {"plant_sha256": "ab" * 32, "opts": {"k": [1, 2]}}
    np.testing.assert_array_equal(back.L.lbar.A, siso_L.lbar.A)
    assert back.L.preview == 2
    # the update against dense matrices built from scipy's own Butterworth coefficients
    N = 60
    f, e = rng.standard_normal((N, 1)), rng.standard_normal((N, 1))
    b, a = scipy.signal.butter(2, 0.3 / np.pi)
    k = 2 if squared else 1
    QN = _dense_q([b] * k, [a] * k, passes, N)
    lb = siso_L.lbar
    y = np.array([lb.C @ np.linalg.matrix_power(lb.A, j - 1) @ lb.B if j else lb.D
                  for j in range(N)])[:, 0, 0]
    LN = _toeplitz(y)
    LN = np.r_[LN[2:], np.zeros((2, N))]  # preview 2, zero padding at the tail
    ref = QN @ (f[:, 0] + LN @ e[:, 0])
    np.testing.assert_allclose(back.update(f, e, 0)[:, 0], ref, rtol=1e-9, atol=1e-12)


def test_squared_tuning_is_rebuilt_exactly(rng):
    """tune_q(squared=True) keeps the prototype order: the properties rebuild the same Q."""
    from mimoilc import tune_q

    g = StateSpaceModel.from_zpk([], [0.5], 0.5, 1.0)
    L = PreviewFilter(StateSpaceModel.gain(0.9, 1.0))
    t = tune_q(g, L, 2, squared=True)
    assert t.order == 2 and t.filter.order == 2 and t.filter.is_squared
    rebuilt = ZeroPhaseFilter.butterworth(t.filter.order, t.filter.cutoff, 1, 1.0,
                                          squared=t.filter.is_squared)
    np.testing.assert_array_equal(rebuilt.sos, t.filter.sos)


def test_diagonal_q_round_trip_and_update(tmp_path, rng):
    L = PreviewFilter(random_stable_model(rng, 4, 2, 2, Ts=1e-3, radius=0.8), 1)
    Q = DiagonalZeroPhaseFilter.butterworth([1, 3], [0.2, 0.5], 1e-3, "backward-forward")
    law = LtiLaw(L, Q)
    back = load_law(save_law(tmp_path / "d.mat", law))
    assert back.describe_q() == {"q_type": "diagonal-butterworth", "q_order": [1, 3],
                                 "q_cutoff": [0.2, 0.5], "q_squared": False,
                                 "q_passes": "backward-forward"}
    N = 40
    f, e = rng.standard_normal((N, 2)), rng.standard_normal((N, 2))
    x = f + L.apply(e)
    for i, (o, c) in enumerate([(1, 0.2), (3, 0.5)]):
        b, a = scipy.signal.butter(o, c / np.pi)
        np.testing.assert_allclose(back.update(f, e, 3)[:, i],
                                   _dense_q([b], [a], "backward-forward", N) @ x[:, i],
                                   rtol=1e-9, atol=1e-12)


def test_update_is_run_trials_update(rng):
    """The law's update is the trial simulation's: the same f_1 bit for bit."""
    sp = random_stable_model(rng, 3, 1, 1, Ts=1e-3, radius=0.8)
    L = PreviewFilter(StateSpaceModel.gain(0.3, 1e-3))
    Q = ZeroPhaseFilter.butterworth(2, 0.4, 1, 1e-3)
    r = rng.standard_normal((50, 1))
    h = run_trials(IlcProblem(sp, r), L, Q, n_trials=1)
    law = LtiLaw(L, Q)
    np.testing.assert_array_equal(law.update(h.feedforwards[0], h.errors[0], 0),
                                  h.feedforwards[1])


def test_old_filter_file_loads_with_identity_q(tmp_path, siso_L):
    path = save_filter(tmp_path / "L.npz", siso_L)
    law = load_law(path)
    assert isinstance(law, LtiLaw) and law.Q is None and law.L.preview == 2
    # MATLAB-style .mat with only the filter fields
    scipy.io.savemat(tmp_path / "L.mat", {k: np.asarray(v, float)
                                          for k, v in siso_L.to_npz_dict().items()})
    assert load_law(tmp_path / "L.mat").Q is None


def test_file_fields_are_documented(tmp_path, siso_L):
    law = LtiLaw(siso_L, ZeroPhaseFilter.butterworth(3, 0.2, 1, 1e-3, squared=True))
    raw = dict(np.load(save_law(tmp_path / "l.npz", law)))
    assert str(raw["law_type"]) == "lti" and int(raw["schema_version"]) == 2
    assert str(raw["q_type"]) == "butterworth" and float(raw["q_order"]) == 3
    assert float(raw["q_squared"]) == 1.0 and str(raw["q_passes"]) == "forward-backward"
    assert json.loads(str(raw["provenance"])) == {}


def test_unknown_law_type_and_newer_schema_are_refused(tmp_path, siso_L):
    fields = {k: np.asarray(v, float) for k, v in siso_L.to_npz_dict().items()}
    np.savez(tmp_path / "u.npz", law_type="norm-optimal-v9", **fields)
    with pytest.raises(FileFormatError, match="unknown law type 'norm-optimal-v9'"):
        load_law(tmp_path / "u.npz")
    np.savez(tmp_path / "v.npz", law_type="lti", schema_version=99, **fields)
    with pytest.raises(FileFormatError, match="newer"):
        load_law(tmp_path / "v.npz")
    np.savez(tmp_path / "n.npz", x=1.0)
    with pytest.raises(FileFormatError, match="not a law file"):
        load_law(tmp_path / "n.npz")
    np.savez(tmp_path / "q.npz", law_type="lti", q_type="chebyshev", **fields)
    with pytest.raises(FileFormatError, match="chebyshev"):
        load_law(tmp_path / "q.npz")


def test_save_refuses_bad_suffix_and_leaves_old_file(tmp_path, siso_L, monkeypatch):
    law = LtiLaw(siso_L)
    with pytest.raises(FileFormatError, match=".npz or .mat"):
        save_law(tmp_path / "law.txt", law)
    assert list(tmp_path.iterdir()) == []
    path = save_law(tmp_path / "law.npz", law)
    before = path.read_bytes()

    def boom(*a, **k):
        raise OSError("No space left on device")

    monkeypatch.setattr(np, "savez", boom)
    with pytest.raises(OSError, match="No space"):
        save_law(path, LtiLaw(siso_L, ZeroPhaseFilter.butterworth(1, 0.1, 1, 1e-3)))
    assert path.read_bytes() == before and [p.name for p in tmp_path.iterdir()] == ["law.npz"]


def test_law_validation(siso_L):
    with pytest.raises(ShapeError, match="Q must be 1 x 1"):
        LtiLaw(siso_L, ZeroPhaseFilter.butterworth(1, 0.1, 2, 1e-3))
    with pytest.raises(ShapeError, match="f_names"):
        LtiLaw(siso_L, f_names=["a", "b"])
    with pytest.raises(ShapeError):
        LtiLaw(siso_L).update(np.zeros((5, 1)), np.zeros((4, 1)), 0)
    assert issubclass(LtiLaw, LearningLaw)


def test_cli_design_save_records_q_names_and_provenance(tmp_path, capsys):
    import hashlib

    from mimoilc.cli import main
    from mimoilc.studies.example7.model import example7_plant

    g = example7_plant()
    plant = tmp_path / "ex7.npz"
    np.savez(plant, A=g.A, B=g.B, C=g.C, D=g.D, Ts=g.Ts)
    save = tmp_path / "law.mat"
    code = main(["design", str(plant), "--method", "multiloop-zpetc", "--q-order", "2",
                 "--q-tune", "--q-squared", "--q-passes", "backward-forward", "--save",
                 str(save), "--f-names", "fx,fy", "--e-units", "m,m", "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    res = json.loads(out)
    law = load_law(save)
    assert law.f_names == ("fx", "fy") and law.e_units == ("m", "m") and law.e_names == ()
    assert law.Q.is_squared and law.Q.order == 2 and law.Q.passes == "backward-forward"
    assert law.Q.cutoff == res["q_cutoff_rad_per_sample"]
    assert law.provenance["plant_sha256"] == hashlib.sha256(plant.read_bytes()).hexdigest()
    assert law.provenance["design_options"]["criterion"] == "E3"
    assert law.method == "multiloop-zpetc"
    code = main(["design", str(plant), "--method", "multiloop-zpetc", "--q-order", "2",
                 "--q-tune", "--save", str(tmp_path / "x.npz"), "--f-names", "a"])
    _, err = capsys.readouterr()
    assert code == 2 and "--f-names needs 2" in err and not (tmp_path / "x.npz").exists()
