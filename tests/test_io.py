"""Plant and filter files: round trips (.npz, .mat, .json), P/C fields, and typed errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.io
from conftest import random_stable_model

from mimoilc import (
    ContinuousTimeError,
    FileFormatError,
    NonFiniteError,
    PreviewFilter,
    SamplingTimeError,
    ShapeError,
    StateSpaceModel,
    UnstableSystemError,
    closed_loop,
    load_filter,
    load_plant,
    save_filter,
)

W = np.linspace(0, np.pi, 101)


@pytest.mark.parametrize("suffix", [".npz", ".mat"])
def test_filter_round_trip(tmp_path, rng, suffix):
    L = PreviewFilter(random_stable_model(rng, 5, 2, 2, Ts=1e-3), 3)
    path = save_filter(tmp_path / f"L{suffix}", L)
    assert path.exists()
    back = load_filter(path)
    assert back.preview == 3 and back.Ts == 1e-3
    np.testing.assert_array_equal(back.lbar.A, L.lbar.A)
    np.testing.assert_array_equal(back.lbar.D, L.lbar.D)
    np.testing.assert_allclose(back.freqresp(W), L.freqresp(W), rtol=1e-14)
    # the documented field layout, read with the plain tools
    raw = scipy.io.loadmat(path) if suffix == ".mat" else dict(np.load(path))
    assert {"A", "B", "C", "D", "Ts", "preview"} <= set(raw)
    assert float(np.ravel(raw["preview"])[0]) == 3


def test_save_filter_refuses_other_suffix(tmp_path, rng):
    L = PreviewFilter(random_stable_model(rng, 2, 1, 1), 0)
    with pytest.raises(FileFormatError):
        save_filter(tmp_path / "L.txt", L)
    assert not (tmp_path / "L.txt").exists()


def test_load_plant_abcd_npz_mat_json(tmp_path, rng):
    g = random_stable_model(rng, 4, 2, 2, Ts=1e-3)
    fields = dict(A=g.A, B=g.B, C=g.C, D=g.D, Ts=g.Ts)
    np.savez(tmp_path / "p.npz", **fields)
    scipy.io.savemat(tmp_path / "p.mat", fields)  # what MATLAB's save() would write
    (tmp_path / "p.json").write_text(json.dumps({k: np.asarray(v).tolist()
                                                 for k, v in fields.items()}))
    for name in ("p.npz", "p.mat", "p.json"):
        m = load_plant(tmp_path / name)
        assert m.Ts == 1e-3 and m.shape == (2, 2)
        np.testing.assert_allclose(m.freqresp(W), g.freqresp(W), rtol=1e-12)


def test_load_plant_with_p_and_c_fields_closes_the_loop(tmp_path):
    Ts = 1e-3
    P = StateSpaceModel.from_zpk([], [0.9], 0.1, Ts).append(
        StateSpaceModel.from_zpk([], [0.8], 0.2, Ts))
    C = StateSpaceModel.gain([[2.0, 0.3], [0.2, 1.0]], Ts)
    f = {"Ts": Ts}
    for pre, m in (("P_", P), ("C_", C)):
        f.update({pre + k: getattr(m, k) for k in "ABCD"})
    scipy.io.savemat(tmp_path / "loop.mat", f)
    sp = load_plant(tmp_path / "loop.mat")
    Pw, Cw = P.freqresp(W), C.freqresp(W)
    np.testing.assert_allclose(sp.freqresp(W), np.linalg.solve(np.eye(2) + Pw @ Cw, Pw),
                               rtol=1e-9, atol=1e-12)
    assert closed_loop(P, C).SP.n_states == sp.n_states


def _write(tmp_path, name, **fields):
    path = tmp_path / name
    np.savez(path, **fields)
    return path


def test_load_plant_bad_content(tmp_path):
    A, B, C, D = 0.5 * np.eye(2), np.ones((2, 1)), np.ones((1, 2)), np.zeros((1, 1))
    cases = [
        (dict(A=A, B=B, C=C, D=D), FileFormatError, "Ts"),                       # no Ts
        (dict(A=A, B=B, C=C, Ts=1.0), FileFormatError, "D"),                     # no D
        (dict(A=A, B=B, C=C, D=D, Ts=0.0), ContinuousTimeError, "continuous"),   # Ts = 0
        (dict(A=A, B=B, C=C, D=D, Ts=-1.0), SamplingTimeError, "> 0"),
        (dict(A=A, B=B, C=C, D=D, Ts=np.nan), NonFiniteError, "Ts"),
        (dict(A=A * np.nan, B=B, C=C, D=D, Ts=1.0), NonFiniteError, "NaN"),
        (dict(A=A, B=np.ones((3, 1)), C=C, D=D, Ts=1.0), ShapeError, "shape"),
        (dict(A=A, B=B, C=C, D=D, Ts=[1.0, 2.0]), FileFormatError, "scalar"),
        (dict(P_A=A, P_B=B, P_C=C, P_D=D, Ts=1.0), FileFormatError, "C_A"),     # no controller
    ]
    for k, (fields, err, msg) in enumerate(cases):
        path = _write(tmp_path, f"bad{k}.npz", **fields)
        with pytest.raises(err, match=msg) as exc:
            load_plant(path)
        assert "\n" not in str(exc.value)


def test_load_plant_unstable_loop(tmp_path):
    f = dict(P_A=[[0.5]], P_B=[[1.0]], P_C=[[1.0]], P_D=[[0.0]],
             C_A=np.zeros((0, 0)), C_B=np.zeros((0, 1)), C_C=np.zeros((1, 0)), C_D=[[3.0]],
             Ts=1.0)
    with pytest.raises(UnstableSystemError):
        load_plant(_write(tmp_path, "u.npz", **f))


def test_unreadable_and_missing_files(tmp_path):
    with pytest.raises(FileFormatError, match="no such file"):
        load_plant(tmp_path / "nope.npz")
    (tmp_path / "junk.npz").write_bytes(b"this is not a zip archive")
    (tmp_path / "junk.mat").write_bytes(b"\x00\x01garbage")
    (tmp_path / "junk.json").write_text("{not json")
    (tmp_path / "list.json").write_text("[1, 2, 3]")
    (tmp_path / "p.txt").write_text("A = 1")
    for name in ("junk.npz", "junk.mat", "junk.json", "list.json", "p.txt"):
        with pytest.raises(FileFormatError):
            load_plant(tmp_path / name)
        with pytest.raises(FileFormatError):
            load_filter(tmp_path / name)


def test_load_filter_bad_content(tmp_path):
    base = dict(A=[[0.5]], B=[[1.0]], C=[[1.0]], D=[[0.0]], Ts=1.0)
    with pytest.raises(FileFormatError, match="preview"):
        load_filter(_write(tmp_path, "f1.npz", **base))
    for bad in (-1, 1.5):
        with pytest.raises(FileFormatError, match="preview"):
            load_filter(_write(tmp_path, "f2.npz", preview=bad, **base))
    with pytest.raises(ContinuousTimeError):
        load_filter(_write(tmp_path, "f3.npz", preview=1, **{**base, "Ts": 0.0}))


# ----------------------------------------------------------------------- reliability (issue 9)
def test_non_numeric_fields_give_typed_one_line_errors(tmp_path):
    """Text, MATLAB structs, cell arrays, complex matrices: FileFormatError naming the field."""
    base = dict(A=[[0.5]], B=[[1.0]], C=[[1.0]], D=[[0.0]], Ts=1.0)
    cases = [
        ({**base, "Ts": "1e-3"}, "'Ts' must be numeric, got text"),
        ({**base, "A": np.array([["a"]])}, "'A' must be numeric"),
        ({**base, "B": [[1.0 + 2.0j]]}, "'B' must be real, got complex"),
        ({**base, "Ts": True}, "'Ts' must be numeric"),
    ]
    for k, (fields, msg) in enumerate(cases):
        with pytest.raises(FileFormatError, match=msg) as exc:
            load_plant(_write(tmp_path, f"s{k}.npz", **fields))
        assert "\n" not in str(exc.value)
    scipy.io.savemat(tmp_path / "struct.mat", {**base, "Ts": {"dt": 1e-3}})
    with pytest.raises(FileFormatError, match="'Ts' must be numeric, got a MATLAB struct"):
        load_plant(tmp_path / "struct.mat")
    scipy.io.savemat(tmp_path / "cell.mat", {**base, "A": np.array([[0.5], ["x"]],
                                                                  dtype=object)})
    with pytest.raises(FileFormatError, match="'A' must be numeric"):
        load_plant(tmp_path / "cell.mat")
    # a complex matrix with zero imaginary part is a real matrix
    assert load_plant(_write(tmp_path, "r.npz", **{**base, "A": [[0.5 + 0j]]})).A[0, 0] == 0.5


def test_filter_preview_text_or_nan(tmp_path):
    base = dict(A=[[0.5]], B=[[1.0]], C=[[1.0]], D=[[0.0]], Ts=1.0)
    with pytest.raises(FileFormatError, match="'preview' must be numeric"):
        load_filter(_write(tmp_path, "p1.npz", preview="3", **base))
    with pytest.raises(FileFormatError, match="preview must be an integer"):
        load_filter(_write(tmp_path, "p2.npz", preview=np.nan, **base))


def test_frf_files_bad_content(tmp_path):
    from mimoilc.io import load_frf

    w = np.linspace(0, np.pi, 4)
    d = np.ones((4, 1, 1), dtype=complex)
    cases = [
        (dict(w=w, data=np.array(["1"] * 4), Ts=1.0), FileFormatError, "'data' must be numeric"),
        (dict(w=np.array(["0"] * 4), data=d, Ts=1.0), FileFormatError, "'w' must be numeric"),
        (dict(w=w, data_re=np.array(["1"] * 4), data_im=np.zeros(4), Ts=1.0), FileFormatError,
         "'data_re' must be numeric"),
        (dict(w=w, data=d, Ts="1"), FileFormatError, "'Ts' must be numeric"),
        (dict(freq_hz=w, data=d, Ts=0.0), ContinuousTimeError, "Ts = 0"),
        (dict(freq_hz=w, data=d, Ts=-1e-3), SamplingTimeError, "Ts must be > 0"),
    ]
    for k, (fields, err, msg) in enumerate(cases):
        with pytest.raises(err, match=msg):
            load_frf(_write(tmp_path, f"f{k}.npz", **fields))


def test_folder_random_bytes_and_pickles(tmp_path):
    (tmp_path / "d.npz").mkdir()
    with pytest.raises(FileFormatError, match="is a folder, not a file"):
        load_plant(tmp_path / "d.npz")
    (tmp_path / "r.npz").write_bytes(np.random.default_rng(0).bytes(500))
    with pytest.raises(FileFormatError, match="not an .npz archive"):
        load_plant(tmp_path / "r.npz")
    np.savez(tmp_path / "obj.npz", A=np.array([{"x": 1}], dtype=object), B=[[1.0]],
             C=[[1.0]], D=[[0.0]], Ts=1.0)
    with pytest.raises(FileFormatError, match="pickled"):
        load_plant(tmp_path / "obj.npz")
    (tmp_path / "b.json").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(FileFormatError, match="JSON"):
        load_plant(tmp_path / "b.json")


def test_unknown_fields_are_ignored_with_a_warning(tmp_path, rng):
    from mimoilc.io import UnknownFieldWarning

    g = random_stable_model(rng, 3, 1, 1, Ts=1e-3)
    (tmp_path / "p.json").write_text(json.dumps({"A": g.A.tolist(), "B": g.B.tolist(),
                                                 "C": g.C.tolist(), "D": g.D.tolist(),
                                                 "Ts": g.Ts, "notes": "rig 3",
                                                 "tags": ["a", 1]}))
    with pytest.warns(UnknownFieldWarning, match="'notes', 'tags'"):
        m = load_plant(tmp_path / "p.json")
    np.testing.assert_array_equal(m.A, g.A)


def test_save_filter_atomic_exact_name_and_failure_keeps_old(tmp_path, rng, monkeypatch):
    L = PreviewFilter(random_stable_model(rng, 2, 1, 1), 1)
    p = save_filter(tmp_path / "L.NPZ", L)
    assert p.name == "L.NPZ" and sorted(x.name for x in tmp_path.iterdir()) == ["L.NPZ"]
    assert load_filter(p).preview == 1
    before = p.read_bytes()

    def fail(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(np, "savez", fail)
    with pytest.raises(OSError):
        save_filter(p, PreviewFilter(random_stable_model(rng, 3, 1, 1), 2))
    assert p.read_bytes() == before and sorted(x.name for x in tmp_path.iterdir()) == ["L.NPZ"]
    with pytest.raises(OSError):
        save_filter(tmp_path / "missing" / "L.mat", L)
