"""Crashes and concurrency: ``SIGKILL`` during ``campaign record`` at random moments, then resume,
ending bit for bit where an uninterrupted campaign ends; two writers; readers during a write."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import time

import numpy as np
import pytest
from campaign_support import cli, dump, lti_law, machine, smooth_e0

from mimoilc.errors import CampaignBusyError
from mimoilc.learning.campaign import Campaign

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork and SIGKILL")

N = 20000  # long trials: the record transaction writes ~1 MB, so kills land inside it too


def fork(fn, *args):
    """Run ``fn(*args)`` in a forked child process (mimoilc is imported already, so the child
    starts at once); returns its pid. The child never returns into pytest."""
    pid = os.fork()
    if pid == 0:  # pragma: no cover - child
        code = 1
        try:
            code = fn(*args) or 0
        finally:
            os._exit(code)
    return pid


def fork_cli(result, *args):
    """``mimoilc ARGS`` in a forked child; its (rc, stdout, stderr) go to the JSON file ``result``."""
    def child():
        rc, out, err = cli(*args)
        result.write_text(json.dumps([rc, out, err]))
        return 0

    return fork(child)


def finish(pid, result):
    """Wait for a child started by :func:`fork_cli`; its (rc, stdout, stderr)."""
    os.waitpid(pid, 0)
    return tuple(json.loads(result.read_text()))


def check_consistent(d, j, e):
    """The store after a kill: intact, and either before trial ``j``'s record or after it."""
    con = sqlite3.connect(str(d / "campaign.sqlite"))
    assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    con.close()
    with Campaign.open(d) as c:
        n = c.status().n_trials
        assert n in (j, j + 1)
        recorded = [a for a in c.audit() if a["action"] == "recorded"]
        assert len(recorded) == n
        if n == j + 1:
            assert c.history.e[j].tobytes() == e.tobytes()
    return n == j + 1


def record_time(tmp_path, law, e0):
    """Seconds a forked ``campaign record`` of this size takes (only to aim the kills)."""
    d = tmp_path / "timing"
    with Campaign.create(d, law, N) as c:
        c.next_feedforward()
    np.save(tmp_path / "e_timing.npy", e0)
    t = time.perf_counter()
    pid = fork_cli(tmp_path / "timing.json", "campaign", "record", d, "--error",
                   tmp_path / "e_timing.npy")
    assert finish(pid, tmp_path / "timing.json")[0] == 0
    return time.perf_counter() - t


def test_sigkill_during_record_then_resume_is_bit_identical(tmp_path):
    law = lti_law()
    e0 = smooth_e0(N)
    mach = machine(e0)
    n_trials, kills_per_trial = 4, 4
    straight = Campaign.create(tmp_path / "straight", law, N)
    straight.run(mach, n_trials)
    t_rec = record_time(tmp_path, law, e0)
    rng = np.random.default_rng(7)
    d = tmp_path / "killed"
    Campaign.create(d, law, N).close()
    outcomes = []
    for j in range(n_trials):
        with Campaign.open(d) as c:
            f = c.next_feedforward()
        e = mach(f)
        np.save(tmp_path / "e.npy", e)
        done = False
        for _ in range(kills_per_trial):
            pid = fork_cli(tmp_path / "r.json", "campaign", "record", d, "--error",
                           tmp_path / "e.npy")
            time.sleep(rng.uniform(0.0, 1.2 * t_rec))
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            # a kill after the commit (or of a retry refused for it) must leave it committed
            done = check_consistent(d, j, e) or done
            assert check_consistent(d, j, e) == done
            outcomes.append(done)
        if not done:  # the retry that runs to its end
            rc, _, err = cli("campaign", "record", d, "--error", tmp_path / "e.npy")
            assert rc == 0, err
            assert check_consistent(d, j, e)
        # a retry after a record that did commit is refused: nothing handed out yet
        rc, _, err = cli("campaign", "record", d, "--error", tmp_path / "e.npy")
        assert rc == 2 and f"no feedforward handed out for trial {j + 1}" in err
    with Campaign.open(d) as c:
        h, hs = c.history, straight.history
        assert h.f.tobytes() == hs.f.tobytes() and h.e.tobytes() == hs.e.tobytes()
        assert c.next_feedforward().tobytes() == straight.next_feedforward().tobytes()
    assert len(outcomes) == 16


def hold_lock(d, seconds):
    """A child process that takes the write lock, changes a row, holds it, then rolls back."""
    r, w = os.pipe()

    def child():
        con = sqlite3.connect(str(d / "campaign.sqlite"), isolation_level=None)
        con.execute("BEGIN IMMEDIATE")
        con.execute("UPDATE trials SET source = 'half-written' WHERE j = 0")
        os.write(w, b"x")
        time.sleep(seconds)
        con.execute("ROLLBACK")
        return 0

    pid = fork(child)
    os.close(w)
    assert os.read(r, 1) == b"x"  # locked
    os.close(r)
    return pid


@pytest.fixture
def camp(tmp_path):
    d = tmp_path / "c"
    with Campaign.create(d, lti_law(), 200) as c:
        c.next_feedforward()
    np.save(tmp_path / "e.npy", smooth_e0(200))
    return d


def test_second_writer_is_refused_after_its_timeout(camp):
    holder = hold_lock(camp, 3.0)
    try:
        before = dump(camp)  # readers are not blocked by the writer
        with Campaign.open(camp, timeout=0.2) as c:
            with pytest.raises(CampaignBusyError, match="another process is writing"):
                c.record(smooth_e0(200))
            assert c.status().n_trials == 0
        assert dump(camp) == before
    finally:
        os.waitpid(holder, 0)
    assert "half-written" not in "".join(dump(camp))


def test_second_writer_waits_for_the_first(camp, tmp_path):
    holder = hold_lock(camp, 1.0)
    pid = fork_cli(tmp_path / "r.json", "campaign", "record", camp, "--error",
                   tmp_path / "e.npy", "--json")
    rc, out, err = finish(pid, tmp_path / "r.json")
    os.waitpid(holder, 0)
    assert rc == 0, err
    assert json.loads(out)["n_trials"] == 1


def test_two_records_of_one_trial_one_wins(camp, tmp_path):
    pids = [fork_cli(tmp_path / f"r{i}.json", "campaign", "record", camp, "--error",
                     tmp_path / "e.npy") for i in range(2)]
    res = [finish(pid, tmp_path / f"r{i}.json")[::2] for i, pid in enumerate(pids)]
    assert sorted(rc for rc, _ in res) == [0, 2]
    loser = next(err for rc, err in res if rc == 2)
    assert loser.count("\n") == 1 and ("no feedforward handed out for trial 1" in loser
                                       or "another process is writing" in loser)
    with Campaign.open(camp) as c:
        assert c.status().n_trials == 1
        assert [a["action"] for a in c.audit()].count("recorded") == 1


def test_readers_during_a_write(camp):
    con = sqlite3.connect(str(camp / "campaign.sqlite"), isolation_level=None)
    try:
        con.execute("BEGIN IMMEDIATE")
        con.execute("UPDATE trials SET source = 'uncommitted' WHERE j = 0")
        pid = fork_cli(camp.parent / "r.json", "campaign", "status", camp, "--json")
        rc, out, err = finish(pid, camp.parent / "r.json")
        assert rc == 0, err
        st = json.loads(out)
        assert st["next_trial"]["source"] == "zeros"  # the committed state, not the writer's
        with Campaign.open(camp, timeout=0.1) as c:
            assert c.status().next_trial["source"] == "zeros"
    finally:
        con.execute("ROLLBACK")
        con.close()


def test_two_simultaneous_inits_one_wins(tmp_path):
    from campaign_support import MatrixLaw

    d = tmp_path / "c"

    def create(i):
        try:
            Campaign.create(d, MatrixLaw(np.eye(2)), 50, provenance={"who": i}).close()
            (tmp_path / f"ok{i}").write_text("ok")
        except Exception as exc:  # the child reports any refusal
            (tmp_path / f"err{i}").write_text(str(exc))
        return 0

    for _ in range(5):
        for p in tmp_path.glob("ok*"):
            p.unlink()
        for p in tmp_path.glob("err*"):
            p.unlink()
        if d.exists():
            for p in d.iterdir():
                p.unlink()
        pids = [fork(create, i) for i in range(2)]
        for pid in pids:
            os.waitpid(pid, 0)
        ok = sorted(p.name for p in tmp_path.glob("ok*"))
        errs = [p.read_text() for p in tmp_path.glob("err*")]
        assert len(ok) == 1 and len(errs) == 1 and "exists already" in errs[0]
        with Campaign.open(d) as c:
            assert c.settings["provenance"] == {"who": int(ok[0][2:])}
