"""Found by using the campaign commands as a new engineer would: a folder given where a signal
file belongs, a kill during ``campaign init``, the per-channel guard when the limits clip, and
verdicts whose numbers must show the difference they state."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from campaign_support import MatrixLaw, cli, dump, write_csv, write_files

from mimoilc.learning.campaign import Campaign
from mimoilc.learning.history import distinct_digits
from mimoilc.learning.store import STORE_NAME, remove_stale_temporaries

N = 40


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    return write_files(tmp_path_factory.mktemp("files"))


# ----------------------------------------------------------------------------- (a) folders
def test_a_folder_where_a_signal_file_belongs(tmp_path, files):
    d = tmp_path / "camp"
    rc, _, err = cli("campaign", "init", d, "--law", files["law"], "--trial-length", N)
    assert rc == 0, err
    folder = tmp_path / "errors"
    folder.mkdir()
    cli("campaign", "next", d, "--out", tmp_path / "f.csv")
    before = dump(d)
    rc, out, err = cli("campaign", "record", d, "--error", folder)
    assert rc == 2 and out == "" and err.count("\n") == 1
    assert "is a folder" in err and "no such file" not in err
    assert dump(d) == before
    rc, _, err = cli("campaign", "record", d, "--error", tmp_path / "missing.csv")
    assert rc == 2 and "missing.csv: no such file" in err
    rc, _, err = cli("campaign", "next", d, "--out", folder)
    assert rc == 2 and "is a folder" in err and err.count("\n") == 1
    rc, _, err = cli("campaign", "export", d, "--out", folder)
    assert rc == 2 and "is a folder" in err and err.count("\n") == 1
    rc, _, err = cli("campaign", "init", tmp_path / "c2", "--law", files["law"],
                     "--trial-length", N, "--initial", folder)
    assert rc == 2 and "is a folder" in err
    assert not (tmp_path / "c2" / STORE_NAME).exists()


# ----------------------------------------------------------------------------- (c) kill in init
_KILLED_INIT = textwrap.dedent("""
    import os, signal
    import numpy as np
    from mimoilc import PreviewFilter, StateSpaceModel
    from mimoilc.learning import LtiLaw
    from mimoilc.learning.campaign import Campaign

    def die(*a, **k):  # SIGKILL between the finished temporary store and its link into place
        os.kill(os.getpid(), signal.SIGKILL)

    os.link = die
    Campaign.create({folder!r}, LtiLaw(PreviewFilter(StateSpaceModel.gain(0.5 * np.eye(2), 1e-3))), 40)
""")


def test_a_kill_during_init_leaves_nothing_behind(tmp_path, files):
    folder = tmp_path / "camp"
    code = _KILLED_INIT.format(folder=str(folder))
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=300)
    assert p.returncode == -signal.SIGKILL, p.stderr.decode()
    left = [n for n in os.listdir(folder) if n.endswith((".tmp", ".tmp-wal", ".tmp-shm"))]
    assert left, "the kill should have hit after the temporary store was written"
    assert not (folder / STORE_NAME).exists()
    # a reader says there is no campaign, and removes the dead process's temporaries
    rc, _, err = cli("campaign", "status", folder)
    assert rc == 2 and "no campaign here" in err and "interrupted campaign init" in err
    assert os.listdir(folder) == []
    # killed again, then init directly: it cleans up and succeeds
    subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=300)
    rc, out, err = cli("campaign", "init", folder, "--law", files["law"], "--trial-length", N)
    assert rc == 0, err
    assert sorted(os.listdir(folder))[0] == STORE_NAME
    assert not [n for n in os.listdir(folder) if ".tmp" in n]


def test_temporaries_of_a_running_init_are_kept(tmp_path):
    """Only temporaries of processes that no longer run are removed."""
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        live = tmp_path / f".{STORE_NAME}.{sleeper.pid}.tmp"
        live.write_bytes(b"x")
        dead_pid = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                                  capture_output=True, text=True).stdout.strip()
        dead = tmp_path / f".{STORE_NAME}.{dead_pid}.tmp-wal"
        dead.write_bytes(b"x")
        other = tmp_path / "notes.tmp"
        other.write_bytes(b"x")
        removed = remove_stale_temporaries(tmp_path / STORE_NAME)
        assert removed == [dead]
        assert live.exists() and other.exists() and not dead.exists()
    finally:
        sleeper.kill()
        sleeper.wait()


# ----------------------------------------------------------------------------- (d) guard + clip
def _campaign(tmp_path, errors, limits):
    """K = I law, so f_1 = e_0: with limits 0.5 channel 0 of f_1 is clipped."""
    c = Campaign.create(tmp_path / f"c{limits is not None}", MatrixLaw(np.eye(2)), N,
                        limits=limits)
    it = iter(errors)
    c.run(lambda f: next(it), len(errors))
    return c


E0 = np.column_stack([np.ones(N), 0.01 * np.ones(N)])
E1 = np.column_stack([0.3 * np.ones(N), 0.05 * np.ones(N)])  # channel 1 x5, overall / 3.3


def test_channel_rise_with_clipped_feedforward_on_the_best_trial_is_not_a_trip(tmp_path):
    c = _campaign(tmp_path, [E0, E1], limits=0.5)
    st = c.status()
    assert st.clipping and st.clipping[0]["trial"] == 1
    assert st.guard_events == () and st.verdict == "learning"
    assert st.guard_exempt[0]["trial"] == 1 and st.guard_exempt[0]["channels"] == [1]
    assert st.guard_exempt[0]["channel_rms"][0] == pytest.approx(0.05)
    assert st.guard_exempt[0]["channel_threshold"][0] == pytest.approx(0.02)
    assert "not a guard trip" in st.verdict_reason and "channel 1 RMS 0.05" in st.verdict_reason
    assert "trial 1 not tripped" in st.summary()
    json.dumps(st.as_dict(), allow_nan=False)
    # the next feedforward is the law's, not the best trial's
    assert c.status().best_trial == 1


def test_same_rise_without_clipping_still_trips(tmp_path):
    c = _campaign(tmp_path, [E0, E1], limits=None)
    st = c.status()
    assert st.verdict == "diverging" and st.guard_events[0]["channels"] == [1]
    assert "channel 1 RMS 0.05 > 2 x its best = 0.02" in st.verdict_reason


def test_clipped_trial_worse_than_the_best_still_trips_on_a_channel(tmp_path):
    E2 = np.column_stack([0.31 * np.ones(N), 0.2 * np.ones(N)])  # worse than E1 overall
    c = _campaign(tmp_path, [E0, E1, E2], limits=0.5)
    st = c.status()
    assert [g["trial"] for g in st.guard_events] == [2]
    assert st.guard_events[0]["channels"] == [1] and not st.guard_events[0]["overall"]


# ----------------------------------------------------------------------------- verdict digits
def test_verdict_numbers_show_the_difference():
    assert distinct_digits(3.0079112, 3.0079118) == ("3.007911", "3.007912")
    assert distinct_digits(2.5, 2.5) == ("2.5", "2.5")
    a = 1.0
    b = np.nextafter(1.0, 2.0)
    sa, sb = distinct_digits(a, b)
    assert sa != sb and float(sa) == a and float(sb) == b


def test_verdict_of_nearly_equal_trials_prints_distinct_numbers(tmp_path):
    law = MatrixLaw(np.zeros((2, 2)))
    es = iter([E0, E0 * (1 - 1e-9)])
    c = Campaign.create(tmp_path / "c", law, N)
    c.run(lambda f: next(es), 2)
    st = c.status()
    assert st.verdict == "learning"
    left, right = st.verdict_reason.split(" < ")
    assert left.split(" = ")[1] != right.split(" = ")[1]


def test_csv_written_by_an_engineer_tool_records(tmp_path, files):
    """Sanity: the folder check does not refuse a normal file."""
    d = tmp_path / "camp"
    cli("campaign", "init", d, "--law", files["law"], "--trial-length", N)
    cli("campaign", "next", d, "--out", tmp_path / "f.csv")
    rc, _, err = cli("campaign", "record", d, "--error",
                     write_csv(tmp_path / "e.csv", E0, "x [m],y [m]"))
    assert rc == 0, err
