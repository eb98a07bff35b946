"""``mimoilc sweep`` refuses an unreadable reference once, before the sweep, and a refused
robust law writes nothing (not even the table)."""

from __future__ import annotations

import numpy as np
import pytest

from mimoilc.cli import main
from mimoilc.errors import FileFormatError, NonFiniteError
from mimoilc.fleet import sweep_row
from mimoilc.fleet.table import SweepSpec, read_reference


@pytest.fixture
def plant(tmp_path):
    p = tmp_path / "sp.npz"
    np.savez(p, A=[[0.5]], B=[[1.0]], C=[[0.5]], D=[[0.0]], Ts=1e-3)
    return p


@pytest.mark.parametrize("text,phrase", [("1.0\nx\n", "not numbers"),
                                         ("1.0\nnan\n", "nan or inf")])
def test_bad_reference_is_one_line_and_no_table(tmp_path, capsys, plant, text, phrase):
    ref = tmp_path / "r.csv"
    ref.write_text(text)
    out = tmp_path / "t.csv"
    code = main(["sweep", str(plant), "--method", "mimo-zpetc", "--reference", str(ref),
                 "--out", str(out)])
    o, err = capsys.readouterr()
    assert code == 2 and o == "" and err.count("\n") == 1
    assert err.startswith("mimoilc: error: reference") and phrase in err.lower()
    assert not out.exists()


def test_read_reference_types(tmp_path):
    bad = tmp_path / "r.csv"
    bad.write_text("0.0,x\n")
    with pytest.raises(FileFormatError, match="not numbers"):
        read_reference(str(bad))
    with pytest.raises(FileFormatError, match="no such file"):
        read_reference(str(tmp_path / "missing.npy"))
    nan = tmp_path / "n.npy"
    np.save(nan, np.array([1.0, np.nan]))
    with pytest.raises(NonFiniteError):
        read_reference(str(nan))
    good = tmp_path / "g.csv"
    good.write_text("# r\n0.0\n1.5\n")
    np.testing.assert_array_equal(read_reference(str(good)), [[0.0], [1.5]])


def test_a_bad_reference_in_a_row_is_refused_not_raised(tmp_path, plant):
    ref = tmp_path / "r.csv"
    ref.write_text("1.0\nx\n")
    row = sweep_row((str(plant), SweepSpec("mimo-zpetc", reference=str(ref))))
    assert row["error"].startswith("FileFormatError: reference")


def test_refused_robust_law_writes_nothing(tmp_path, capsys, plant):
    far = tmp_path / "far.npz"  # a plant the nominal L does not fit: gain 1e9 times larger
    np.savez(far, A=[[0.5]], B=[[1.0]], C=[[0.5e9]], D=[[0.0]], Ts=1e-3)
    out, law = tmp_path / "t.csv", tmp_path / "law.npz"
    code = main(["sweep", str(plant), str(far), "--method", "mimo-zpetc", "--q-order", "2",
                 "--q-tune", "--robust-law", str(law), "--out", str(out)])
    o, err = capsys.readouterr()
    assert code == 2 and err.count("\n") == 1 and "no Butterworth Q" in err
    assert not out.exists() and not law.exists()


def test_every_input_refused_is_one_line_exit_2_and_no_table(tmp_path, capsys, plant):
    bad = tmp_path / "a.npz"
    bad.write_text("not a zip")
    out = tmp_path / "t.csv"
    code = main(["sweep", str(bad), "--method", "mimo-zpetc", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert code == 2 and not out.exists()
    assert err.startswith("mimoilc: error: no input could be designed (1 refused")
    # one input that can be designed beside it: exit 0, the table lists both
    code = main(["sweep", str(bad), str(plant), "--method", "mimo-zpetc", "--out", str(out)])
    assert code == 0 and out.exists() and len(out.read_text().strip().splitlines()) == 3
