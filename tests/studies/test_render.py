"""Figures drawn in a worker process (studies._render): the same files as drawn in-process,
errors raised as the same exception, no orphan process and no half-written file on Ctrl-C."""

import multiprocessing
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from matplotlib.image import imread

from mimoilc import plots
from mimoilc.errors import DesignError
from mimoilc.studies import _render
from mimoilc.studies._render import FigureRenderer, StagedFiles
from mimoilc.studies.report import RunOutputs

LINUX = sys.platform.startswith("linux")


def _jobs():
    """Every plotting function the studies use, on data like the printer's."""
    rng = np.random.default_rng(0)
    f = np.logspace(-0.3, 2.7, 400)
    H = (1.0 / (1j * f[:, None, None] + np.arange(1, 5).reshape(1, 2, 2))
         + 1e-3 * rng.standard_normal((400, 2, 2)))
    t = np.arange(2001) * 1e-3
    e = np.column_stack([np.sin(40 * t), 1e-6 * np.cos(30 * t)]) * np.exp(-t)[:, None]
    return [
        ("bode.png", plots.plot_bode, (f, {"FRF": H, "model": 1.1 * H}),
         {"in_names": ("i_x", "i_phi"), "out_names": ("x", "phi"), "mag_unit": "[m/A]",
          "title": "Bode"}),
        ("signals.png", plots.plot_signals, (t, {"trial 0": e, "trial 5": 0.3 * e}),
         {"ylabels": ("e_x [m]", "e_phi [rad]"), "title": "errors"}),
        ("curves.png", plots.plot_curves, (f, {"E3": np.abs(H[:, 0, 0])}),
         {"hline": 1.0, "ylim": (1e-8, 10.0), "ylabel": "sigma_max", "title": "E3"}),
        ("norms.png", plots.plot_trial_norms, ({"a": 0.5 ** np.arange(31), "b": [1.0, 3.0]},),
         {"title": "norms"}),
    ]


def _draw_all(fig):
    paths = [fig.draw(name, plot, *args, **kw) for name, plot, args, kw in _jobs()]
    fig.wait()
    return {p.name: imread(p) for p in paths}


@pytest.mark.skipif(not LINUX, reason="the worker is forked on Linux only (spawn elsewhere)")
def test_worker_and_in_process_draw_the_same_pixels():
    with FigureRenderer(worker=True) as fig:
        assert fig.in_worker
        remote = _draw_all(fig)
        assert fig.drawing_cpu_s > 0
    with FigureRenderer(worker=False) as fig:
        assert not fig.in_worker
        here = _draw_all(fig)
    assert sorted(remote) == sorted(here) == sorted(name for name, *_ in _jobs())
    for name in here:
        assert remote[name].shape == here[name].shape, name
        assert np.array_equal(remote[name], here[name]), name  # Agg is deterministic
    assert multiprocessing.active_children() == []


def test_scratch_is_removed_and_the_worker_ends():
    with FigureRenderer() as fig:
        path = fig.draw("norms.png", plots.plot_trial_norms, {"a": [1.0, 0.5]})
        fig.wait()
        assert path.is_file()
    assert not path.parent.exists()
    assert multiprocessing.active_children() == []


def test_an_error_in_the_worker_is_the_same_exception(tmp_path, monkeypatch):
    def broken(path, *args, **kwargs):
        raise DesignError("no figure for this design")

    broken.__name__ = "plot_trial_norms"
    monkeypatch.setattr(plots, "plot_trial_norms", broken)  # the forked worker has it too
    with pytest.raises(DesignError, match="^no figure for this design$"):
        with FigureRenderer() as fig:
            fig.draw("norms.png", plots.plot_trial_norms, {"a": [1.0]})
            fig.wait()
    assert multiprocessing.active_children() == []


def test_an_os_error_in_the_worker_is_an_os_error(tmp_path):
    with pytest.raises(FileNotFoundError):
        with FigureRenderer() as fig:
            fig.draw(tmp_path / "no-such-folder" / "n.png", plots.plot_trial_norms, {"a": [1.0]})
            fig.wait()


def test_only_plotting_functions_are_drawn():
    with FigureRenderer(worker=False) as fig, pytest.raises(TypeError):
        fig.draw("x.png", print, 1)


def test_a_worker_that_cannot_start_draws_in_process(monkeypatch):
    def no_processes(method):
        raise OSError("no fork here")

    monkeypatch.setattr(_render.multiprocessing, "get_context", no_processes)
    with FigureRenderer() as fig:
        assert not fig.in_worker
        path = fig.draw("n.png", plots.plot_trial_norms, {"a": [1.0, 0.5]})
        assert path.is_file()  # drawn at once


@pytest.mark.skipif(not LINUX, reason="kills the forked worker")
def test_a_worker_that_dies_is_replaced_by_drawing_in_process():
    with FigureRenderer() as fig:
        assert fig.in_worker
        os.kill(fig._proc.pid, signal.SIGKILL)
        fig._proc.join()
        paths = [fig.draw(name, plot, *args, **kw) for name, plot, args, kw in _jobs()]
        fig.wait()
        assert not fig.in_worker
        assert all(p.is_file() and p.stat().st_size > 0 for p in paths)


def test_staged_files_appear_together_or_not_at_all(tmp_path):
    out = RunOutputs(tmp_path / "a", say=lambda s: None)
    with StagedFiles(out) as staged:
        for name in ("x.csv", "y.csv"):
            with staged.path(name) as tmp:
                tmp.write_text(name)
        assert list(out.dir.iterdir()) != [] and not (out.dir / "x.csv").exists()
        assert staged.commit(order=["y.csv", "x.csv"]) == ["y.csv", "x.csv"]
    assert sorted(os.listdir(out.dir)) == ["x.csv", "y.csv"] and out.files == ["y.csv", "x.csv"]

    out = RunOutputs(tmp_path / "b", say=lambda s: None)
    with pytest.raises(KeyboardInterrupt), StagedFiles(out) as staged:
        with staged.path("x.csv") as tmp:
            tmp.write_text("x")
        raise KeyboardInterrupt
    assert os.listdir(out.dir) == [] and out.files == []


def test_handed_over_figures_are_drawn_by_the_worker(tmp_path):
    out = RunOutputs(tmp_path, say=lambda s: None)
    pid = os.getpid()
    with FigureRenderer() as fig, StagedFiles(out, fig) as staged:
        with fig.handing_over():
            with staged.path("n.png") as tmp:
                plots.plot_trial_norms(tmp, {"a": [1.0, 0.5]})
            plots.plot_trial_norms(tmp_path / "direct.png", {"a": [1.0]})  # not handed over
        assert (tmp_path / "direct.png").stat().st_size > 0
        fig.wait()
        staged.commit()
        assert fig.in_worker == LINUX
    assert imread(out.dir / "n.png").shape[:2] == (504, 840) and os.getpid() == pid


def test_a_figure_that_fails_in_the_study_is_one_line_and_no_files(tmp_path, capsys,
                                                                   monkeypatch):
    from mimoilc.cli import main

    def broken(path, *args, **kwargs):
        raise DesignError("this Bode plot cannot be drawn")

    broken.__name__ = "plot_bode"
    import mimoilc.studies.printer.figures as figures

    monkeypatch.setattr(plots, "plot_bode", broken)
    monkeypatch.setattr(figures, "plot_bode", broken)
    code = main(["printer", "--out", str(tmp_path / "out"), "--trials", "13"])
    err = capsys.readouterr().err
    assert code == 2
    assert err == "mimoilc: error: this Bode plot cannot be drawn\n"
    assert not (tmp_path / "out").exists() or os.listdir(tmp_path / "out") == []
    assert multiprocessing.active_children() == []


def test_ctrl_c_during_the_designs_leaves_no_files_and_no_process(tmp_path, capsys, monkeypatch):
    import mimoilc.studies.printer.study as study
    from mimoilc.cli import main

    def interrupted(su, done):
        assert multiprocessing.active_children() != [] or not LINUX  # the worker is drawing
        raise KeyboardInterrupt

    monkeypatch.setattr(study, "DESIGNS", tuple((n, interrupted if n == "mimo_zpetc" else f)
                                                for n, f in study.DESIGNS))
    code = main(["printer", "--out", str(tmp_path / "out"), "--trials", "13"])
    assert code == 130
    assert capsys.readouterr().err.count("\n") == 1
    assert not (tmp_path / "out").exists()
    assert multiprocessing.active_children() == []


def _default_sigint():
    """In the child before exec: SIGINT as in a terminal (a suite started in the background of a
    non-interactive shell inherits it ignored, and Python keeps an ignored SIGINT ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.slow
@pytest.mark.skipif(not LINUX, reason="SIGINT to a process group, /proc")
@pytest.mark.parametrize("after", ["mimo_zpetc:", "norm-optimal:"])
def test_sigint_leaves_no_orphan_and_no_partial_output(tmp_path, after):
    """As Ctrl-C in a terminal: SIGINT to the whole process group (the worker too)."""
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-c", "import sys; from mimoilc.cli import main; "
                             "sys.exit(main())", "printer", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True,
                            preexec_fn=_default_sigint)
    try:
        for line in proc.stdout:
            if line.startswith(after):
                break
        kids = subprocess.run(["ps", "-o", "pid=", "--ppid", str(proc.pid)],
                              capture_output=True, text=True).stdout.split()
        assert kids, "the figure worker runs"
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert err.startswith("mimoilc: interrupted") and err.count("\n") == 1, err
    assert not out.exists() or os.listdir(out) == []
    time.sleep(0.2)
    assert [k for k in kids if os.path.exists(f"/proc/{k}")] == []


@pytest.mark.slow
def test_the_printer_study_writes_the_same_files_in_both_ways(tmp_path, monkeypatch,
                                                               printer_cli_run):
    """``mimoilc printer``'s files (the norm-optimal figures handed over too): the worker and
    the in-process path write the same names, in the same order, with the same pixels. The
    worker's run is the session's ``mimoilc printer --trials 13`` (the conftest's
    ``printer_cli_run``, shared with test_printer_study); the in-process run is made here."""
    from conftest import PRINTER_TRIALS

    from mimoilc.studies.printer.study import run_printer_study

    assert _render.USE_WORKER is True  # the command's default: the worker draws
    worker_dir, worker_run, _ = printer_cli_run
    dirs = {True: worker_dir, False: tmp_path / "False"}
    runs = {True: worker_run}
    monkeypatch.setattr(_render, "USE_WORKER", False)
    runs[False] = run_printer_study(dirs[False], n_trials=PRINTER_TRIALS, progress=None)
    for worker in (True, False):
        assert runs[worker]["figures_drawn_in_worker"] is (worker and LINUX)
    assert runs[True]["manifest"] == runs[False]["manifest"]
    pngs = [n for n in runs[True]["manifest"] if n.endswith(".png")]
    assert len(pngs) == 10 and "fig6_bode_frf_P_Phat.png" in pngs
    for name in pngs:
        a, b = imread(dirs[True] / name), imread(dirs[False] / name)
        assert a.shape == b.shape and np.array_equal(a, b), name
    assert sorted(os.listdir(dirs[True])) == sorted(runs[True]["manifest"])
    assert multiprocessing.active_children() == []
