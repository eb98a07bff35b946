"""The figure worker's loop (:mod:`mimoilc.studies._render`), with a helper for a backlog.

The worker imports matplotlib and draws the jobs the main process queues, reporting each. When
more than one job is waiting, it forks a **helper** (a copy of itself, matplotlib already
imported: no second import) that draws some of them while the worker draws the next one (as
many as cost about as much to draw, :data:`COST`), so that figures that pile up (the printer's
trial figures come together after the last design, while the comparison figures may still be
waiting) use both cores once the main process has finished its own work. At most one helper
runs; the worker relays its reports to the main process, so the main process sees one worker
either way. A helper that cannot start or dies without its reports leaves its jobs to the
worker (drawn there, the same files). The helper opens the font files it inherited anew
(:func:`mimoilc.plots.reopen_fonts`: a forked process shares the file offsets of its parent's
open font files; the worker's fonts and parsed tick labels stay usable, so a helper draws a
figure in about the worker's time), dies with the worker (``PR_SET_PDEATHSIG`` on Linux), and
the worker kills and reaps it before it ends (also on ``SIGTERM``, which the main process sends
when it aborts), so no process outlives the worker and no file is written after it ended.
"""

from __future__ import annotations

import collections
import gc
import os
import pickle
import queue
import select
import signal
import sys
import time
import traceback
import warnings

from mimoilc import plots
from mimoilc.errors import MimoIlcError

__all__ = ["portable", "HELPER", "JOB_FILE", "INLINE_JOB_BYTES", "load_job"]

#: Fork a helper when more than one job is waiting (``False``: the worker draws every job).
#: Linux only, where the worker itself is forked (elsewhere the worker is spawned, and a fork of
#: a process with the platform's frameworks loaded is not safe, or there is no ``fork``).
HELPER = sys.platform.startswith("linux") and hasattr(os, "fork")
#: Seconds between looks at a running helper while the worker has nothing else to do.
HELPER_POLL_S = 0.005
#: Drawing cost of a figure relative to a one-panel figure, by plotting function (measured on
#: the printer's figures: an eight-panel Bode figure about 0.6 s of CPU, two time-signal panels
#: 0.2-0.35 s, one panel of curves or error norms 0.15-0.2 s), for sharing a backlog.
COST = {"plot_bode": 3.0, "plot_signals": 1.5}
#: A job whose pickle is larger than this [bytes] goes to the worker as a file (the queue then
#: carries ``(JOB_FILE, path)``): a pipe holds 64 KiB, and a larger message waits in the main
#: process' queue thread until the worker has read the one before, so a worker busy drawing
#: would not see the backlog behind it (a Bode figure's data is about 80 KB) and would not
#: share it with a helper.
INLINE_JOB_BYTES = 16 * 1024
#: The marker of a job sent as a file.
JOB_FILE = "mimoilc-job-file"


def load_job(msg):
    """The job a message of the worker's queue carries.

    The message itself, or the pickled job in the file that a ``(JOB_FILE, path)`` message
    names (the file is deleted once read).

    Parameters
    ----------
    msg : tuple or None
        What the worker's queue gave.

    Returns
    -------
    tuple or None
        ``(path, plot name, args, kwargs)``, or ``None`` (the end).

    Examples
    --------
    >>> import os, pickle, tempfile
    >>> fd, name = tempfile.mkstemp()
    >>> _ = os.write(fd, pickle.dumps(("a.png", "plot_curves", (), {})))
    >>> os.close(fd)
    >>> load_job((JOB_FILE, name)), os.path.exists(name)
    (('a.png', 'plot_curves', (), {}), False)
    >>> load_job(None) is None
    True
    """
    if not (isinstance(msg, tuple) and len(msg) == 2 and msg[0] == JOB_FILE):
        return msg
    try:
        with open(msg[1], "rb") as fh:
            return pickle.load(fh)
    finally:
        try:
            os.unlink(msg[1])
        except OSError:
            pass


def portable(exc: BaseException) -> BaseException:
    """``exc`` if it survives pickling, else an exception of the nearest picklable kind.

    Parameters
    ----------
    exc : BaseException
        An exception raised while drawing, to be sent to the main process.

    Returns
    -------
    BaseException
        ``exc``, or a :class:`~mimoilc.errors.MimoIlcError`, :class:`OSError` or
        :class:`RuntimeError` with its message.

    Examples
    --------
    >>> import threading
    >>> class Odd(Exception):
    ...     def __init__(self, lock):
    ...         super().__init__("odd")
    ...         self.lock = lock
    >>> portable(ValueError("bad")).args
    ('bad',)
    >>> portable(Odd(threading.Lock()))
    RuntimeError('Odd: odd')
    """
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:  # noqa: BLE001 - any failure to pickle means: rebuild it
        if isinstance(exc, MimoIlcError):
            return MimoIlcError(str(exc))
        if isinstance(exc, OSError):
            return OSError(str(exc))
        return RuntimeError(f"{type(exc).__name__}: {exc}")


def _draw(job) -> tuple:
    """Draw one ``(path, plot name, args, kwargs)`` job; the report for the main process."""
    path, name, args, kwargs = job
    cpu = time.process_time()
    try:
        with warnings.catch_warnings(record=True) as caught:
            getattr(plots, name)(path, *args, **kwargs)
        return ("done", path, time.perf_counter(), time.process_time() - cpu,
                [(str(w.message), w.category) for w in caught], os.getpid())
    except BaseException as exc:  # noqa: BLE001 - reported to the main process
        return ("failed", path, portable(exc), traceback.format_exc())


def _die_with_parent() -> None:
    """Ask Linux to kill this process when its parent ends (``PR_SET_PDEATHSIG``)."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # 1: PR_SET_PDEATHSIG
    except Exception:  # noqa: BLE001 - not Linux: the worker still reaps it before ending
        pass


class _Helper:
    """A forked copy of the worker drawing some jobs; its reports come back through a pipe."""

    def __init__(self, pid: int, fd: int, jobs: list):
        self.pid, self.fd, self.jobs = pid, fd, jobs

    @classmethod
    def start(cls, jobs: list) -> _Helper | None:
        """Fork a helper for ``jobs``, drawn in order (``None``: it could not start)."""
        parent = os.getpid()
        try:
            read, write = os.pipe()
        except OSError:
            return None
        try:
            pid = os.fork()
        except OSError:
            os.close(read)
            os.close(write)
            return None
        if pid == 0:  # the helper: draw, report, leave without running the worker's exit
            code = 1
            try:
                os.close(read)
                signal.signal(signal.SIGTERM, signal.SIG_DFL)
                _die_with_parent()
                if os.getppid() == parent:  # (the worker may have ended before the prctl)
                    # its own descriptions of the font files (the worker's parsed labels and
                    # glyphs stay usable); where that is not possible, fonts loaded anew
                    if not plots.reopen_fonts():
                        plots.forget_fonts()
                    msgs = []
                    for job in jobs:
                        msg = _draw(job)
                        try:
                            pickle.dumps(msg)
                        except Exception as exc:  # noqa: BLE001 - e.g. a warning that does not pickle
                            msg = ("failed", job[0], portable(exc), traceback.format_exc())
                        msgs.append(msg)
                    data = pickle.dumps(msgs)
                    view = memoryview(data)
                    while view:
                        view = view[os.write(write, view):]
                    code = 0
            finally:
                os._exit(code)
        os.close(write)
        return cls(pid, read, jobs)

    def ready(self, timeout: float = 0.0) -> bool:
        """The helper has written its report (or ended) within ``timeout`` seconds."""
        return bool(select.select([self.fd], [], [], timeout)[0])

    def finish(self) -> list | None:
        """Read the reports and reap the helper; ``None`` if it ended without them."""
        chunks = []
        try:
            while True:
                chunk = os.read(self.fd, 1 << 16)
                if not chunk:
                    break
                chunks.append(chunk)
        finally:
            os.close(self.fd)
            _reap(self.pid)
        try:
            return pickle.loads(b"".join(chunks)) if chunks else None
        except Exception:  # noqa: BLE001 - a truncated report: the worker draws the jobs
            return None

    def kill(self) -> None:
        """End the helper now (the worker ends or is told to)."""
        try:
            os.kill(self.pid, signal.SIGKILL)
        except OSError:
            pass
        try:
            os.close(self.fd)
        except OSError:
            pass
        _reap(self.pid)


def _reap(pid: int) -> None:
    try:
        os.waitpid(pid, 0)
    except ChildProcessError:
        pass


def _worker_loop(jobs, results, parent_pid: int) -> None:
    """The worker: draw ``(path, plot name, args, kwargs)`` jobs from ``jobs`` until ``None``.

    Parameters
    ----------
    jobs : multiprocessing.Queue
        The jobs, in the order the main process gave them; ``None`` ends the loop.
    results : multiprocessing.connection.Connection
        Where each report goes: ``("ready", ...)`` once, then ``("done", path, perf_counter,
        cpu_s, warnings, pid)`` (``pid``: the process that drew it, the worker or its helper) or
        ``("failed", path, exception, traceback)`` per job.
    parent_pid : int
        The main process; the loop ends when it is gone.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the main process' to handle
    # no cyclic garbage collection while matplotlib is imported (its objects live as long as
    # the worker), then those objects frozen: the collections while drawing skip them (both
    # measured: about half of the worker's collection time, which was 0.12-0.13 s of drawing)
    gc.disable()  # (also off when forked from a main process importing with it off)
    try:
        plots.forget_fonts()  # forked: the parent's open font files share their offsets
        plots.import_matplotlib()
        plots.warm_up()  # while the main process computes the first figure's data
    except BaseException as exc:  # noqa: BLE001 - reported to the main process
        results.send(("failed", None, portable(exc), traceback.format_exc()))
        return
    finally:
        gc.freeze()
        gc.enable()
    running: list[_Helper] = []  # at most one

    def on_term(signum, frame):  # the main process aborts: no helper outlives the worker
        for h in running:
            h.kill()
        os._exit(1)

    signal.signal(signal.SIGTERM, on_term)
    results.send(("ready", None, time.perf_counter(), time.process_time()))
    try:
        _loop(jobs, results, parent_pid, running)
    finally:
        for h in running:
            h.kill()
        running.clear()


def _loop(jobs, results, parent_pid: int, running: list) -> None:
    todo: collections.deque = collections.deque()
    ended = False

    def send(msg) -> bool:
        try:
            results.send(msg)
        except (EOFError, OSError):
            return False
        except Exception as exc:  # noqa: BLE001 - e.g. a warning that does not pickle
            results.send(("failed", msg[1], portable(exc), traceback.format_exc()))
        return True

    while True:
        if running and running[0].ready():
            helper = running.pop()
            msgs = helper.finish()
            if msgs is None:  # it died without a word: its jobs are drawn here, next
                todo.extendleft(reversed(helper.jobs))
            elif not all(send(msg) for msg in msgs):
                return
        # the jobs that arrived: wait for one only when there is nothing else to do
        while not ended:
            idle = not todo
            try:
                job = load_job(jobs.get(timeout=HELPER_POLL_S if running else 1.0) if idle
                               else jobs.get_nowait())
            except queue.Empty:
                if idle and not running and os.getppid() != parent_pid:
                    return  # the main process is gone: no orphan
                break
            except (EOFError, OSError):
                return
            except Exception as exc:  # noqa: BLE001 - a job that cannot be read: say so, end
                results.send(("failed", None, portable(exc), traceback.format_exc()))
                return
            if job is None:
                ended = True
            else:
                todo.append(job)
        if not todo:
            if ended and not running:
                return
            if running:
                running[0].ready(HELPER_POLL_S)
            continue
        if HELPER and not running and len(todo) > 1:
            share = _share(todo)
            helper = _Helper.start(share)
            if helper is not None:
                for _ in share:
                    del todo[1]
                running.append(helper)
        if not send(_draw(todo.popleft())):
            return


def _share(todo) -> list:
    """The helper's part of a backlog: the jobs after the worker's next one, in order, until
    their estimated cost (:data:`COST`) reaches the next one's (at least one job)."""
    first = COST.get(todo[0][1], 1.0)
    share, load = [], 0.0
    for job in list(todo)[1:]:
        share.append(job)
        load += COST.get(job[1], 1.0)
        if load >= first:
            break
    return share
