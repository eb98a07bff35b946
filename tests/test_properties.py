"""Property-based tests (hypothesis) over random stable systems.

* ``check --json`` and ``design --json`` always print valid JSON (no NaN/inf tokens), whatever
  the random stable plant, and exit 0 or 2 with one line.
* The recursive trial simulation (``analysis.trials``: state recursion, filters applied to
  stored signals) equals the dense lifted trial map (``analysis.lifted``) on random small systems.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mimoilc import (
    IlcProblem,
    PreviewFilter,
    StateSpaceModel,
    ZeroPhaseFilter,
    lifted_operator,
    lifted_preview,
    run_trials,
)
from mimoilc.analysis.lifted import lifted_model, lifted_zero_phase
from mimoilc.cli import main


def _model(seed, n, p, q, radius):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n)) if n else np.zeros((0, 0))
    if n:
        A *= radius / max(np.max(np.abs(np.linalg.eigvals(A))), 1e-12)
    B = rng.standard_normal((n, q))
    C = rng.standard_normal((p, n))
    D = rng.standard_normal((p, q))
    return StateSpaceModel(A, B, C, D, 1.0)


systems = st.builds(
    lambda seed, n, p, radius: _model(seed, n, p, p, radius),
    st.integers(0, 2**32 - 1), st.integers(1, 4), st.integers(1, 2),
    st.floats(0.1, 0.95),
)


def _strict(text):
    def bad(c):
        raise AssertionError(f"invalid JSON constant {c}")

    return json.loads(text, parse_constant=bad)


def _run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@settings(max_examples=12, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(g=systems, gain=st.floats(-2.0, 2.0), preview=st.integers(0, 2),
       order=st.integers(1, 3), cutoff=st.floats(0.01, 3.0))
def test_check_json_is_always_valid(tmp_path_factory, capsys, g, gain, preview, order, cutoff):
    d = tmp_path_factory.mktemp("chk")
    np.savez(d / "p.npz", A=g.A, B=g.B, C=g.C, D=g.D, Ts=g.Ts)
    k = g.shape[0]
    np.savez(d / "L.npz", A=np.zeros((0, 0)), B=np.zeros((0, k)), C=np.zeros((k, 0)),
             D=gain * np.eye(k), Ts=1.0, preview=preview)
    code, out, err = _run(capsys, "check", d / "p.npz", "--filter", d / "L.npz", "--q-order",
                          order, "--q-cutoff", cutoff, "--trial-length", 20, "--json")
    assert code in (0, 2), err
    if code == 0:
        res = _strict(out)
        assert res["criterion_holds"] == (res["criterion_max"] < 1)
        if res["converges"] is None:  # not certified (a verdict is true or absent): say why
            assert res["finite_trial_radius_check"] and res["finite_trial_radius_note"]
        else:
            assert res["converges"] == (res["finite_trial_spectral_radius"] < 1)
    else:
        assert out == "" and len(err.strip().splitlines()) == 1


@settings(max_examples=8, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(g=systems, method=st.sampled_from(["multiloop-zpetc", "mimo-zpetc"]),
       order=st.integers(1, 3))
def test_design_json_is_always_valid(tmp_path_factory, capsys, g, method, order):
    d = tmp_path_factory.mktemp("des")
    np.savez(d / "p.npz", A=g.A, B=g.B, C=g.C, D=g.D, Ts=g.Ts)
    code, out, err = _run(capsys, "design", d / "p.npz", "--method", method, "--q-order", order,
                          "--q-tune", "--json", "--allow-nonconvergent")
    assert code in (0, 2), err
    if code == 0:
        res = _strict(out)
        assert res["criterion_holds"] == (res["criterion_max"] < 1)
        assert "converges" not in res  # no finite trial was checked
    else:
        assert out == "" and err.startswith("mimoilc: error: ")
        assert len(err.strip().splitlines()) == 1


@settings(max_examples=25, deadline=None)
@given(sp=systems, lseed=st.integers(0, 2**32 - 1), nl=st.integers(0, 3),
       preview=st.integers(0, 3), N=st.integers(2, 25),
       q=st.one_of(st.none(), st.tuples(st.integers(1, 3), st.floats(0.05, 3.0),
                                        st.sampled_from(["forward-backward",
                                                         "backward-forward"]),
                                        st.booleans())))
def test_lifted_trial_map_equals_recursive_trials(sp, lseed, nl, preview, N, q):
    """f_1 and e_1 of run_trials equal the lifted operators applied to vec(e_0)."""
    p = sp.shape[0]
    L = PreviewFilter(_model(lseed, nl, p, p, 0.8).scaled(0.3), preview)
    Q = None if q is None else ZeroPhaseFilter.butterworth(q[0], q[1], p, 1.0, q[2], q[3])
    r = np.random.default_rng(lseed).standard_normal((N, p))
    h = run_trials(IlcProblem(sp, r), L, Q, n_trials=2)
    SPn, Ln = lifted_model(sp, N), lifted_preview(L, N)
    Qn = np.eye(N * p) if Q is None else lifted_zero_phase(Q, N)
    f1 = Qn @ (Ln @ r.ravel())
    scale = 1 + np.max(np.abs(f1))
    np.testing.assert_allclose(h.feedforwards[1].ravel(), f1, atol=1e-9 * scale)
    np.testing.assert_allclose(h.errors[1].ravel(), r.ravel() - SPn @ f1,
                               atol=1e-9 * (1 + np.max(np.abs(SPn @ f1))))
    # the trial-to-trial map of f: f_2 = M f_1 + Q L e_0 with M = Q (I - L SP)
    M = lifted_operator(sp, L, Q, N)
    f2 = M @ f1 + f1
    np.testing.assert_allclose(h.feedforwards[2].ravel(), f2,
                               atol=1e-9 * (1 + np.max(np.abs(f2))))


def test_strict_json_helper_rejects_nan():
    with pytest.raises(AssertionError):
        _strict('{"x": NaN}')
