"""One BLAS thread around small dense linear algebra: the library's one limiter.

Products and factorisations of tens to a few hundred rows are faster on one BLAS thread: a
threaded ``gemm`` of that size spends its time waking threads, and on a loaded machine the
threads oversubscribe the cores (measured several times slower). :func:`one_blas_thread`
limits every loaded BLAS (numpy's, scipy's, slycot's: each wheel bundles its own OpenBLAS) to
one thread and restores the previous counts on exit.

Cost. Finding the BLAS libraries (threadpoolctl's inspection of every loaded shared library)
costs milliseconds, so it is done once and repeated only when new BLAS libraries may have
appeared: when an extension module was imported since the last inspection (a new BLAS arrives
with a new compiled module, e.g. ``slycot`` imported after the first limit). Otherwise entering
and leaving the limit reads and sets the thread counts of the known libraries: microseconds.
A library loaded by ``ctypes`` without a new extension module is not noticed; call
:func:`refresh_blas_libraries` after loading one.

Semantics. BLAS thread pools are process-wide, so the limit is too: the first entry (of any
Python thread) sets one thread, the last exit restores the counts seen at the first entry;
nested and concurrent uses share that one limit. A library already at one thread (the user
limited it) is left alone. Without threadpoolctl, or when it cannot inspect the libraries, the
limiter does nothing.
"""

from __future__ import annotations

import contextlib
import importlib.machinery
import os
import sys
import threading

try:  # a core dependency; the limiter is only an optimisation, so never required
    import threadpoolctl
except ImportError:  # pragma: no cover - exercised by monkeypatching _tpc in the tests
    threadpoolctl = None

__all__ = ["one_blas_thread", "refresh_blas_libraries"]

_tpc = threadpoolctl
_EXT = tuple(importlib.machinery.EXTENSION_SUFFIXES)


class _State:
    """The process-wide limiter state (guarded by ``lock``)."""

    def __init__(self):
        self.lock = threading.RLock()
        self.libs = None          # BLAS library controllers, None = not inspected yet
        self.n_modules = -1       # len(sys.modules) at the last look
        self.seen = set()         # module names already looked at
        self.depth = 0            # open limits in the process
        self.saved = []           # (library controller, its count before the limit)
        self.setter = None        # the Python thread that set the limit


_S = _State()


def _reinit_after_fork():  # pragma: no cover - runs in a forked child only
    _S.lock = threading.RLock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_reinit_after_fork)


def _is_extension(mod) -> bool:
    try:
        spec = getattr(mod, "__spec__", None)
        origin = getattr(spec, "origin", None) or getattr(mod, "__file__", None)
    except Exception:  # pragma: no cover - a lazy module failing on attribute access
        return False
    return isinstance(origin, str) and origin.endswith(_EXT)


def _new_extension_modules() -> bool:
    """Whether an extension module was imported since the last look (cheap when none was)."""
    n = len(sys.modules)
    if n == _S.n_modules:
        return False
    _S.n_modules = n
    new = False
    for name, mod in list(sys.modules.items()):
        if name not in _S.seen:
            _S.seen.add(name)
            new = new or _is_extension(mod)
    return new


def _blas_libraries():
    """The BLAS library controllers, inspected again only when new ones may have appeared."""
    if _new_extension_modules() or _S.libs is None:
        try:
            _S.libs = list(_tpc.ThreadpoolController().select(user_api="blas").lib_controllers)
        except Exception:  # threadpoolctl cannot inspect the libraries: limit nothing
            _S.libs = []
    return _S.libs


def _limit_new(libs) -> None:
    """Set one thread on the libraries of ``libs`` not limited yet (remembering their count)."""
    done = {lc.filepath for lc, _ in _S.saved}
    for lc in libs:
        if lc.filepath in done:
            continue
        try:
            n = lc.get_num_threads()
            if n is not None and n > 1:
                lc.set_num_threads(1)
                _S.saved.append((lc, n))
        except Exception:  # pragma: no cover - a library refusing the call is left alone
            pass


def _restore() -> None:
    ob = getattr(_tpc, "OpenBLASController", None)
    clear = getattr(ob, "clear_controlling_thread", None)
    owner = getattr(getattr(ob, "_SHARED_STATE", None), "controlling_thread", None)
    if clear is not None and threading.current_thread() is not _S.setter \
            and owner is _S.setter:
        # threadpoolctl >= 3.8 lets one Python thread set OpenBLAS counts: the thread that set
        # ours still owns them (never a thread that holds its own threadpool_limits)
        clear(force=True)
    for lc, n in reversed(_S.saved):
        with contextlib.suppress(Exception):
            lc.set_num_threads(n)
    if clear is not None:
        clear()
    _S.saved = []
    _S.setter = None


class _OneBlasThread(contextlib.ContextDecorator):
    """The limit as a context manager and decorator (stateless: the state is process-wide)."""

    def __enter__(self):
        if _tpc is None:
            return self
        with _S.lock:
            libs = _blas_libraries()
            if _S.depth == 0:
                _S.setter = threading.current_thread()
            _limit_new(libs)  # at depth > 0: only libraries that appeared inside the limit
            _S.depth += 1
        return self

    def __exit__(self, *exc):
        if _tpc is None:
            return False
        with _S.lock:
            _S.depth -= 1
            if _S.depth == 0:
                _restore()
        return False


_LIMITER = _OneBlasThread()


def one_blas_thread() -> _OneBlasThread:
    """Limit every loaded BLAS library to one thread while the context (or function) runs.

    For small dense linear algebra (tens to hundreds of rows: modal sums, Schur recursions,
    thin products of the trial maps, the H-infinity synthesis), where threaded BLAS only adds
    wake-ups and oversubscribes a loaded machine. Reentrant and thread-safe: nested and
    concurrent uses share one process-wide limit, set at the first entry and restored (to the
    counts seen then) at the last exit, also when the body raises. Libraries already at one
    thread are left alone; without threadpoolctl it does nothing. The libraries are inspected
    again only when an extension module was imported since the last inspection (so a BLAS
    loaded late, e.g. slycot's, is limited too); otherwise entering costs microseconds.

    Returns
    -------
    context manager
        Usable as ``with one_blas_thread():`` or as a decorator ``@one_blas_thread()``.

    Examples
    --------
    >>> import numpy as np
    >>> from threadpoolctl import threadpool_info
    >>> with one_blas_thread():
    ...     counts = {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}
    ...     x = np.linalg.solve(np.eye(3) * 2.0, np.ones(3))
    >>> counts <= {1}
    True
    >>> @one_blas_thread()
    ... def small_solve(a, b):
    ...     return np.linalg.solve(a, b)
    >>> small_solve(np.eye(2) * 4.0, np.ones(2)).tolist()
    [0.25, 0.25]
    """
    return _LIMITER


def refresh_blas_libraries() -> None:
    """Inspect the loaded BLAS libraries again at the next :func:`one_blas_thread`.

    Needed only after a BLAS library was loaded without importing an extension module (e.g.
    by ``ctypes``); imports are noticed by themselves.

    Examples
    --------
    >>> refresh_blas_libraries()
    >>> with one_blas_thread():
    ...     pass
    """
    with _S.lock:
        _S.libs = None  # inside a limit, the next entry limits the libraries found new
