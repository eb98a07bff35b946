"""FRF formats: CSV, .mat, .npz round trips, control.FrequencyResponseData, interpolation."""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.io

import mimoilc as mi
from mimoilc import FRF
from mimoilc.analysis.criteria import e3
from mimoilc.core.frf import as_frf
from mimoilc.errors import ContinuousTimeError, FileFormatError, NonFiniteError, ShapeError
from mimoilc.ident.frffile import read_frf_csv, write_frf
from mimoilc.io import read_frf

TS = 1e-3


@pytest.fixture
def frf(rng):
    w = np.linspace(0.05, 3.0, 7)
    d = rng.standard_normal((7, 2, 3)) + 1j * rng.standard_normal((7, 2, 3))
    return FRF(w, d, TS, np.abs(rng.standard_normal((7, 2, 3))))


@pytest.mark.parametrize("suffix", ["csv", "npz", "mat"])
def test_round_trip(frf, tmp_path, suffix):
    p = tmp_path / f"g.{suffix}"
    write_frf(p, frf, dropped_w=[0.5], dropped_reason=["not excited"])
    g = read_frf(p)
    np.testing.assert_allclose(g.w, frf.w, rtol=1e-15)
    np.testing.assert_array_equal(g.data, frf.data)
    np.testing.assert_array_equal(g.data_std, frf.data_std)
    assert g.Ts == frf.Ts
    assert [x.name for x in tmp_path.iterdir()] == [p.name]   # no temporary left


def test_csv_layout_output_index_first(tmp_path):
    p = tmp_path / "g.csv"
    p.write_text("# measured on the bench\n# Ts = 0.002\n"
                 "freq_hz, re_21, im_21, re_11, im_11, re_12, im_12, re_22, im_22\n"
                 "1.0, 21, -21, 11, -11, 12, -12, 22, -22\n"
                 "2.0, 0, 0, 1, 0, 0, 0, 1, 0\n")
    g = read_frf_csv(p)
    assert g.Ts == 0.002
    assert g.data[0, 1, 0] == 21 - 21j and g.data[0, 0, 1] == 12 - 12j
    np.testing.assert_allclose(g.w, 2 * np.pi * 0.002 * np.array([1.0, 2.0]))
    assert g.data_std is None


def test_csv_ts_from_argument_and_missing(tmp_path):
    p = tmp_path / "g.csv"
    p.write_text("freq_hz, re_11, im_11\n1, 1, 0\n2, 1, 0\n")
    with pytest.raises(FileFormatError, match="Ts"):
        read_frf_csv(p)
    assert read_frf_csv(p, Ts=0.01).Ts == 0.01


@pytest.mark.parametrize("rows,err,match", [
    ("1, 1, 0\n1, 1, 0\n", ShapeError, "duplicate"),
    ("2, 1, 0\n1, 1, 0\n", ShapeError, "increase"),
    ("1, 1, 0\n600, 1, 0\n", ShapeError, "Nyquist"),
    ("1, nan, 0\n2, 1, 0\n", NonFiniteError, "NaN"),
    ("1, 1\n2, 1, 0\n", FileFormatError, "values"),
])
def test_csv_bad_content(tmp_path, rows, err, match):
    p = tmp_path / "g.csv"
    p.write_text("# Ts = 0.001\nfreq_hz, re_11, im_11\n" + rows)
    with pytest.raises(err, match=match):
        read_frf_csv(p)


def test_mat_from_matlab_frd_parts(tmp_path, rng):
    """MATLAB: R = G.ResponseData (p x q x n), f = G.Frequency (rad/s), Ts."""
    R = rng.standard_normal((2, 2, 5)) + 1j * rng.standard_normal((2, 2, 5))
    f = np.linspace(10.0, 3000.0, 5)
    scipy.io.savemat(tmp_path / "g.mat", {"ResponseData": R, "Frequency": f, "Ts": TS})
    g = read_frf(tmp_path / "g.mat")
    np.testing.assert_allclose(g.w, f * TS)
    np.testing.assert_array_equal(g.data, np.moveaxis(R, -1, 0))


def test_frd_round_trip_and_criteria(rng):
    sp = mi.StateSpaceModel([[0.5, 0.1], [0.0, 0.3]], np.eye(2), np.eye(2), np.zeros((2, 2)),
                            TS)
    w = np.linspace(0.01, 3.0, 40)
    H = sp.freqresp(w)
    frd = control.frd(np.moveaxis(H, 0, -1), w / TS, dt=TS)
    f = as_frf(frd)
    np.testing.assert_allclose(f.w, w)
    np.testing.assert_allclose(f.data, H)
    # back to FRD: same numbers
    back = control.frd(np.moveaxis(f.data, 0, -1), f.w / f.Ts, dt=f.Ts)
    np.testing.assert_allclose(np.moveaxis(back.frdata, -1, 0), H)
    L = mi.PreviewFilter(mi.StateSpaceModel.gain(0.5 * np.eye(2), TS), 0)
    np.testing.assert_allclose(e3(frd, L).values, e3(FRF(w, H, TS), L).values)
    # an FRD without dt needs Ts; frequencies above Nyquist are refused
    with pytest.raises(ContinuousTimeError):
        as_frf(control.frd(np.moveaxis(H, 0, -1), w / TS))
    assert as_frf(control.frd(np.moveaxis(H, 0, -1), w / TS), Ts=TS).Ts == TS
    with pytest.raises(ShapeError, match="Nyquist"):
        as_frf(control.frd(np.ones(2), [1.0, 4000.0], dt=TS))


def test_design_accepts_frd():
    sp = mi.StateSpaceModel([[0.5]], [[1.0]], [[1.0]], [[0.0]], TS)
    w = np.linspace(0.01, 3.1, 60)
    frd = control.frd(sp.freqresp(w)[:, 0, 0], w / TS, dt=TS)
    d = mi.design(frd, "hinf-convex", preview=1, n_taps=4)
    assert d.filter.shape == (1, 1)


def test_interpolation_inside_band_only(rng):
    sp = mi.StateSpaceModel([[0.9]], [[1.0]], [[1.0]], [[0.0]], TS)
    w = np.linspace(0.1, 2.0, 400)
    f = FRF(w, sp.freqresp(w), TS, np.full((400, 1, 1), 0.1))
    wn = np.linspace(0.2, 1.9, 33)
    g = f.interpolate(wn)
    np.testing.assert_allclose(g.data, sp.freqresp(wn), rtol=1e-3)
    np.testing.assert_allclose(g.data_std, 0.1)
    np.testing.assert_allclose(f.interpolate(w).data, f.data)   # exact on its own lines
    with pytest.raises(ShapeError, match="outside its measured band"):
        f.interpolate([0.05, 0.5])
    with pytest.raises(ShapeError, match="outside"):
        f.interpolate([2.5])


def test_frf_data_std_validated():
    with pytest.raises(ShapeError):
        FRF([0.1, 0.2], [1.0, 2.0], TS, data_std=[-1.0, 1.0])
    with pytest.raises(ShapeError):
        FRF([0.1, 0.2], [1.0, 2.0], TS, data_std=[1.0, 1.0, 1.0])
    assert FRF([0.1, 0.2], [1.0, 2.0], TS).data_std is None       # backward compatible


@pytest.mark.parametrize("suffix", ["csv", "npz", "mat"])
def test_io_load_frf_reads_every_format_with_std(frf, tmp_path, suffix):
    from mimoilc.io import is_frf_file, load_fields, load_frf

    p = tmp_path / f"g.{suffix}"
    write_frf(p, frf, dropped_w=[0.5], dropped_reason=["not excited"])
    fields = load_fields(p)
    assert is_frf_file(fields)
    g = load_frf(p, fields)
    np.testing.assert_allclose(g.data, frf.data)
    np.testing.assert_allclose(g.data_std, frf.data_std)
