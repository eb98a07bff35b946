"""The shared BLAS thread limiter (``mimoilc.core.threads.one_blas_thread``).

Checked against threadpoolctl's own report (``threadpool_info``): inside the limit every BLAS
library runs one thread, including slycot's when slycot is imported after the first limit (in a
subprocess, so that slycot is really new there); the counts come back on exit, on an exception
and after nested and concurrent use. The cost when nothing changed is counted, not timed: the
number of threadpoolctl inspections (``ThreadpoolController`` constructions) with a mock.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
import threading
import types

import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from mimoilc.core import threads
from mimoilc.core.threads import one_blas_thread, refresh_blas_libraries


def _blas_counts():
    return {i["filepath"]: i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}


@pytest.fixture
def fresh(monkeypatch):
    """A fresh process-wide state, so that earlier uses do not hide an inspection."""
    monkeypatch.setattr(threads, "_S", threads._State())


@pytest.fixture
def three_threads(fresh):
    """Every BLAS at 3 threads around the test (so that 'one thread' is visible on any box)."""
    with threadpool_limits(limits=3, user_api="blas"):
        counts = _blas_counts()
        assert counts and all(n == 3 for n in counts.values())
        yield counts


def test_limits_every_blas_and_restores(three_threads):
    with one_blas_thread():
        inside = _blas_counts()
        np.linalg.solve(np.eye(4) + 1.0, np.ones(4))
    assert set(inside) == set(three_threads)
    assert all(n == 1 for n in inside.values())
    assert _blas_counts() == three_threads


def test_restores_on_exception(three_threads):
    with pytest.raises(ZeroDivisionError):
        with one_blas_thread():
            assert all(n == 1 for n in _blas_counts().values())
            raise ZeroDivisionError("inside the limit")
    assert _blas_counts() == three_threads


def test_decorator_and_nested_use(three_threads):
    seen = []

    @one_blas_thread()
    def inner():
        seen.append(_blas_counts())

    with one_blas_thread():
        inner()
        seen.append(_blas_counts())  # the inner exit must not restore the outer limit
        with one_blas_thread():
            with one_blas_thread():
                seen.append(_blas_counts())
        seen.append(_blas_counts())
    assert len(seen) == 4 and all(n == 1 for s in seen for n in s.values())
    assert _blas_counts() == three_threads
    inner()  # the decorator alone limits and restores too
    assert all(n == 1 for n in seen[-1].values())
    assert _blas_counts() == three_threads


@pytest.fixture
def three_threads_uncontrolled(fresh):
    """Every BLAS at 3 threads, set without holding threadpoolctl's OpenBLAS ownership (a
    ``threadpool_limits`` context of the main thread would make other threads' sets no-ops)."""
    from threadpoolctl import ThreadpoolController
    libs = ThreadpoolController().select(user_api="blas").lib_controllers
    before = [lc.get_num_threads() for lc in libs]
    clear = getattr(threads._tpc.OpenBLASController, "clear_controlling_thread", None)
    for lc in libs:
        lc.set_num_threads(3)
    if clear is not None:
        clear()
    yield _blas_counts()
    for lc, n in zip(libs, before):
        lc.set_num_threads(n)
    if clear is not None:
        clear()


def test_overlapping_threads_share_one_limit(three_threads_uncontrolled):
    """A enters, B enters, A leaves (B still inside: one thread), B leaves: counts restored."""
    three_threads = three_threads_uncontrolled
    assert all(n == 3 for n in three_threads.values())
    a_in, b_in, a_out, b_out = (threading.Event() for _ in range(4))
    seen = {}

    def a():
        with one_blas_thread():
            a_in.set()
            b_in.wait(10)
        a_out.set()

    def b():
        a_in.wait(10)
        with one_blas_thread():
            b_in.set()
            a_out.wait(10)
            seen["b_after_a_left"] = _blas_counts()
        b_out.set()

    ta, tb = threading.Thread(target=a), threading.Thread(target=b)
    ta.start(), tb.start()
    ta.join(20), tb.join(20)
    assert b_out.is_set()
    assert all(n == 1 for n in seen["b_after_a_left"].values())
    assert _blas_counts() == three_threads


def test_user_limit_left_alone(fresh):
    """Libraries the user already limited to one thread are not touched (no set calls)."""
    with threadpool_limits(limits=1, user_api="blas"):
        with one_blas_thread():
            assert threads._S.saved == []
            assert all(n == 1 for n in _blas_counts().values())
        assert all(n == 1 for n in _blas_counts().values())


class _FakeLib:
    def __init__(self, path, n):
        self.filepath, self.n, self.sets = path, n, []

    def get_num_threads(self):
        return self.n

    def set_num_threads(self, n):
        self.sets.append(n)
        self.n = n


def _fake_threadpoolctl(libs):
    """A threadpoolctl whose controller counts its constructions (= inspections)."""
    calls = []

    class Controller:
        def __init__(self):
            calls.append(1)
            self.lib_controllers = list(libs)

        def select(self, user_api):
            assert user_api == "blas"
            return self

    return types.SimpleNamespace(ThreadpoolController=Controller), calls


def test_one_inspection_while_nothing_changes(fresh, monkeypatch):
    lib = _FakeLib("libopenblas.so", 4)
    fake, calls = _fake_threadpoolctl([lib])
    monkeypatch.setattr(threads, "_tpc", fake)
    for _ in range(200):
        with one_blas_thread():
            assert lib.n == 1
        assert lib.n == 4
    assert len(calls) == 1
    import json.decoder  # noqa: F401 - already loaded or pure Python: no new extension module
    import textwrap as _tw  # noqa: F401
    with one_blas_thread():
        pass
    assert len(calls) == 1
    refresh_blas_libraries()
    with one_blas_thread():
        pass
    assert len(calls) == 2
    assert lib.sets[-2:] == [1, 4]


def test_new_extension_module_triggers_one_inspection(fresh, monkeypatch):
    old, late = _FakeLib("numpy-blas.so", 2), _FakeLib("late-blas.so", 2)
    fake, calls = _fake_threadpoolctl([old])
    monkeypatch.setattr(threads, "_tpc", fake)
    with one_blas_thread():
        pass
    assert len(calls) == 1
    fake_ext = types.ModuleType("_mimoilc_fake_blas_ext")
    fake_ext.__file__ = "/nowhere/_mimoilc_fake_blas_ext" + threads._EXT[0]
    monkeypatch.setitem(sys.modules, fake_ext.__name__, fake_ext)

    class Controller:  # the new inspection finds the late library too
        def __init__(self):
            calls.append(1)
            self.lib_controllers = [old, late]

        def select(self, user_api):
            return self

    fake.ThreadpoolController = Controller
    with one_blas_thread():
        assert old.n == 1 and late.n == 1
        with one_blas_thread():
            pass
    assert len(calls) == 2
    assert old.n == 2 and late.n == 2
    for _ in range(50):
        with one_blas_thread():
            pass
    assert len(calls) == 2


def test_library_appearing_inside_a_limit_is_limited_and_restored(fresh, monkeypatch):
    old, late = _FakeLib("a.so", 3), _FakeLib("b.so", 5)
    found = [old]

    class Controller:
        def __init__(self):
            self.lib_controllers = list(found)

        def select(self, user_api):
            return self

    monkeypatch.setattr(threads, "_tpc", types.SimpleNamespace(ThreadpoolController=Controller))
    with one_blas_thread():
        found.append(late)
        refresh_blas_libraries()
        assert late.n == 5
        with one_blas_thread():
            assert old.n == 1 and late.n == 1
        assert late.n == 1  # restored only at the outermost exit
    assert (old.n, late.n) == (3, 5)


def test_without_threadpoolctl_a_no_op(fresh, monkeypatch):
    monkeypatch.setattr(threads, "_tpc", None)
    with one_blas_thread():
        x = 1
    assert x == 1 and threads._S.depth == 0


def test_inspection_failure_a_no_op(fresh, monkeypatch):
    class Broken:
        def __init__(self):
            raise OSError("cannot inspect")

    monkeypatch.setattr(threads, "_tpc", types.SimpleNamespace(ThreadpoolController=Broken))
    with one_blas_thread():
        pass
    assert threads._S.libs == [] and threads._S.depth == 0


_LATE_SLYCOT = textwrap.dedent("""
    import importlib.util, json, sys
    spec = importlib.util.spec_from_file_location("late_threads", sys.argv[1])
    threads = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(threads)       # the helper alone: mimoilc would import slycot
    import numpy
    from threadpoolctl import threadpool_info, threadpool_limits
    assert "slycot" not in sys.modules
    out = {}
    with threadpool_limits(limits=3, user_api="blas"):
        with threads.one_blas_thread():    # the first inspection: no slycot yet
            pass
        out["first"] = len(threads._S.libs)
        import slycot                      # a new BLAS
        with threadpool_limits(limits=3, user_api="blas"):
            outside = [i for i in threadpool_info() if i["user_api"] == "blas"]
            with threads.one_blas_thread():
                inside = [i for i in threadpool_info() if i["user_api"] == "blas"]
            after = [i for i in threadpool_info() if i["user_api"] == "blas"]
    out["outside"] = {i["filepath"]: i["num_threads"] for i in outside}
    out["inside"] = {i["filepath"]: i["num_threads"] for i in inside}
    out["after"] = {i["filepath"]: i["num_threads"] for i in after}
    print(json.dumps(out))
""")


def test_slycot_imported_late_is_limited_too():
    res = subprocess.run([sys.executable, "-c", _LATE_SLYCOT, threads.__file__],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    import json
    out = json.loads(res.stdout.strip().splitlines()[-1])
    slycot_libs = [p for p in out["inside"] if "slycot" in p]
    assert slycot_libs, out  # the wheel bundles its own BLAS (else this test checks nothing)
    assert out["first"] < len(out["inside"])  # it was not seen by the first inspection
    assert all(n == 1 for n in out["inside"].values()), out
    assert all(n == 3 for n in out["outside"].values()), out
    assert out["after"] == out["outside"]
