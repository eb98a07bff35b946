"""Shared fixtures and independent reference helpers for the foundation tests.

The helpers here are deliberately naive re-implementations (a sample-by-sample state recursion,
a direct transfer-matrix evaluation with ``numpy.linalg.solve`` per frequency) so that the fast
library routines are checked against something written differently.
"""

from __future__ import annotations

import numpy as np
import pytest

from mimoilc import StateSpaceModel


def random_stable_model(rng, n, p, q, Ts=1e-3, radius=0.95, with_d=True):
    """A random stable ``(A, B, C, D)`` with spectral radius ``radius`` (real A, complex poles)."""
    A = rng.standard_normal((n, n))
    A *= radius / np.max(np.abs(np.linalg.eigvals(A)))
    B = rng.standard_normal((n, q))
    C = rng.standard_normal((p, n))
    D = rng.standard_normal((p, q)) if with_d else np.zeros((p, q))
    return StateSpaceModel(A, B, C, D, Ts)


def naive_simulate(A, B, C, D, u):
    """``x[k+1] = A x[k] + B u[k]``, ``y[k] = C x[k] + D u[k]`` from ``x[0] = 0``, one sample at a time."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (A, B, C, D))
    x = np.zeros(A.shape[0])
    y = np.empty((u.shape[0], C.shape[0]))
    for k in range(u.shape[0]):
        y[k] = C @ x + D @ u[k]
        x = A @ x + B @ u[k]
    return y


def jordan_model(rng, blocks, p, q, Ts=1e-3, rotate=True, coupling=1.0):
    """A model with defective eigenvalues: ``A = S J S^T`` (``S`` a random orthogonal matrix;
    ``A = J`` without ``rotate``), ``J`` block diagonal of Jordan blocks ``(eigenvalue, size)``
    with ``coupling`` on the superdiagonal of each block; ``B``, ``C``, ``D`` standard normal."""
    n = sum(size for _, size in blocks)
    J = np.zeros((n, n))
    k = 0
    for lam, size in blocks:
        J[k:k + size, k:k + size] = lam * np.eye(size) + coupling * np.eye(size, k=1)
        k += size
    A = J
    if rotate:
        S = np.linalg.qr(rng.standard_normal((n, n)))[0]
        A = S @ J @ S.T
    return StateSpaceModel(A, rng.standard_normal((n, q)), rng.standard_normal((p, n)),
                           rng.standard_normal((p, q)), Ts)


def direct_freqresp(A, B, C, D, w):
    """``C (e^{jw} I - A)^-1 B + D`` by one dense solve per frequency (no Hessenberg form)."""
    n = A.shape[0]
    out = np.empty((len(w), C.shape[0], B.shape[1]), dtype=complex)
    for k, wk in enumerate(w):
        out[k] = C @ np.linalg.solve(np.exp(1j * wk) * np.eye(n) - A, B) + D
    return out


@pytest.fixture
def rng():
    return np.random.default_rng(20240917)


# ------------------------------------------------------------ one printer study per session
#: trials of the shared printer run (more than 12: fig10 shows trial 12)
PRINTER_TRIALS = 13


@pytest.fixture(scope="session")
def printer_cli_run(tmp_path_factory):
    """``mimoilc printer --out DIR --trials 13 --json`` run once for the session (the five
    designs, the norm-optimal comparison and the figures, drawn by the worker process on Linux
    as the command does). Returns ``(out_dir, summary, stderr)``; tests only read the folder.
    Used by studies/test_printer_study.py (summary and files) and studies/test_render.py (the
    same files drawn in-process)."""
    import io
    import json
    from contextlib import redirect_stderr, redirect_stdout

    from mimoilc.cli import main

    out = tmp_path_factory.mktemp("printer")
    buf, err = io.StringIO(), io.StringIO()
    with redirect_stdout(buf), redirect_stderr(err):
        rc = main(["printer", "--out", str(out), "--trials", str(PRINTER_TRIALS), "--json"])
    assert rc == 0, err.getvalue()
    return out, json.loads(buf.getvalue()), err.getvalue()


# ------------------------------------------------------------ one Example 7 study per session
#: trials of the shared Example 7 run
EXAMPLE7_TRIALS = 8


@pytest.fixture(scope="session")
def example7_cli_run(tmp_path_factory):
    """``mimoilc example7 --out DIR --trials 8 --json`` run once for the session (every design,
    the finite-trial checks, the norm-optimal comparison and the figures). Returns
    ``(out_dir, summary, stderr)``; tests only read the folder. Used by
    studies/test_example7.py (files and the source's claims) and cli/test_cli.py (the JSON
    against independent computations)."""
    import io
    import json
    from contextlib import redirect_stderr, redirect_stdout

    from mimoilc.cli import main

    out = tmp_path_factory.mktemp("example7")
    buf, err = io.StringIO(), io.StringIO()
    with redirect_stdout(buf), redirect_stderr(err):
        rc = main(["example7", "--out", str(out), "--trials", str(EXAMPLE7_TRIALS), "--json"])
    assert rc == 0, err.getvalue()
    return out, json.loads(buf.getvalue()), err.getvalue()


# ------------------------------------------- Example 7's FRF files and laws, once per session
@pytest.fixture(scope="session")
def example7_frf_files(tmp_path_factory):
    """Example 7's plant file, its FRF on 300 lines (``a.npz``, standard deviation 1 % of each
    entry plus 1e-4) and the same FRF scaled by 1.05 (``b.npz``), and three laws made by the
    command line: ``mimo-zpetc`` and ``multiloop-zpetc`` (``--q-order 2 --q-tune``) from the
    plant, ``frf-inverse`` (``--q-order 2 --q-cutoff 0.5 --allow-nonconvergent``) from
    ``a.npz``. Returns a dict of paths (keys ``plant``, ``a``, ``b`` and the three methods)
    and the grid ``w`` and response ``H``; tests only read the files. Used by
    cli/test_frf_e6.py and cli/test_frf_coverage.py."""
    import mimoilc as mi
    from mimoilc.cli import main
    from mimoilc.ident.frffile import write_frf
    from mimoilc.studies.example7.model import example7_plant

    d = tmp_path_factory.mktemp("frf_ex7")
    g = example7_plant()
    plant = d / "ex7.npz"
    np.savez(plant, A=g.A, B=g.B, C=g.C, D=g.D, Ts=g.Ts)
    w = np.linspace(0.01, 3.1, 300)
    H = g.freqresp(w)
    write_frf(d / "a.npz", mi.FRF(w, H, g.Ts, 0.01 * np.abs(H) + 1e-4))
    write_frf(d / "b.npz", mi.FRF(w, 1.05 * H, g.Ts, 0.01 * np.abs(H) + 1e-4))
    out = {"plant": plant, "a": d / "a.npz", "b": d / "b.npz", "w": w, "H": H}
    for method in ("mimo-zpetc", "multiloop-zpetc"):
        out[method] = d / f"{method}.npz"
        assert main(["design", str(plant), "--method", method, "--q-order", "2", "--q-tune",
                     "--save", str(out[method])]) == 0
    out["frf-inverse"] = d / "inv.npz"
    assert main(["design", str(d / "a.npz"), "--method", "frf-inverse", "--q-order", "2",
                 "--q-cutoff", "0.5", "--save", str(out["frf-inverse"]),
                 "--allow-nonconvergent"]) == 0
    return out


# ------------------------------------------------- the documentation build beside the suite
def _docs_build_module(session):
    """test_docs_build's module when its build test is selected, else None."""
    for item in session.items:
        if item.name == "test_docs_build_without_warnings" and item.path.name == \
                "test_docs_build.py":
            return item.module
    return None


@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(session, config, items):
    """The documentation build's test runs last: the build has the whole suite's time to
    finish before the test waits for it."""
    docs = [it for it in items if it.name == "test_docs_build_without_warnings"
            and it.path.name == "test_docs_build.py"]
    for it in docs:
        items.remove(it)
        items.append(it)


def pytest_collection_finish(session):
    """Start the documentation build (a separate process, most of a minute to minutes) as soon
    as the selected tests are known, so that it runs on the second core while the others run;
    its test (tests/test_docs_build.py) waits for it and checks it as before."""
    if session.config.option.collectonly:
        return
    module = _docs_build_module(session)
    if module is not None:
        module.start_build()


def pytest_sessionfinish(session):
    """End and remove the documentation build if it still runs (an interrupted or -x run)."""
    module = _docs_build_module(session)
    if module is not None:
        module.stop_build()


@pytest.fixture
def mimo14(rng):
    """A random stable 2x2 model with 14 states (the benchmark size)."""
    return random_stable_model(rng, 14, 2, 2, Ts=1e-3, radius=0.97)


@pytest.fixture
def siso_loop():
    """A stable 1x1 process-sensitivity-like model: 0.2 z / ((z - 0.8)(z - 0.5)), Ts = 1 ms."""
    return StateSpaceModel.from_zpk([0.0], [0.8, 0.5], 0.2, 1e-3)


def sort_roots(z, decimals=6):
    """Roots sorted by rounded real part, then imaginary part (robust to rounding ties)."""
    z = np.asarray(z, dtype=complex)
    return z[np.lexsort((z.imag, np.round(z.real, decimals)))]


def similar_map(eigs, cond, rng, jordan=1):
    """``S J S^-1`` with the given eigenvalues (a Jordan chain of length ``jordan`` on the
    first) and ``S`` of condition ``cond`` (``cond = 1``: orthogonal, a normal map)."""
    n = len(eigs)
    J = np.diag(np.asarray(eigs, dtype=float))
    for k in range(jordan - 1):
        J[k, k + 1] = 1.0
    U, _ = np.linalg.qr(rng.standard_normal((n, n)))
    W, _ = np.linalg.qr(rng.standard_normal((n, n)))
    S = U @ np.diag(np.geomspace(1.0, 1.0 / cond, n)) @ W
    return S @ J @ np.linalg.inv(S)


def exact_radius(M) -> tuple[float, float]:
    """``(lower, upper)`` enclosure of the exact spectral radius of the float matrix ``M``:
    the roots of the characteristic polynomial of its entries as rationals, in 256-bit ball
    arithmetic (python-flint)."""
    from fractions import Fraction

    import flint

    M = np.asarray(M, dtype=float)
    n = M.shape[0]
    old = flint.ctx.prec
    flint.ctx.prec = 256
    try:
        A = flint.fmpq_mat(n, n, [flint.fmpq(*Fraction(float(x)).as_integer_ratio())
                                  for x in M.ravel()])
        mods = [abs(z) for z, _ in A.charpoly().complex_roots()]
        lo = max(float(m.mid() - m.rad()) for m in mods)
        hi = max(float(m.mid() + m.rad()) for m in mods)
    finally:
        flint.ctx.prec = old
    return lo, hi



def pid_motion_stage(Ts=1e-3, m=(1.0, 2.0), k=1e3, c=20.0, crossover_hz=(5.0, 4.0),
                     actuator_hz=None):
    """A 2x2 motion stage with a discrete PID per loop, closed with :func:`mimoilc.closed_loop`.

    Two masses ``m`` [kg] joined by a spring ``k`` [N/m] and a damper ``c`` [N s/m], a force
    actuator and a position sensor on each (zero-order hold at ``Ts``). Each loop has
    ``C_i = kp (1 + wi/s) (1 + s/wd) / (1 + s/wt)`` (Tustin), ``wd = wc/3``, ``wt = 3 wc``,
    ``wi = wc/5``, ``kp = m_i wc^2 / 3``: an integrator exactly at ``z = 1``, so ``SP`` has one
    zero at ``z = 1`` per loop. ``actuator_hz``: a first-order lag per force actuator (current
    loop) before the hold; without it the hold puts a transmission zero on the unit circle near
    ``z = -1``, with it the sampling zeros move off the circle (one outside, near ``-3.7``).
    Returns the :class:`~mimoilc.ClosedLoop`.
    """
    import control

    from mimoilc import as_model, closed_loop

    M = np.diag(m)
    K = np.array([[k, -k], [-k, k]])
    Cd = np.array([[c, -c], [-c, c]])
    Mi = np.linalg.inv(M)
    Ac = np.block([[np.zeros((2, 2)), np.eye(2)], [-Mi @ K, -Mi @ Cd]])
    Bc = np.vstack([np.zeros((2, 2)), Mi])
    Cc = np.hstack([np.eye(2), np.zeros((2, 2))])
    Pc = control.ss(Ac, Bc, Cc, np.zeros((2, 2)))
    if actuator_hz is not None:
        wa = 2 * np.pi * actuator_hz
        Pc = Pc * control.ss(-wa * np.eye(2), wa * np.eye(2), np.eye(2), np.zeros((2, 2)))
    Pd = control.sample_system(Pc, Ts, method="zoh")
    P = StateSpaceModel(Pd.A, Pd.B, Pd.C, Pd.D, Ts)
    blocks = []
    for mi, fc in zip(m, crossover_hz, strict=True):
        wc = 2 * np.pi * fc
        wd, wt, wi, kp = wc / 3, 3 * wc, wc / 5, mi * wc ** 2 / 3
        lead = control.sample_system(control.tf([kp / wd, kp], [1 / wt, 1]), Ts, method="tustin")
        a = wi * Ts / 2  # 1 + wi/s by Tustin: ((1 + a) z - (1 - a)) / (z - 1)
        integ = control.tf([1 + a, -(1 - a)], [1.0, -1.0], Ts)
        blocks.append(as_model(lead * integ))
    return closed_loop(P, blocks[0].append(blocks[1]))


def mass_chain_sp(m=(1.0, 1.5, 2.0), k=5e3, c=5.0, Ts=1e-3, crossover_hz=(10.0, 8.0, 6.0)):
    """``SP`` of a 3 x 3 chain of masses ``m`` [kg] joined by springs ``k`` [N/m] and dampers
    ``c`` [N s/m] (free ends: a rigid-body mode), a force and a position sensor on each mass
    (zero-order hold at ``Ts``: a transmission zero at ``z = -1``), closed by
    :func:`mimoilc.core.lead_controller` loops at ``crossover_hz``; strongly coupled at low
    frequencies. A plant the project was not designed around (a user's)."""
    import control

    from mimoilc import as_model, closed_loop
    from mimoilc.core import lead_controller

    m = np.asarray(m, dtype=float)
    n = m.size
    K = np.diag(np.r_[k, 2 * k * np.ones(n - 2), k]) - k * (np.eye(n, k=1) + np.eye(n, k=-1))
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-K / m[:, None], -(c / k) * K / m[:, None]]])
    B = np.vstack([np.zeros((n, n)), np.diag(1 / m)])
    Cm = np.hstack([np.eye(n), np.zeros((n, n))])
    P = as_model(control.c2d(control.ss(A, B, Cm, np.zeros((n, n))), Ts, "zoh"))
    return closed_loop(P, lead_controller(P, crossover_hz=crossover_hz)).SP


@pytest.fixture(scope="session")
def pid_stage():
    """The 2x2 PID motion stage of :func:`pid_motion_stage` (a ClosedLoop)."""
    return pid_motion_stage()


def point_to_point_reference(Ts=1e-3, n_samples=1500):
    """Smooth fourth-order moves (0.02 m, -0.01 m) for the two axes, shape (N, 2)."""
    from mimoilc.core.reference import fourth_order_profile

    r1 = fourth_order_profile(0.02, 0.1, 2.0, 100.0, 1e4, Ts, n_samples, t_start=0.05)
    r2 = fourth_order_profile(-0.01, 0.1, 2.0, 100.0, 1e4, Ts, n_samples, t_start=0.1)
    return np.column_stack([r1, r2])


# ------------------------------------------------------------------ E11 (H-infinity) test plants
HINF_TS = 1e-3


def siso_nmp(a, delay=0, Ts=HINF_TS):
    """SP = z^-delay (1 - a z^-1): one zero at ``a`` (non-minimum phase for ``|a| > 1``)."""
    if delay == 0:
        return StateSpaceModel([[0.0]], [[1.0]], [[-a]], [[1.0]], Ts)
    n = delay + 1
    A = np.diag(np.ones(n - 1), -1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    C = np.zeros((1, n))
    C[0, delay - 1], C[0, delay] = 1.0, -a
    return StateSpaceModel(A, B, C, [[0.0]], Ts)


def rot(t):
    """2 x 2 rotation by ``t`` [rad]."""
    return np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])


def mimo_nmp(a1, a2, tu=0.3, tv=1.1, Ts=HINF_TS):
    """2 x 2 ``U diag(1 - a1 z^-1, 1 - a2 z^-1) V^T`` with rotations U, V (zeros a1, a2)."""
    U, V = rot(tu), rot(tv)
    return StateSpaceModel(np.zeros((2, 2)), V.T, U @ np.diag([-a1, -a2]), U @ V.T, Ts)


def first_order_q(c, n=1, Ts=HINF_TS):
    """``Q = q_c~ q_c I_n`` with ``q_c = (1 - c) / (1 - c z^-1)``."""
    from mimoilc import ZeroPhaseFilter

    return ZeroPhaseFilter([1 - c], [1.0, -c], n, Ts)


def w_first_order(c, z):
    """W(z) = q_c(z)^2, q_c = (1 - c)/(1 - c z^-1)."""
    return ((1 - c) / (1 - c / z)) ** 2


def minphase_model(n, p, seed, radius=0.95):
    """A random stable p x p drss model (python-control) whose transmission zeros all lie in
    ``|z| < radius`` (Ts = 1)."""
    import control

    from mimoilc.core.systems import as_model

    np.random.seed(seed)
    while True:
        s = control.drss(n, p, p)
        s.dt = 1.0
        g = as_model(s)
        if g.minimal().n_states == n and np.all(np.abs(g.zeros()) < radius):
            return g


def flint_response(m, w, prec: int = 128):
    """``C (e^{jw} I - A)^-1 B + D`` of a state-space model in ``prec``-bit ball arithmetic
    (python-flint), solved per frequency and rounded to double, shape ``(n, p, q)``: the
    reference of the frequency-response tests."""
    import flint

    old = flint.ctx.prec
    flint.ctx.prec = prec
    try:
        def mat(M):
            return flint.acb_mat([[flint.acb(float(x)) for x in row] for row in np.asarray(M)])

        A, B, C, D = (mat(x) for x in (m.A, m.B, m.C, m.D))
        eye = flint.acb_mat([[int(i == j) for j in range(m.n_states)]
                             for i in range(m.n_states)])
        out = []
        for wk in w:
            H = C * (eye * flint.acb(0, float(wk)).exp() - A).solve(B) + D
            out.append([[complex(float(e.real.mid()), float(e.imag.mid())) for e in row]
                        for row in H.tolist()])
    finally:
        flint.ctx.prec = old
    return np.array(out)


def naive_lifted(m, N):
    """The lifted ``G`` (``N p x N q``) column by column: the response (naive recursion,
    :func:`naive_simulate`) to a unit impulse at each sample and input."""
    p, q = m.shape
    G = np.zeros((N * p, N * q))
    for t in range(N):
        for j in range(q):
            u = np.zeros((N, q))
            u[t, j] = 1.0
            G[:, t * q + j] = naive_simulate(m.A, m.B, m.C, m.D, u).ravel()
    return G


def control_e3(sp, L, Q, w):
    """E3 of a square loop from python-control's frequency responses of ``SP`` and ``Lbar``,
    the preview as ``e^{jwp}``, ``|q|^2`` from ``Q`` and numpy's SVD, shape ``(n,)``."""
    p = sp.shape[0]
    G = np.moveaxis(np.asarray(sp.to_control().frequency_response(w / sp.Ts).complex)
                    .reshape(p, p, -1), -1, 0)
    Lb = np.moveaxis(np.asarray(L.lbar.to_control().frequency_response(w / sp.Ts).complex)
                     .reshape(p, p, -1), -1, 0)
    X = np.eye(p) - np.exp(1j * w * L.preview)[:, None, None] * Lb @ G
    gain = 1.0 if Q is None else Q.scalar_response(w)
    return gain * np.linalg.svd(X, compute_uv=False)[:, 0]
