"""Campaign API: the trial cycle against a naive loop, idempotent next, refusals that leave the
store unchanged, the divergence guard, actuator limits, discard, non-square laws, reopening."""

from __future__ import annotations

import numpy as np
import pytest
from campaign_support import MatrixLaw, dump, lti_law, machine, smooth_e0

from mimoilc.errors import CampaignError, NonFiniteError, OptionError, ShapeError
from mimoilc.learning.campaign import Campaign
from mimoilc.learning.store import CampaignStore, decode_array, encode_array

N = 60


def naive_campaign(law, mach, n_trials, f0=None, lim=None):
    """The trial loop written out: f_0, then f_{j+1} = clip(law.update(f_j, e_j, j))."""
    f = np.zeros((N, law.n_inputs)) if f0 is None else f0
    if lim is not None:
        f = np.clip(f, -lim, lim)
    fs, es = [], []
    for j in range(n_trials):
        e = mach(f)
        fs.append(f)
        es.append(e)
        f = law.update(f, e, j)
        if lim is not None:
            f = np.clip(f, -lim, lim)
    return np.array(fs), np.array(es), f


def test_arrays_stored_bit_for_bit(rng):
    a = rng.standard_normal((7, 3)) * 10.0 ** rng.integers(-300, 300, (7, 3))
    a[0, 0], a[1, 1], a[2, 2] = -0.0, 5e-324, np.nextafter(1.0, 2.0)
    b = decode_array(encode_array(a))
    assert b.shape == a.shape and b.tobytes() == a.tobytes()
    assert np.signbit(b[0, 0])


def test_run_equals_naive_loop_and_error_falls(tmp_path):
    law = lti_law()
    e0 = smooth_e0(N)
    c = Campaign.create(tmp_path / "c", law, N)
    h = c.run(machine(e0), 6)
    fs, es, f_last = naive_campaign(law, machine(e0), 6)
    assert h.f.tobytes() == fs.tobytes() and h.e.tobytes() == es.tobytes()
    assert c.next_feedforward().tobytes() == f_last.tobytes()
    assert h.error_norm[-1] < 0.1 * h.error_norm[0]
    # the norm is sigma_max of the N x p matrix, RMS and peak per channel
    assert h.error_norm[2] == pytest.approx(np.linalg.svd(es[2], compute_uv=False)[0])
    np.testing.assert_allclose(h.rms[2], np.sqrt((es[2] ** 2).mean(0)))
    np.testing.assert_allclose(h.peak[2], np.abs(es[2]).max(0))
    st = c.status()
    assert st.n_trials == 6 and st.verdict in ("learning", "not improving")
    assert st.best_trial == int(np.argmin(h.error_norm))
    with pytest.raises(ValueError):
        h.e[0, 0, 0] = 1.0  # frozen history


def test_reopen_in_another_connection_continues(tmp_path):
    law = MatrixLaw(0.5 * np.eye(2))
    e0 = smooth_e0(N)
    c = Campaign.create(tmp_path / "c", law, N)
    c.run(machine(e0), 3)
    c.close()
    c2 = Campaign.open(tmp_path / "c")
    c2.run(machine(e0), 2)
    fs, _, f_last = naive_campaign(law, machine(e0), 5)
    assert c2.history.f.tobytes() == fs.tobytes()
    assert c2.next_feedforward().tobytes() == f_last.tobytes()


def test_next_is_idempotent_and_initial_is_f0(tmp_path):
    f0 = np.linspace(-1, 1, 2 * N).reshape(N, 2)
    c = Campaign.create(tmp_path / "c", MatrixLaw(np.eye(2)), N, initial=f0)
    a, b = c.next_feedforward(), c.next_feedforward()
    assert a.tobytes() == b.tobytes() == f0.tobytes()
    assert [x["action"] for x in c.audit()] == ["created", "handed out", "handed out again"]


def test_refusals_leave_the_store_unchanged(tmp_path):
    c = Campaign.create(tmp_path / "c", MatrixLaw(np.eye(2)), N)
    before = dump(tmp_path / "c")
    with pytest.raises(CampaignError, match="no feedforward handed out"):
        c.record(np.zeros((N, 2)))
    assert dump(tmp_path / "c") == before
    c.next_feedforward()
    before = dump(tmp_path / "c")
    bad = [(np.zeros((N - 1, 2)), ShapeError, "60 samples"),
           (np.zeros((N, 3)), ShapeError, "2 channel"),
           (np.full((N, 2), np.nan), NonFiniteError, "NaN"),
           (np.full((N, 2), np.inf), NonFiniteError, "inf"),
           (np.array([["a"] * 2] * N), OptionError, "numeric")]
    for e, err, msg in bad:
        with pytest.raises(err, match=msg):
            c.record(e)
        assert dump(tmp_path / "c") == before


def test_create_refusals(tmp_path):
    law = MatrixLaw(np.eye(2), n_samples=50)
    with pytest.raises(ShapeError, match="50 samples"):
        Campaign.create(tmp_path / "a", law, N)
    with pytest.raises(OptionError, match="guard"):
        Campaign.create(tmp_path / "b", MatrixLaw(np.eye(2)), N, guard=1.0)
    with pytest.raises(ShapeError, match="limits"):
        Campaign.create(tmp_path / "b", MatrixLaw(np.eye(2)), N, limits=[1, 2, 3])
    with pytest.raises(ShapeError, match="initial"):
        Campaign.create(tmp_path / "b", MatrixLaw(np.eye(2)), N, initial=np.zeros((N, 3)))
    Campaign.create(tmp_path / "b", MatrixLaw(np.eye(2)), N).close()
    with pytest.raises(CampaignError, match="exists already"):
        Campaign.create(tmp_path / "b", MatrixLaw(np.eye(2)), N)
    with pytest.raises(CampaignError, match="no campaign"):
        Campaign.open(tmp_path / "nothing")
    assert not (tmp_path / "a" / "campaign.sqlite").exists()


def test_guard_hands_out_best_feedforward_unless_forced(tmp_path):
    """A machine that turns unstable at trial 3: the error grows, the guard trips."""
    law = MatrixLaw(0.5 * np.eye(2))
    e0 = smooth_e0(N)
    good = machine(e0)
    calls = {"n": 0}

    def mach(f):
        calls["n"] += 1
        e = good(f)
        return e if calls["n"] <= 3 else 50.0 * e0 * calls["n"]

    c = Campaign.create(tmp_path / "c", law, N, guard=2.0)
    h = c.run(mach, 4)
    assert not h.guard_tripped[:3].any() and h.guard_tripped[3]
    st = c.status()
    assert st.verdict == "diverging"
    best = int(np.argmin(h.error_norm[:3]))
    assert st.best_trial == best
    assert st.guard_events[0]["trial"] == 3 and st.guard_events[0]["overall"]
    assert st.guard_events[0]["threshold"] == pytest.approx(2.0 * h.error_norm[best])
    f = c.next_feedforward()
    assert f.tobytes() == h.f[best].tobytes()
    assert c.status().next_trial["source"] == f"guard: best trial {best}"
    # --force replaces the substitute by the law's feedforward from what trial 3 received
    forced = c.next_feedforward(force=True)
    assert forced.tobytes() == law.update(h.f[3], h.e[3], 3).tobytes()
    assert c.next_feedforward().tobytes() == forced.tobytes()


def test_guard_per_channel(tmp_path):
    """One channel's RMS grows above 2x its best while the overall norm stays below 2x."""
    law = MatrixLaw(np.zeros((2, 2)))
    base = np.column_stack([np.ones(N), 10.0 * np.ones(N)])
    es = iter([base, base * [3.0, 1.0]])
    c = Campaign.create(tmp_path / "c", law, N)
    h = c.run(lambda f: next(es), 2)
    g = c.status().guard_events
    assert h.guard_tripped.tolist() == [False, True]
    assert g[0]["channels"] == [0] and not g[0]["overall"]


def test_limits_clip_every_feedforward(tmp_path):
    lim = np.array([0.3, 0.05])
    law = MatrixLaw(np.eye(2))
    e0 = smooth_e0(N)
    f0 = np.ones((N, 2))
    c = Campaign.create(tmp_path / "c", law, N, limits=lim, initial=f0)
    h = c.run(machine(e0), 4)
    assert np.all(np.abs(h.f) <= lim)
    fs, _, _ = naive_campaign(law, machine(e0), 4, f0=f0, lim=lim)
    assert h.f.tobytes() == fs.tobytes()  # learning continues from the clipped f
    clip = c.status().clipping
    assert clip and clip[0]["trial"] == 0 and clip[0]["samples_clipped"] == [N, N]
    assert h.clipped[0]


def test_discard_keeps_data_and_repeats_the_trial(tmp_path):
    law = MatrixLaw(0.5 * np.eye(2))
    e0 = smooth_e0(N)
    c = Campaign.create(tmp_path / "c", law, N)
    h = c.run(machine(e0), 3)
    c.discard(2)
    st = c.status()
    assert st.discarded == (2,) and st.n_trials == 3
    assert c.history.e[2].tobytes() == h.e[2].tobytes()  # data kept
    assert c.next_feedforward().tobytes() == h.f[2].tobytes()  # the faulty trial is rerun
    with pytest.raises(CampaignError, match="already discarded"):
        c.discard(2)
    with pytest.raises(CampaignError, match="not been recorded"):
        c.discard(3)


def test_non_square_law(tmp_path):
    """p = 3 error channels, q = 1 feedforward channel."""
    K = np.array([[0.2, 0.1, 0.05]])
    c = Campaign.create(tmp_path / "c", MatrixLaw(K), N)
    g = np.array([[1.0, 0.5, 0.2]])
    e0 = np.outer(np.sin(np.linspace(0, 3, N)), [1.0, 0.5, 0.2])
    h = c.run(lambda f: e0 - f @ g, 5)
    assert h.e.shape == (5, N, 3) and h.f.shape == (5, N, 1)
    assert h.error_norm[-1] < h.error_norm[0]


def test_store_is_wal_with_full_sync(tmp_path):
    c = Campaign.create(tmp_path / "c", MatrixLaw(np.eye(2)), N)
    con = c.store._con
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert con.execute("PRAGMA synchronous").fetchone()[0] == 2  # FULL
    assert CampaignStore(tmp_path / "c").get("schema_version") == 1


def test_verdict_compares_with_trials_within_the_guard(tmp_path):
    """After a guard trip the next trial is compared with the last trial within the guard."""
    base = np.ones((N, 2))
    es = iter([base, 5 * base, base, 0.5 * base])
    c = Campaign.create(tmp_path / "c", MatrixLaw(np.zeros((2, 2))), N)
    verdicts = []
    for _ in range(4):
        c.next_feedforward()
        verdicts.append(c.record(next(es)).verdict)
    assert verdicts == ["first trial", "diverging", "not improving", "learning"]
    assert c.status().verdict_reason.endswith(f"||e_2||_2 = {np.sqrt(2 * N):.6g}")


def test_simultaneous_creates_one_wins(tmp_path):
    """Two creates of one folder: the second never replaces the first's store."""
    a = Campaign.create(tmp_path / "c", MatrixLaw(np.eye(2)), N, provenance={"who": "a"})
    a.next_feedforward()
    before = dump(tmp_path / "c")
    with pytest.raises(CampaignError, match="exists already"):
        Campaign.create(tmp_path / "c", MatrixLaw(np.eye(2)), N, provenance={"who": "b"})
    assert dump(tmp_path / "c") == before
    assert a.status().settings["provenance"] == {"who": "a"}
    assert [p.name for p in (tmp_path / "c").iterdir() if p.name.endswith(".tmp")] == []
