"""Signal files: every format reads back bit for bit; clear, typed errors for bad content."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.io

from mimoilc.errors import FileFormatError, NonFiniteError, ShapeError
from mimoilc.learning.signals import read_signal, write_signal


@pytest.fixture
def x(rng):
    a = rng.standard_normal((40, 2)) * 10.0 ** rng.integers(-20, 20, (40, 2))
    a[0, 0] = -0.0
    return a


@pytest.mark.parametrize("suffix", [".csv", ".npy", ".npz", ".mat"])
def test_write_read_bit_for_bit(tmp_path, x, suffix):
    p = write_signal(tmp_path / f"f{suffix}", x, kind="f", names=["a", "b"], units=["N", "N"])
    y = read_signal(p, 40, 2, kind="f", names=["a", "b"], units=["N", "N"])
    assert y.tobytes() == x.tobytes()
    assert [q.name for q in tmp_path.iterdir()] == [p.name]  # atomic: no temporary left


def test_csv_as_engineers_write_it(tmp_path):
    p = tmp_path / "e.csv"
    p.write_text("# exported by the drive\nx [m]; y [m]\n1.5; -2\n0; 3e-3\n")
    assert read_signal(p, 2, 2, names=["x", "y"], units=["m", "m"]).tolist() == \
        [[1.5, -2.0], [0.0, 0.003]]
    p.write_text("1\t2\n3\t4\n")  # tabs, no header
    assert read_signal(p, 2, 2).tolist() == [[1.0, 2.0], [3.0, 4.0]]


def test_matlab_save_variables(tmp_path, x):
    scipy.io.savemat(tmp_path / "a.mat", {"e": x, "t": np.arange(40.0)})
    assert read_signal(tmp_path / "a.mat", 40, 2).tobytes() == x.tobytes()
    scipy.io.savemat(tmp_path / "b.mat", {"err_meas": x})  # the only variable
    assert read_signal(tmp_path / "b.mat", 40, 2).tobytes() == x.tobytes()
    scipy.io.savemat(tmp_path / "c.mat", {"a": x, "b": x})
    with pytest.raises(FileFormatError, match="no variable 'e'"):
        read_signal(tmp_path / "c.mat", 40, 2)
    scipy.io.savemat(tmp_path / "d.mat", {"e": x[:, :1].T})  # a MATLAB row vector, one channel
    with pytest.raises(ShapeError, match="transposed"):
        read_signal(tmp_path / "d.mat", 40, 1)


def test_one_channel_vector(tmp_path):
    np.save(tmp_path / "v.npy", np.arange(5.0))
    assert read_signal(tmp_path / "v.npy", 5, 1).shape == (5, 1)


@pytest.mark.parametrize("text, err, msg", [
    ("1,2\n3,abc\n", FileFormatError, r"line 2, column 2: 'abc' is not a number"),
    ("1,2\n3\n", FileFormatError, "line 2 has 1 columns"),
    ("1,2\nnan,4\n", NonFiniteError, "sample 1, channel 0"),
    ("1,2\n3,inf\n", NonFiniteError, "NaN or inf"),
    ("1,2\n3,4\n5,6\n", ShapeError, "expected 2 samples x 2 channel"),
    ("1,2,3\n4,5,6\n", ShapeError, "expected 2 samples x 2 channel"),
    ("a,b\n", FileFormatError, "no data rows"),
    ("", FileFormatError, "no data"),
    ("x,z\n1,2\n3,4\n", FileFormatError, "channel names x, z do not match"),
    ("x [m],y [mm]\n1,2\n3,4\n", FileFormatError, "units m, mm do not match"),
])
def test_bad_csv(tmp_path, text, err, msg):
    p = tmp_path / "e.csv"
    p.write_text(text)
    with pytest.raises(err, match=msg):
        read_signal(p, 2, 2, names=["x", "y"], units=["m", "m"])


def test_bad_files(tmp_path):
    with pytest.raises(FileFormatError, match="no such file"):
        read_signal(tmp_path / "none.csv", 2, 2)
    (tmp_path / "e.txt").write_text("1,2\n")
    with pytest.raises(FileFormatError, match="unsupported"):
        read_signal(tmp_path / "e.txt", 1, 2)
    (tmp_path / "e.npy").write_bytes(b"not numpy")
    with pytest.raises(FileFormatError, match="cannot read"):
        read_signal(tmp_path / "e.npy", 1, 2)
    np.save(tmp_path / "s.npy", np.array([["a", "b"]]))
    with pytest.raises(FileFormatError, match="text"):
        read_signal(tmp_path / "s.npy", 1, 2)
    np.save(tmp_path / "c.npy", np.ones((1, 2)) * 1j)
    with pytest.raises(FileFormatError, match="complex"):
        read_signal(tmp_path / "c.npy", 1, 2)
    with pytest.raises(FileFormatError, match="unsupported"):
        write_signal(tmp_path / "f.xlsx", np.ones((2, 2)))
