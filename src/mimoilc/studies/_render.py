"""Figures drawn beside the computation: a worker process draws while the next design runs.

A case study knows each figure's data at a different moment (the plant's Bode plot right after
the set-up, the error norms only after the last design). :class:`FigureRenderer` starts a
worker process at the beginning of the run (``fork`` on Linux, ``spawn`` elsewhere; the worker
imports matplotlib while the main process computes) and sends it each figure as soon as its data
is known, so that the drawing runs on a second core in parallel with the next design. The main
process never imports matplotlib for these figures.

The worker writes each PNG to a scratch path (a private temporary folder, or a temporary file of
a :class:`StagedFiles`) and reports back; the study copies the scratch files into its output
folder through :func:`mimoilc._files.atomic_path` once all of them succeeded. An error while
drawing is raised in the main process as the same exception (type and message; its traceback in
the worker is attached as the ``__cause__``), at the next :meth:`FigureRenderer.poll` or
:meth:`FigureRenderer.wait`. The worker ignores ``SIGINT``: Ctrl-C interrupts the main process,
which ends the worker (terminate, join) before its temporary files are removed, so no process
and no half-written file is left. When figures pile up, the worker forks a helper (matplotlib
already imported) that draws one of them beside it (:mod:`mimoilc.studies._draw_worker`; it
reports through the worker and dies with it). A worker that cannot start (no ``fork``, a
daemonic parent process) or that dies is replaced by drawing in the main process: the figures
are the same files with the same pixels either way.

:class:`StagedFiles` defers the renames of a run's files to one :meth:`~StagedFiles.commit`, so
an interrupted run leaves its folder without new files, and a completed one with all of them.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import pickle
import shutil
import signal
import sys
import tempfile
import threading
import time
import warnings
from multiprocessing.connection import wait as _wait_any
from pathlib import Path

from mimoilc import plots
from mimoilc._files import atomic_path
from mimoilc.studies._draw_worker import INLINE_JOB_BYTES, JOB_FILE, _worker_loop, portable

__all__ = ["FigureRenderer", "StagedFiles", "USE_WORKER"]

#: Draw in a worker process (``False``: in the calling process, as a fallback does).
USE_WORKER = True
#: Seconds to wait for the worker to end before it is killed.
JOIN_TIMEOUT_S = 5.0


class _RemoteTraceback(Exception):
    """The worker's traceback, attached as the ``__cause__`` of an error it raised."""

    def __str__(self) -> str:
        return self.args[0]


_portable = portable  # (the name this module used before the worker's loop moved)


def _worker(jobs, results, parent_pid: int) -> None:
    """The worker process: :mod:`mimoilc.studies._draw_worker`'s loop (draws the jobs until
    ``None``, forking a helper for a backlog)."""
    _worker_loop(jobs, results, parent_pid)


class FigureRenderer:
    """Draw :mod:`mimoilc.plots` figures in a worker process, in the order they are given.

    Parameters
    ----------
    enabled : bool
        ``False``: a renderer that draws nothing (the study writes no figures).
    worker : bool, optional
        Draw in a worker process (default :data:`USE_WORKER`); ``False``, or a worker that
        cannot start, draws each figure in the calling process when it is given.

    Attributes
    ----------
    in_worker : bool
        The figures are drawn in a worker process (now).
    drawing_cpu_s : float
        CPU time of the drawing so far [s] (the worker's or this process').
    last_done : float or None
        ``time.perf_counter()`` when the last figure was finished.
    drawn_by : dict
        Path -> process id of the worker process (the worker or its helper) that drew it.

    Examples
    --------
    Figures given with :meth:`draw` are written to scratch paths; :meth:`wait` returns when
    all are drawn (an error while drawing is raised there, as the same exception):

    >>> import numpy as np
    >>> from mimoilc.plots import plot_trial_norms
    >>> with FigureRenderer() as fig:
    ...     path = fig.draw("norms.png", plot_trial_norms, {"halving": 0.5 ** np.arange(8)})
    ...     _ = fig.wait()
    ...     path.name, path.stat().st_size > 0
    ('norms.png', True)
    """

    def __init__(self, enabled: bool = True, worker: bool | None = None):
        self.enabled = bool(enabled)
        self.in_worker = False
        self.drawing_cpu_s = 0.0
        self.last_done: float | None = None
        self.drawn_by: dict[str, int] = {}  # path -> the worker process that drew it
        self._pending: dict[str, tuple] = {}  # path -> job, until the worker reports it
        self._accept: set[str] = set()  # staged paths the plotting functions may hand over
        self._proc = self._jobs = self._results = None
        self._scratch: Path | None = None
        self._closed = False
        self._sent = 0  # jobs sent as files
        if self.enabled and (USE_WORKER if worker is None else worker):
            self._start()

    # -- the worker's life -------------------------------------------------------------------
    def _start(self) -> None:
        method = "fork" if sys.platform.startswith("linux") else "spawn"
        try:
            ctx = multiprocessing.get_context(method)
            jobs = ctx.Queue()
            receive, send = ctx.Pipe(duplex=False)
            proc = ctx.Process(target=_worker, args=(jobs, send, os.getpid()),
                               name="mimoilc-figures", daemon=True)
            # the worker is born ignoring SIGINT (fork copies the disposition, exec keeps it)
            old = None
            if threading.current_thread() is threading.main_thread():
                old = signal.getsignal(signal.SIGINT)
                if old is not None:
                    signal.signal(signal.SIGINT, signal.SIG_IGN)
            try:
                proc.start()
            finally:
                if old is not None:
                    signal.signal(signal.SIGINT, old)
            send.close()
        except Exception:  # noqa: BLE001 - no worker (no fork, a daemonic parent): draw here
            return
        self._proc, self._jobs, self._results, self.in_worker = proc, jobs, receive, True

    def _stop_worker(self, graceful: bool) -> None:
        proc, self.in_worker = self._proc, False
        if proc is None:
            return
        self._proc = None
        with contextlib.suppress(Exception):
            if graceful and proc.is_alive():
                self._jobs.put(None)
                proc.join(JOIN_TIMEOUT_S)
            if proc.is_alive():
                proc.terminate()
                proc.join(JOIN_TIMEOUT_S)
            if proc.is_alive():
                proc.kill()
                proc.join()
        with contextlib.suppress(Exception):
            self._jobs.cancel_join_thread()  # never block the exit on unsent jobs
            self._jobs.close()
            self._results.close()
        with contextlib.suppress(Exception):
            proc.close()

    def close(self, abort: bool = False) -> None:
        """End the worker (``abort``: without waiting for its figures) and delete the scratch.

        Parameters
        ----------
        abort : bool
            Terminate the worker now (on an error or Ctrl-C) instead of letting it finish.
        """
        if self._closed:
            return
        self._closed = True
        try:
            self._stop_worker(graceful=not abort)
        finally:
            self._accept.clear()
            if self._scratch is not None:
                shutil.rmtree(self._scratch, ignore_errors=True)

    @contextlib.contextmanager
    def abort_on_error(self):
        """End the worker at once if the block raises (before the caller removes files it may
        be writing), and re-raise."""
        try:
            yield
        except BaseException:
            self.close(abort=True)
            raise

    def __enter__(self) -> FigureRenderer:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(abort=exc_type is not None or bool(self._pending))

    # -- figures -----------------------------------------------------------------------------
    def scratch(self, name: str) -> Path:
        """A path named ``name`` in the renderer's private temporary folder."""
        if self._scratch is None:
            self._scratch = Path(tempfile.mkdtemp(prefix="mimoilc-figures-"))
        return self._scratch / name

    def draw(self, target, plot, *args, **kwargs) -> Path:
        """Draw ``plot(path, *args, **kwargs)``: in the worker (queued), else now.

        Parameters
        ----------
        target : str or Path
            A plain file name (drawn to :meth:`scratch`) or a path handed out by
            :class:`StagedFiles`.
        plot : callable
            A public plotting function of :mod:`mimoilc.plots`.
        *args, **kwargs
            Its arguments after the path (arrays, dicts, strings: sent to the worker).

        Returns
        -------
        Path
            Where the figure is (or will be, after :meth:`wait`) written.
        """
        if not self.enabled or self._closed:
            raise RuntimeError("FigureRenderer: drawing on a renderer that is off or closed")
        name = getattr(plot, "__name__", "")
        if not name.startswith("plot_") or getattr(plots, name, None) is not plot:
            raise TypeError(f"FigureRenderer draws mimoilc.plots functions, not {plot!r}")
        target = Path(target)
        path = self.scratch(target.name) if target.name == str(target) else target
        job = (str(path), name, args, kwargs)
        if self.in_worker:
            self._pending[job[0]] = job
            try:
                self._jobs.put(self._message(job))
            except Exception:  # noqa: BLE001 - the queue is broken: the worker is of no use
                self._fallback()
            self.poll()
        else:
            self._draw_here(job)
        return path

    def _message(self, job):
        """``job`` as the queue carries it: itself, or, when large, a file with its pickle
        (:data:`~mimoilc.studies._draw_worker.INLINE_JOB_BYTES`: so that the worker sees the
        whole backlog at once and can share it with its helper)."""
        data = pickle.dumps(job, protocol=pickle.HIGHEST_PROTOCOL)
        if len(data) <= INLINE_JOB_BYTES:
            return job
        self._sent += 1
        path = self.scratch(f".job-{self._sent}.pickle")
        path.write_bytes(data)
        return (JOB_FILE, str(path))

    def _draw_here(self, job) -> None:
        path, name, args, kwargs = job
        cpu = time.process_time()
        token = plots._HANDOVER.set(None)  # never hand a figure over to ourselves
        try:
            getattr(plots, name)(path, *args, **kwargs)
        finally:
            plots._HANDOVER.reset(token)
        self.drawing_cpu_s += time.process_time() - cpu
        self.last_done = time.perf_counter()

    def _fallback(self) -> None:
        """The worker is gone: draw what it had not finished here, in the order given."""
        todo = list(self._pending.values())
        self._pending.clear()
        self._stop_worker(graceful=False)
        for job in todo:
            self._draw_here(job)

    def _handle(self, msg) -> None:
        kind, path = msg[0], msg[1]
        if kind == "ready":
            return
        if kind == "done":
            self._pending.pop(path, None)
            self.last_done, cpu, caught = msg[2], msg[3], msg[4]
            self.drawn_by[path] = msg[5]
            self.drawing_cpu_s += cpu
            for text, category in caught:
                warnings.warn(text, category, stacklevel=2)
            return
        exc, tb = msg[2], msg[3]
        self._pending.pop(path, None)
        raise exc from _RemoteTraceback(f"in the figure worker:\n{tb}")

    def poll(self) -> None:
        """Take the worker's reports so far, without waiting; raise an error it reported.

        Raises
        ------
        Exception
            The exception a figure raised in the worker (its type and message).
        """
        if not self.in_worker:
            return
        while True:
            msg = self._receive(block=False)
            if msg is None:
                break
            self._handle(msg)
        if not self.in_worker:
            return
        if not self._proc.is_alive() and self._pending:
            self._drain_then_fallback()

    def _receive(self, block: bool):
        """The worker's next report (``None``: none yet); a broken channel means a dead worker,
        whose unfinished figures are then drawn here."""
        try:
            if block or self._results.poll():
                return self._results.recv()
        except (EOFError, OSError):
            self._fallback()
        return None

    def _drain_then_fallback(self) -> None:
        while self.in_worker:
            msg = self._receive(block=False)
            if msg is None:
                break
            self._handle(msg)
        if self._pending:
            self._fallback()

    def wait(self) -> float | None:
        """Block until every figure given so far is drawn.

        Returns
        -------
        float or None
            ``time.perf_counter()`` when the last figure was finished (``None``: none drawn).

        Raises
        ------
        Exception
            The exception a figure raised in the worker (its type and message).
        """
        while self.in_worker and self._pending:
            ready = _wait_any([self._results, self._proc.sentinel], timeout=1.0)
            if self._results in ready:
                msg = self._receive(block=True)
                if msg is not None:
                    self._handle(msg)
            elif ready:  # the worker died without a word: draw the rest here
                self._drain_then_fallback()
        return self.last_done

    # -- figures handed over by the plotting functions ---------------------------------------
    def accept(self, path) -> None:
        """Let a plotting function called with ``path`` hand its figure to the worker."""
        self._accept.add(str(path))

    @contextlib.contextmanager
    def handing_over(self):
        """While active, :mod:`mimoilc.plots` functions called with an accepted path (see
        :meth:`accept`) queue their figure for the worker instead of drawing it here."""
        if not self.in_worker:
            yield
            return

        def handover(plot, path, args, kwargs) -> bool:
            if not self.in_worker or str(path) not in self._accept:
                return False
            self._accept.discard(str(path))
            self.draw(path, plot, *args, **kwargs)
            return True

        token = plots._HANDOVER.set(handover)
        try:
            yield
        finally:
            plots._HANDOVER.reset(token)


class StagedFiles:
    """A run's files, renamed into place together by one :meth:`commit`.

    Each is written through :func:`~mimoilc._files.atomic_path`; an exception before the
    commit removes them all, so an interrupted run leaves no new file.

    Parameters
    ----------
    out : RunOutputs
        The run's output folder (:class:`mimoilc.studies.report.RunOutputs`); :meth:`commit`
        records the names in it.
    renderer : FigureRenderer, optional
        Paths handed out by :meth:`path` may be drawn by its worker
        (:meth:`FigureRenderer.accept`).

    Examples
    --------
    >>> import tempfile
    >>> from mimoilc.studies.report import RunOutputs
    >>> out = RunOutputs(tempfile.mkdtemp(), say=print)
    >>> with StagedFiles(out) as staged:
    ...     with staged.path("a.csv") as tmp:
    ...         _ = tmp.write_text("1,2")
    ...     sorted(p.name for p in out.dir.iterdir() if not p.name.startswith("."))
    ...     _ = staged.commit()
    []
    >>> out.files, (out.dir / "a.csv").read_text()
    (['a.csv'], '1,2')
    """

    def __init__(self, out, renderer: FigureRenderer | None = None):
        self.out = out
        self.renderer = renderer
        self.names: list[str] = []
        self._stack = contextlib.ExitStack()

    @contextlib.contextmanager
    def path(self, name: str):
        """A temporary path beside ``name`` in the folder; renamed onto it at :meth:`commit`."""
        tmp = self._stack.enter_context(atomic_path(self.out.dir / name))
        if self.renderer is not None:
            self.renderer.accept(tmp)
        yield tmp
        self.names.append(name)

    def copy(self, name: str, source) -> None:
        """Stage a copy of the file ``source`` as ``name``."""
        with self.path(name) as tmp:
            shutil.copyfile(source, tmp)

    def commit(self, order=None) -> list[str]:
        """Rename every staged file into place and record the names in the run's outputs.

        Parameters
        ----------
        order : sequence of str, optional
            The names in the order they are recorded (default: the order staged; names not
            staged are skipped, staged names not listed follow).

        Returns
        -------
        list of str
            The names recorded.
        """
        self._stack.close()
        names = list(self.names)
        if order is not None:
            names = [n for n in order if n in names] + [n for n in names if n not in order]
        self.out.files.extend(names)
        self.names = []
        return names

    def __enter__(self) -> StagedFiles:
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:  # left without a commit: the files were not all made
            exc_type, exc = RuntimeError, RuntimeError("staged files not committed")
        self._stack.__exit__(exc_type, exc, tb)
        return False
