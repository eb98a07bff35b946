"""The figure worker's helper (studies._draw_worker): a backlog of figures is drawn by two
processes, with the same pixels as in-process drawing; a helper that dies leaves its figure to
the worker; no helper outlives its worker."""

import multiprocessing
import os
import signal
import sys
import time

import numpy as np
import pytest
from matplotlib.image import imread

from mimoilc import plots
from mimoilc.studies import _draw_worker
from mimoilc.studies._render import FigureRenderer

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="the worker is forked on Linux only; /proc")


def _jobs(n=4):
    t = np.arange(2001) * 1e-3
    return [(f"s{k}.png", plots.plot_signals,
             (t, {"a": np.column_stack([np.sin((20 + k) * t), 1e-6 * np.cos(30 * t)])}),
             {"ylabels": ("x [m]", "phi [rad]"), "title": f"figure {k}"}) for k in range(n)]


def _alive(pid: int) -> bool:
    """``pid`` runs (a zombie, dead but not yet reaped by its new parent, does not)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _wait_until(cond, timeout=20.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return cond()


def test_a_backlog_is_drawn_by_two_processes_with_the_same_pixels():
    """Jobs given before the worker is ready pile up: the helper takes one of them. Every file
    has the pixels of the in-process drawing (an independent matplotlib run in this process)."""
    with FigureRenderer(worker=True) as fig:
        assert fig.in_worker
        paths = [fig.draw(name, plot, *a, **kw) for name, plot, a, kw in _jobs()]
        fig.wait()
        remote = {p.name: imread(p) for p in paths}
        worker = fig._proc.pid
        by = {os.path.basename(p): pid for p, pid in fig.drawn_by.items()}
    assert sorted(by) == sorted(remote)
    assert worker in by.values()
    assert len(set(by.values())) >= 2, by  # the worker and a helper (one at a time)
    with FigureRenderer(worker=False) as fig:
        here = {p.name: imread(p) for p in
                [fig.draw(name, plot, *a, **kw) for name, plot, a, kw in _jobs()]}
    for name in here:
        assert remote[name].shape == here[name].shape and np.array_equal(remote[name],
                                                                         here[name]), name
    assert multiprocessing.active_children() == []


def test_without_the_helper_the_worker_draws_everything(monkeypatch):
    monkeypatch.setattr(_draw_worker, "HELPER", False)  # the forked worker sees it too
    with FigureRenderer(worker=True) as fig:
        for name, plot, a, kw in _jobs(3):
            fig.draw(name, plot, *a, **kw)
        fig.wait()
        assert set(fig.drawn_by.values()) == {fig._proc.pid}


def test_a_helper_that_dies_leaves_its_figure_to_the_worker(tmp_path, monkeypatch):
    """The helper (its parent is the worker, not this process) dies without a report while
    drawing; the worker then draws that figure itself."""
    me, marker = os.getpid(), tmp_path / "helper-died"
    real = plots.plot_trial_norms.__wrapped__

    def dying(path, *args, **kwargs):
        if me not in (os.getpid(), os.getppid()) and not marker.exists():  # in the helper
            marker.write_text(str(os.getpid()))
            os._exit(3)
        return real(path, *args, **kwargs)

    dying.__name__ = "plot_trial_norms"
    monkeypatch.setattr(plots, "plot_trial_norms", plots._may_hand_over(dying))
    with FigureRenderer(worker=True) as fig:
        paths = [fig.draw(f"n{k}.png", plots.plot_trial_norms, {"a": 0.5 ** np.arange(k + 2)})
                 for k in range(3)]
        fig.wait()
        worker = fig._proc.pid
        assert marker.exists()  # a helper ran and died
        assert all(imread(p).shape[0] > 0 for p in paths)
        died = os.path.basename(next(p for p in fig.drawn_by if fig.drawn_by[p] == worker
                                     and os.path.basename(p) != "n0.png"))
        assert died in {"n1.png", "n2.png"}
    assert not _alive(int(marker.read_text()))


def _slow_helper(tmp_path, monkeypatch):
    """A plotting function that, in the helper only, writes its pid and sleeps."""
    me, pidfile = os.getpid(), tmp_path / "helper-pid"
    real = plots.plot_trial_norms.__wrapped__

    def slow(path, *args, **kwargs):
        if me not in (os.getpid(), os.getppid()):  # in the helper (the worker's child)
            pidfile.write_text(str(os.getpid()))
            time.sleep(60)
        return real(path, *args, **kwargs)

    slow.__name__ = "plot_trial_norms"
    monkeypatch.setattr(plots, "plot_trial_norms", plots._may_hand_over(slow))
    return pidfile


def test_no_helper_outlives_a_worker_that_is_terminated(tmp_path, monkeypatch):
    """The main process aborts (SIGTERM to the worker, as on Ctrl-C): the helper ends too."""
    pidfile = _slow_helper(tmp_path, monkeypatch)
    fig = FigureRenderer(worker=True)
    for k in range(3):
        fig.draw(f"n{k}.png", plots.plot_trial_norms, {"a": [1.0, 0.5]})
    assert _wait_until(pidfile.exists)
    helper = int(pidfile.read_text())
    assert _alive(helper)
    fig.close(abort=True)
    assert _wait_until(lambda: not _alive(helper), 5.0)
    assert multiprocessing.active_children() == []


def test_no_helper_outlives_a_worker_that_is_killed(tmp_path, monkeypatch):
    """A worker killed outright (no handler runs): the helper is killed with it (Linux's
    parent-death signal)."""
    pidfile = _slow_helper(tmp_path, monkeypatch)
    with FigureRenderer(worker=True) as fig:
        for k in range(3):
            fig.draw(f"n{k}.png", plots.plot_trial_norms, {"a": [1.0, 0.5]})
        assert _wait_until(pidfile.exists)
        helper = int(pidfile.read_text())
        os.kill(fig._proc.pid, signal.SIGKILL)
        assert _wait_until(lambda: not _alive(helper), 5.0)
        fig.wait()  # the worker is gone: what it had not reported is drawn here
        assert not fig.in_worker


def test_the_helpers_share_of_a_backlog_costs_about_the_workers_next_figure():
    """The printer's end: a Bode figure (cost 3) for the worker; one-panel figures (1) and
    signal figures (1.5) for the helper until they cost as much; at least one job."""
    job = {n: (f"{n}.png", n, (), {}) for n in ("plot_bode", "plot_curves", "plot_trial_norms",
                                                  "plot_signals")}
    todo = [job["plot_bode"], job["plot_curves"], job["plot_trial_norms"], job["plot_signals"],
            job["plot_signals"]]
    share = _draw_worker._share(todo)
    assert [j[1] for j in share] == ["plot_curves", "plot_trial_norms", "plot_signals"]
    assert sum(_draw_worker.COST.get(j[1], 1.0) for j in share) >= 3.0
    assert _draw_worker._share([job["plot_curves"], job["plot_bode"], job["plot_curves"]]) \
        == [job["plot_bode"]]


def test_a_large_job_goes_as_a_file_and_comes_back_the_same(tmp_path):
    """A job above INLINE_JOB_BYTES travels as a file (deleted once read), a small one inline."""
    t = np.arange(20001) * 1e-4
    big = (str(tmp_path / "b.png"), "plot_signals", (t, {"a": np.column_stack([t, t])}), {})
    small = (str(tmp_path / "s.png"), "plot_curves", (np.ones(3), {"c": np.ones(3)}), {})
    with FigureRenderer(worker=False, enabled=True) as fig:
        msg = fig._message(big)
        assert msg[0] == _draw_worker.JOB_FILE and os.path.exists(msg[1])
        back = _draw_worker.load_job(msg)
        assert not os.path.exists(msg[1])
        assert back[:2] == big[:2] and back[3] == big[3]
        assert np.array_equal(back[2][0], t) and np.array_equal(back[2][1]["a"], big[2][1]["a"])
        assert fig._message(small) is small


def test_the_worker_sees_a_backlog_of_large_jobs_behind_the_one_it_draws(tmp_path, monkeypatch):
    """Jobs larger than a pipe (80 KB of data each) given while the worker draws: when it is
    done, all of them are waiting for it, so it shares them with a helper (before, each waited
    in the main process' queue thread until the worker had read the one before). Every file is
    drawn with the pixels of the in-process drawing."""
    seen = tmp_path / "seen.txt"
    share = _draw_worker._share

    def recording(todo):  # runs in the (forked) worker
        with open(seen, "a") as fh:
            fh.write(f"{len(todo)}\n")
        return share(todo)

    monkeypatch.setattr(_draw_worker, "_share", recording)
    f = np.logspace(0, 2.7, 400)
    H = np.exp(-1j * f[:, None, None] / 100) / (1 + 1j * f[:, None, None] / 30) * np.ones((1, 2, 2))
    t = np.arange(2500) * 1e-3
    sig = [(f"big{k}.png", plots.plot_signals,
            (t, {"a": np.column_stack([np.sin((3 + k) * t), np.cos(7 * t)]),
                 "b": np.column_stack([np.sin(5 * t), np.cos((2 + k) * t)])}), {})
           for k in range(3)]
    with FigureRenderer(worker=True) as fig:
        assert fig.in_worker
        first = fig.draw("bode.png", plots.plot_bode, f, {"H": H, "G": 2 * H})
        paths = [fig.draw(name, plot, *a, **kw) for name, plot, a, kw in sig]
        fig.wait()
        remote = {p.name: imread(p) for p in paths}
        by = set(fig.drawn_by.values())
        left = [p for p in fig.scratch("x").parent.iterdir() if p.name.startswith(".job-")]
    assert first.name == "bode.png" and not left
    counts = [int(x) for x in seen.read_text().split()] if seen.exists() else []
    assert counts and max(counts) >= 3, counts  # the three large jobs, seen together
    assert len(by) >= 2
    for name, plot, a, kw in sig:
        local = tmp_path / name
        plot(local, *a, **kw)
        assert np.array_equal(imread(local), remote[name]), name
