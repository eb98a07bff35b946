"""FRF files through every route, non-numeric fields, and output paths that already exist.

The reference for the data is ``conftest.direct_freqresp`` (one dense solve per frequency) of a
random model with complex poles, so the imaginary part is far from zero and a flipped sign of
``data_im`` cannot go unnoticed. Each route writes the file with numpy/scipy/json directly
(not with mimoilc), reads it with :func:`mimoilc.io.load_frf` and compares.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.io
from conftest import direct_freqresp, random_stable_model

from mimoilc import PreviewFilter, StateSpaceModel
from mimoilc.errors import FileFormatError, MimoIlcError
from mimoilc.io import load_frf, load_plant, prepare_output_dir, save_filter

TS = 2e-3


@pytest.fixture
def measured(rng):
    m = random_stable_model(rng, 6, 2, 2, Ts=TS, radius=0.9)
    w = np.linspace(0.01, 3.0, 40)
    data = direct_freqresp(m.A, m.B, m.C, m.D, w)
    assert np.min(np.abs(data.imag[1:])) > 0 and np.max(np.abs(data.imag)) > 0.1
    return w, data


def _write(path, fields):
    if path.suffix == ".npz":
        np.savez(path, **fields)
    elif path.suffix == ".mat":
        scipy.io.savemat(path, fields)
    else:
        path.write_text(json.dumps({k: np.asarray(v).tolist() for k, v in fields.items()}))


def _grid_fields(route, w):
    return {"w": w} if route == "w" else {"freq_hz": w / (2 * np.pi * TS)}


@pytest.mark.parametrize("suffix", [".npz", ".mat"])
@pytest.mark.parametrize("grid", ["w", "freq_hz"])
def test_complex_data_route(tmp_path, measured, suffix, grid):
    w, data = measured
    path = tmp_path / f"frf{suffix}"
    _write(path, {"Ts": TS, "data": data, **_grid_fields(grid, w)})
    frf = load_frf(path)
    assert frf.Ts == TS
    np.testing.assert_allclose(frf.w, w, rtol=1e-12)
    np.testing.assert_allclose(frf.data, data, rtol=1e-12)


@pytest.mark.parametrize("suffix", [".npz", ".mat", ".json"])
@pytest.mark.parametrize("grid", ["w", "freq_hz"])
def test_real_and_imaginary_parts_route(tmp_path, measured, suffix, grid):
    w, data = measured
    path = tmp_path / f"frf{suffix}"
    _write(path, {"Ts": TS, "data_re": data.real, "data_im": data.imag, **_grid_fields(grid, w)})
    frf = load_frf(path)
    np.testing.assert_allclose(frf.w, w, rtol=1e-12)
    # the sign of the imaginary part: data, not its conjugate
    np.testing.assert_allclose(frf.data, data, rtol=1e-12)
    assert np.max(np.abs(frf.data - data.conj())) > 0.1


def test_hz_grid_is_converted_with_ts(tmp_path):
    # 50 Hz at Ts = 2 ms is w = 2 pi 50 2e-3 = 0.2 pi rad/sample
    path = tmp_path / "frf.npz"
    np.savez(path, Ts=TS, freq_hz=[50.0, 125.0], data=np.array([1.0 + 2j, 3.0 - 1j]))
    frf = load_frf(path)
    np.testing.assert_allclose(frf.w, [0.2 * np.pi, 0.5 * np.pi], rtol=1e-12)
    np.testing.assert_allclose(frf.freq_hz, [50.0, 125.0], rtol=1e-12)
    assert frf.shape == (1, 1)


@pytest.mark.parametrize("suffix", [".npz", ".json"])
def test_file_without_ts_is_refused(tmp_path, measured, suffix):
    w, data = measured
    path = tmp_path / f"frf{suffix}"
    _write(path, {"w": w, "data_re": data.real, "data_im": data.imag})
    with pytest.raises(FileFormatError, match="missing field Ts"):
        load_frf(path)


def test_missing_grid_and_missing_data(tmp_path, measured):
    w, data = measured
    path = tmp_path / "nogrid.npz"
    np.savez(path, Ts=TS, data=data)
    with pytest.raises(FileFormatError, match="missing frequency grid"):
        load_frf(path)
    path = tmp_path / "nodata.npz"
    np.savez(path, Ts=TS, w=w, data_re=data.real)  # data_im missing
    with pytest.raises(FileFormatError, match="missing field data"):
        load_frf(path)


@pytest.mark.parametrize("field,value", [("w", "0.1, 0.2"), ("Ts", "fast"),
                                         ("data_re", [["a"]])])
def test_non_numeric_frf_fields_are_refused(tmp_path, field, value):
    fields = {"Ts": TS, "w": [0.1, 0.2], "data_re": [1.0, 2.0], "data_im": [0.0, 1.0]}
    fields[field] = value
    path = tmp_path / "frf.json"
    path.write_text(json.dumps(fields))
    with pytest.raises(FileFormatError, match=f"{field}.*numeric"):
        load_frf(path)


def test_non_numeric_plant_field_is_refused(tmp_path):
    path = tmp_path / "plant.json"
    path.write_text(json.dumps({"A": "[[0.5]]", "B": [[1.0]], "C": [[1.0]], "D": [[0.0]],
                                "Ts": 1e-3}))
    with pytest.raises(FileFormatError, match="'A'.*numeric"):
        load_plant(path)


def test_save_filter_onto_an_existing_folder_is_refused(tmp_path):
    L = PreviewFilter(StateSpaceModel.gain(1.0, 1e-3), 0)
    target = tmp_path / "L.npz"
    target.mkdir()
    with pytest.raises(FileFormatError, match="folder"):
        save_filter(target, L)
    assert target.is_dir() and not any(target.iterdir())  # nothing written into it


def test_save_filter_replaces_an_existing_file(tmp_path):
    target = tmp_path / "L.npz"
    target.write_bytes(b"old content")
    save_filter(target, PreviewFilter(StateSpaceModel.gain(2.5, 1e-3), 3))
    with np.load(target) as f:
        assert float(f["D"].ravel()[0]) == 2.5 and int(f["preview"]) == 3


def test_output_dir_that_is_an_existing_file_is_refused(tmp_path):
    target = tmp_path / "out"
    target.write_text("keep me")
    with pytest.raises(FileFormatError, match="exists and is not a folder"):
        prepare_output_dir(target)
    assert target.read_text() == "keep me"


def test_every_io_error_is_a_mimoilc_error():
    assert issubclass(FileFormatError, MimoIlcError)
