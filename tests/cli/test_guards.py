"""Bounded work: the design functions refuse sizes that cannot finish when called directly (not
only through the registry), and an out-of-memory refusal states the estimate, the limit and how
to raise it."""

from __future__ import annotations

import numpy as np
import pytest

from mimoilc import (
    FRF,
    OptionError,
    PreviewFilter,
    ResourceError,
    StateSpaceModel,
    ZeroPhaseFilter,
    design_hinf,
    design_hinf_convex,
    design_mimo_zmetc,
    design_mimo_zpetc,
)
from mimoilc._validate import MAX_EXACT_STATES, MAX_HINF_STATES, memory_limit, require_memory
from mimoilc.analysis.lifted import lifted_model, lifted_operator, lifted_zero_phase
from mimoilc.cli import main


def _diag_model(n, Ts=1e-3):
    """A stable 2x2 system of ``n`` states: two diagonal first-order blocks per channel."""
    poles = np.linspace(0.1, 0.9, n)
    A = np.diag(poles)
    B = np.zeros((n, 2))
    B[: n // 2, 0] = 1.0
    B[n // 2:, 1] = 1.0
    C = B.T.copy()
    return StateSpaceModel(A, B, C, np.eye(2), Ts)


@pytest.mark.parametrize("fn", [design_mimo_zpetc, design_mimo_zmetc])
def test_exact_inversions_refuse_too_many_states_when_called_directly(fn):
    g = _diag_model(MAX_EXACT_STATES + 2)
    with pytest.raises(ResourceError, match=rf"states of SP: {MAX_EXACT_STATES + 2} exceeds the "
                                            rf"limit of {MAX_EXACT_STATES}"):
        fn(g)


@pytest.mark.parametrize("fn", [design_mimo_zpetc, design_mimo_zmetc])
def test_exact_inversions_refuse_a_static_gain(fn):
    with pytest.raises(OptionError, match="no states"):
        fn(StateSpaceModel.gain(np.eye(2), 1e-3))


def test_design_hinf_refuses_a_huge_generalised_plant_directly():
    g = StateSpaceModel([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1e-3)
    with pytest.raises(ResourceError, match=rf"exceeds the limit of {MAX_HINF_STATES}"):
        design_hinf(g, 100_000_000)


def test_design_hinf_convex_refuses_huge_grids_directly():
    g = StateSpaceModel([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1e-3)
    with pytest.raises(ResourceError, match=r"block each\): 1e\+09 exceeds the limit of 4000"):
        design_hinf_convex(g, 1, n_freq=10**9)  # refused before the grid is allocated
    w = np.linspace(0.0, np.pi, 5000)
    frf = FRF(w, g.freqresp(w), g.Ts)
    with pytest.raises(ResourceError, match="5000 exceeds the limit of 4000"):
        design_hinf_convex(frf, 1)


def test_lifted_matrices_refuse_huge_trials_directly():
    g = StateSpaceModel([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1e-3)
    L = PreviewFilter(StateSpaceModel.gain(1.0, 1e-3), 1)
    Q = ZeroPhaseFilter.butterworth(2, 1.0, 1, 1e-3)
    for call in (lambda: lifted_model(g, 10**6), lambda: lifted_operator(g, L, Q, 10**6),
                 lambda: lifted_zero_phase(Q, 10**6)):
        with pytest.raises(ResourceError, match=r"10\^6|1000000-sample trial.*GiB"):
            call()
    with pytest.raises(OptionError):
        lifted_model(g, 0)


def test_memory_refusal_states_estimate_limit_and_knob(monkeypatch):
    monkeypatch.delenv("MIMOILC_MEMORY_LIMIT_GIB", raising=False)
    assert memory_limit() == 8 * 2**30
    with pytest.raises(ResourceError) as exc:
        require_memory(16 * 2**30, "a test array")
    text = str(exc.value)
    assert "about 16 GiB" in text and "limit of 8 GiB" in text
    assert "MIMOILC_MEMORY_LIMIT_GIB" in text
    monkeypatch.setenv("MIMOILC_MEMORY_LIMIT_GIB", "32")
    require_memory(16 * 2**30, "a test array")  # raised: accepted now
    monkeypatch.setenv("MIMOILC_MEMORY_LIMIT_GIB", "lots")
    with pytest.raises(OptionError, match="MIMOILC_MEMORY_LIMIT_GIB"):
        require_memory(1.0, "a test array")


def _law(tmp_path, capsys):
    g = tmp_path / "g.npz"
    np.savez(g, A=np.diag([0.5, 0.3]), B=np.eye(2), C=np.eye(2), D=np.zeros((2, 2)), Ts=1e-3)
    law = tmp_path / "L.npz"
    assert main(["design", str(g), "--method", "mimo-zpetc", "--save", str(law)]) == 0
    capsys.readouterr()
    return g, law


def test_check_with_a_huge_trial_is_refused_with_the_estimate(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("MIMOILC_MEMORY_LIMIT_GIB", raising=False)
    g, law = _law(tmp_path, capsys)
    code = main(["check", str(g), "--filter", str(law), "--trial-length", "100000000"])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    # estimate: 8 bytes x N x (130 q + 4 n_x max(p, q)), n_x = 2 (SP) + L's states (>= 0)
    gib = float(lines[0].split("about ")[1].split(" GiB")[0])
    assert 8 * 1e8 * 130 * 2 / 2**30 <= gib <= 8 * 1e8 * (130 * 2 + 4 * 10 * 2) / 2**30
    assert "limit of 8 GiB" in lines[0] and "MIMOILC_MEMORY_LIMIT_GIB" in lines[0]
    # the knob works in both directions: a tiny limit refuses a short trial
    monkeypatch.setenv("MIMOILC_MEMORY_LIMIT_GIB", "0.0001")
    code = main(["check", str(g), "--filter", str(law), "--trial-length", "1000"])
    out, err = capsys.readouterr()
    assert code == 2 and "limit of 0.0001 GiB" in err


def test_a_direct_long_trial_check_is_refused_before_allocating(monkeypatch):
    """``lifted_convergence`` called directly (not through the CLI) with N = 10^8 refuses with
    the memory estimate and the limit instead of growing until the machine swaps."""
    from mimoilc.analysis.finite_trial import finite_trial_bytes, lifted_convergence
    sp = StateSpaceModel([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1e-3)
    L = PreviewFilter(StateSpaceModel.gain(1.0, 1e-3), 1)
    monkeypatch.setenv("MIMOILC_MEMORY_LIMIT_GIB", "1")
    need = finite_trial_bytes(sp, L, None, 10**8)
    assert need > 2**30  # 130 vectors of 10^8 doubles: about 100 GB
    with pytest.raises(ResourceError, match="MIMOILC_MEMORY_LIMIT_GIB") as e:
        lifted_convergence(sp, L, None, 10**8)
    assert "GiB" in str(e.value) or "GB" in str(e.value)
