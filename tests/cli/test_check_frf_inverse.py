"""``mimoilc check`` of an frf-inverse law (its L exists on measured lines only): on one FRF, and
on a model evaluated on the law's lines, with E3 recomputed from the law file's L, the plant's
own formula and scipy's Butterworth response; finite trials refused; and a closed standard
output (``| head``) ends silently with 141."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import scipy.signal

import mimoilc as mi
from mimoilc.cli import main
from mimoilc.ident.frffile import write_frf

TS = 1e-3


def _g(w):
    """``G(z) = 0.5 / (z - 0.5)`` on ``z = e^{jw}``."""
    return 0.5 / (np.exp(1j * w) - 0.5)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("inv")
    w = np.linspace(0.02, 3.0, 150)
    write_frf(d / "g.npz", mi.FRF(w, _g(w)[:, None, None], TS))
    g = mi.StateSpaceModel.from_zpk([], [0.5], 0.5, TS)
    np.savez(d / "model.npz", A=g.A, B=g.B, C=g.C, D=g.D, Ts=TS)
    assert main(["design", str(d / "g.npz"), "--method", "frf-inverse", "--q-order", "2",
                 "--q-cutoff", "0.8", "--save", str(d / "law.npz")]) == 0
    return d, w


def _e3_reference(d, w):
    law = np.load(d / "law.npz", allow_pickle=False)
    Lw = (law["L_re"] + 1j * law["L_im"]).reshape(-1)  # the law's L on its lines
    b, a = scipy.signal.butter(2, 0.8 / np.pi)
    q = np.abs(scipy.signal.freqz(b, a, worN=w)[1]) ** 2  # forward-backward: |q_c|^2
    return np.max(q * np.abs(1.0 - Lw * _g(w)))


def _check(args, capsys):
    code = main(["check", *args, "--json"])
    cap = capsys.readouterr()
    return code, cap


def test_on_the_frf_and_on_the_model(files, capsys):
    d, w = files
    ref = _e3_reference(d, w)
    code, cap = _check([str(d / "g.npz"), "--filter", str(d / "law.npz")], capsys)
    assert code == 0, cap.err
    on_frf = json.loads(cap.out)
    assert on_frf["worst_max"] == pytest.approx(ref, rel=1e-9)
    assert on_frf["stability_checked"] is False
    code, cap = _check([str(d / "model.npz"), "--filter", str(d / "law.npz")], capsys)
    assert code == 0, cap.err
    on_model = json.loads(cap.out)
    assert on_model["worst_max"] == pytest.approx(ref, rel=1e-9)
    assert on_model["stability_checked"] is True
    assert on_model["evaluated_on"] == "model on the law's lines"


def test_finite_trials_refused(files, capsys):
    d, _ = files
    code = main(["check", str(d / "model.npz"), "--filter", str(d / "law.npz"),
                 "--trial-length", "100"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "frf-inverse" in err


def test_closed_stdout_ends_silently(files):
    d, _ = files
    r, w = os.pipe()
    os.close(r)  # the reader is gone before the command writes
    try:
        p = subprocess.run([sys.executable, "-c", "import sys; from mimoilc.cli import main; "
                            "sys.exit(main(sys.argv[1:]))", "check", str(d / "g.npz"),
                            "--filter", str(d / "law.npz"), "--json"],
                           stdout=w, stderr=subprocess.PIPE, text=True, timeout=300)
    finally:
        os.close(w)
    assert p.returncode == 141
    assert p.stderr == ""
