"""A failed ``--save`` (``.mat`` and ``.npz``) leaves the old file intact, leaves no temporary
file behind, and is reported in one line naming the file.

The failure is real in the subprocess test: the file-size limit (``RLIMIT_FSIZE``, ``ulimit -f``)
makes the kernel refuse the write with ``EFBIG`` part-way through (Python ignores ``SIGXFSZ``).
The in-process tests make the writer fail after it has written part of the file.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import scipy.io

from mimoilc import FileFormatError
from mimoilc.cli import main
from mimoilc.io import save_fields

resource = pytest.importorskip("resource")  # POSIX only

OLD = b"the old law file, which must survive"


def _plant(tmp_path):
    path = tmp_path / "g.npz"
    np.savez(path, A=np.diag([0.5, 0.3]), B=np.eye(2), C=np.eye(2), D=np.zeros((2, 2)), Ts=1e-3)
    return path


@pytest.mark.parametrize("suffix", [".mat", ".npz"])
def test_save_hitting_the_file_size_limit_keeps_the_old_file(tmp_path, suffix):
    plant = _plant(tmp_path)
    target = tmp_path / f"law{suffix}"
    target.write_bytes(OLD)
    limit = 600  # bytes: above the old file, below any law file (> 1.5 kB)

    def small_files():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    p = subprocess.run([sys.executable, "-m", "mimoilc.cli", "design", str(plant), "--method",
                        "mimo-zpetc", "--save", str(target)], preexec_fn=small_files,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    assert lines[0].startswith("mimoilc: error:") and str(target) in lines[0]
    assert "the existing file is unchanged" in lines[0]
    assert target.read_bytes() == OLD
    assert sorted(x.name for x in tmp_path.iterdir()) == ["g.npz", f"law{suffix}"]  # no temp


@pytest.mark.parametrize("suffix, writer", [(".mat", "savemat"), (".npz", "savez")])
@pytest.mark.parametrize("error", [OSError(28, "No space left on device"),
                                   ValueError("cannot store this\nsecond line")])
def test_writer_failing_midway_keeps_the_old_file(tmp_path, monkeypatch, capsys, suffix, writer,
                                                  error):
    plant = _plant(tmp_path)
    target = tmp_path / f"law{suffix}"
    target.write_bytes(OLD)

    def half_then_fail(fh, *args, **kwargs):
        fh.write(b"half a file")
        raise error

    monkeypatch.setattr(scipy.io if writer == "savemat" else np, writer, half_then_fail)
    expected = OSError if isinstance(error, OSError) else FileFormatError
    with pytest.raises(expected) as exc:
        save_fields(target, {"A": np.eye(2)})
    assert str(target) in str(exc.value) and "\n" not in str(exc.value)
    assert "the existing file is unchanged" in str(exc.value)
    assert target.read_bytes() == OLD
    assert sorted(x.name for x in tmp_path.iterdir()) == ["g.npz", target.name]  # no temp

    # the same through the command line: one line, exit 2, the old file intact
    code = main(["design", str(plant), "--method", "mimo-zpetc", "--save", str(target)])
    out, err = capsys.readouterr()
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert str(target) in err
    assert target.read_bytes() == OLD


def test_atomic_files_get_the_permissions_of_a_file_written_in_place(tmp_path):
    """The temporary file (``mkstemp``: mode 0600) is renamed with the usual permissions: those
    of the file it replaces, else 0666 less the umask, like ``open(path, 'w')``."""
    import os
    import stat

    from mimoilc._files import atomic_write_text

    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    new = tmp_path / "new.txt"
    atomic_write_text(new, "y")
    assert stat.S_IMODE(new.stat().st_mode) == stat.S_IMODE(plain.stat().st_mode)
    os.chmod(new, 0o640)
    atomic_write_text(new, "z")                       # replaced: its mode is kept
    assert stat.S_IMODE(new.stat().st_mode) == 0o640 and new.read_text() == "z"
