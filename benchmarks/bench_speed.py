"""Speed goals on the printer (issue 12), each against the fastest realistic alternative in the
same run.

1. E3 on 10^5 frequencies (16-state SP, the MIMO ZPETC L as designed, 3rd-order Q):
   ``mimoilc.e3`` (the fused route of ``core.unit_sum``: SP, Lbar, Q and the 2x2 loop chunk by
   chunk in the calling thread; ``mimoilc`` the median wall time of 9 calls, 3 before each call
   of the alternative, ``mimoilc_best`` the fastest, ``mimoilc_cpu_time``/``_cpu_best`` the
   same in CPU time) against
   python-control's vectorised ``frequency_response`` of the *same* SP and Lbar (the preview as
   ``exp(j w p)``, Q as ``|q_c|^2``) plus numpy's batched SVD; both against a 128-bit
   reference on 200 frequencies (``reference_error_*``). On 10^5 frequencies the forms of SP
   and Lbar have extended-precision residues above basis condition 10 (``core.evaluate.
   long_grid_form``), included in ``mimoilc_first_call``. ``MIMOILC_BENCH_ONLY_E3=1`` runs
   this part alone.
2. Finite-trial verdict (norm and spectral radius of ``Q_N (I - L_N SP_N)``):
   ``lifted_convergence(method="operator")`` at N = 2001 (O(N): recursions, Lanczos, a bound)
   against the dense lifted matrices with ``numpy.linalg.norm`` and ``eigvals`` (the exact
   alternative) at ``N_DENSE`` (the dense cost grows as N^3; at N = 2001 it takes minutes).
3. One ILC trial (SP simulation, L, Q) at N = 2001 against ``control.forced_response``: the
   median of repeated trials (what a campaign pays per trial: the impulse responses of SP and
   Lbar are cached for the trial length) and, reported beside it, the first trial with fresh
   models. E3 likewise reports its first call (forms computed) beside the median.
4. H-infinity synthesis (printer, preview 3, the 3rd-order Q): the default level scan and the
   printer study's (``HINF_OPTIONS``), wall and CPU time, with one BLAS thread (what
   ``design_hinf`` does) against the default thread pool, measured as the machine is and, with
   ``MIMOILC_BENCH_BUSY=1``, again in the same run with a busy process per core.

Medians of a few repeats; the machine is shared, so only ratios from the same run mean much.
Prints a table and one ``RESULT {json}`` line per measurement (collected by ``run_all.py`` into
``benchmarks/results.json``). Run: ``python benchmarks/bench_speed.py``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
import warnings

import numpy as np

warnings.simplefilter("ignore")

N_DENSE = int(os.environ.get("MIMOILC_BENCH_N_DENSE", "500"))


def _fresh(m):
    """The same model without its cached forms (what a first call pays for)."""
    from mimoilc import StateSpaceModel

    return StateSpaceModel(m.A, m.B, m.C, m.D, m.Ts)


def _route(m):
    """Which evaluation route ``core.evaluate`` chose for a model."""
    f = m._modal
    if f is None:
        return "Schur"
    return "block-modal" if (f.powers or f.pairs.size or f.solves) else "modal"


def interleaved_times(fn_a, fn_b, repeat=3):
    """Medians of ``fn_a`` and ``fn_b`` timed alternately (``repeat`` times each)."""
    ta, tb = [], []
    for _ in range(repeat):
        for fn, ts in ((fn_a, ta), (fn_b, tb)):
            t = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t)
    return float(np.median(ta)), float(np.median(tb))


def result(name, ours, alternative=None, alt_name=None, unit="s", **extra):
    row = dict(name=name, mimoilc=ours, alternative=alternative, alternative_name=alt_name,
               unit=unit, ratio=None if alternative is None else alternative / ours, **extra)
    print("RESULT " + json.dumps(row))
    return row


def hinf_rows(sp, Q) -> list:
    """Part 4: ``design_hinf(sp, 3, Q)`` (default level scan) and the printer study's call (its
    ``HINF_OPTIONS``), wall and CPU time, one BLAS thread against the default pool; as the
    machine is and, with ``MIMOILC_BENCH_BUSY=1``, again in the same run with one busy process
    per core (``while True: pass``)."""
    import contextlib
    import subprocess
    import sys

    import mimoilc.hinf.design as hd
    from mimoilc.studies.printer.study import HINF_OPTIONS

    def timed(kw, repeat=3):
        walls, cpus, d = [], [], None
        for _ in range(repeat):
            t, c = time.perf_counter(), time.process_time()
            d = hd.design_hinf(sp, 3, Q, **kw)
            walls.append(time.perf_counter() - t)
            cpus.append(time.process_time() - c)
        return float(np.median(walls)), float(np.median(cpus)), d

    hd.design_hinf(sp, 3, Q)  # warm: imports, the BLAS controller
    out = []
    for n_busy in (0, 2) if os.environ.get("MIMOILC_BENCH_BUSY") else (0,):
        busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
                for _ in range(n_busy)]
        try:
            time.sleep(0.2 * n_busy)  # let the busy processes start
            for label, kw in (("default scan", {}), ("the study's scan", HINF_OPTIONS)):
                wall, cpu, d = timed(kw)
                alt = None
                if not kw:  # the default thread pool: what the code did before the limit
                    limiter = hd.blas_one_thread
                    hd.blas_one_thread = contextlib.nullcontext
                    try:
                        alt = timed(kw, repeat=1 if n_busy else 3)[0]
                    finally:
                        hd.blas_one_thread = limiter
                out.append(result(
                    f"H-infinity synthesis, printer, preview 3, {label}, {n_busy} busy "
                    "processes", wall, alt, None if alt is None else "same code, default BLAS "
                    "threads", cpu_time=cpu, busy_processes=n_busy, options=kw,
                    sb10dd_calls=d.n_iterations, gamma=d.gamma))
        finally:
            for b in busy:
                b.kill()
                b.wait()
    return out


def _acb_mat(M):
    import flint

    return flint.acb_mat([[flint.acb(float(x)) for x in row] for row in np.asarray(M)])


def reference_e3(sp, L, Q, w, prec=128):
    """E3 from ``prec``-bit ball arithmetic (python-flint): ``(zI - A) x = B`` solved per
    frequency for ``SP`` and ``Lbar``, ``I - z^p Lbar SP`` formed in the same precision and
    rounded; the 2x2 SVD and ``|q_c|^2`` (``scipy.signal.sosfreqz``) in double. Exact for the
    stored double-precision matrices to far below the errors compared."""
    import flint
    import scipy.signal

    old = flint.ctx.prec
    flint.ctx.prec = prec
    try:
        mats = []
        for m in (sp, L.lbar):
            n = m.n_states
            eye = flint.acb_mat([[1 if i == j else 0 for j in range(n)] for i in range(n)])
            mats.append((_acb_mat(m.A), _acb_mat(m.B), _acb_mat(m.C), _acb_mat(m.D), eye))
        q = sp.shape[1]
        eye_q = flint.acb_mat([[1 if i == j else 0 for j in range(q)] for i in range(q)])
        X = np.empty((len(w), q, q), dtype=complex)
        for k, wk in enumerate(w):
            z = flint.acb(0, float(wk)).exp()
            G, Lb = (C * (eye * z - A).solve(B) + D for A, B, C, D, eye in mats)
            M = eye_q - Lb * G * z ** L.preview
            X[k] = [[complex(float(e.real.mid()), float(e.imag.mid())) for e in row]
                    for row in M.tolist()]
    finally:
        flint.ctx.prec = old
    gain = np.abs(scipy.signal.sosfreqz(Q.sos, w)[1]) ** 2
    return gain * np.linalg.svd(X, compute_uv=False)[:, 0]


def e3_rows(sp, L, Q, w):
    """Part 1: E3 against python-control + batched SVD, interleaved, with both checked against
    :func:`reference_e3` on 200 frequencies (the 100 where the two differ most and 100 evenly
    spread): ``reference_error_*`` norm-wise (relative to the reference curve's maximum),
    ``*_pointwise`` the largest relative error at one frequency (E3 spans many decades)."""
    from mimoilc.analysis.criteria import e3

    sp_c, lb_c = sp.to_control(), L.lbar.to_control()

    def e3_control():
        G = np.moveaxis(sp_c.frequency_response(w / sp.Ts).complex, -1, 0)
        Lw = np.exp(1j * w * L.preview)[:, None, None] * np.moveaxis(
            lb_c.frequency_response(w / sp.Ts).complex, -1, 0)
        X = Q.scalar_response(w)[:, None, None] * (np.eye(2) - Lw @ G)
        return np.linalg.svd(X, compute_uv=False)[:, 0]

    # cold: fresh models, so the first call includes the (block-)modal forms of SP and Lbar
    sp_f, L_f = _fresh(sp), dataclasses.replace(L, lbar=_fresh(L.lbar))
    t0 = time.perf_counter()
    ours = e3(sp_f, L_f, Q, w).values
    t_cold = time.perf_counter() - t0
    ctrl = e3_control()
    diff = np.abs(ours - ctrl)
    agree = float(np.max(diff) / np.max(ctrl))
    idx = np.unique(np.r_[np.argsort(diff)[-100:], np.linspace(0, w.size - 1, 100).astype(int)])
    exact = reference_e3(sp, L, Q, w[idx])

    def errors(v):
        err = np.abs(v[idx] - exact)
        return float(err.max() / exact.max()), float(np.max(err / exact))

    err_ours, err_ours_pt = errors(ours)
    err_ctrl, err_ctrl_pt = errors(ctrl)
    walls, cpus, t_alt = [], [], []
    # interleaved (3 of ours, the alternative, 3 of ours, ...): the load of the shared machine
    # drifts over the seconds the alternative takes, and the ratio should compare like with like
    for _ in range(3):
        for _ in range(3):
            t, c = time.perf_counter(), time.process_time()
            e3(sp, L, Q, w)
            walls.append(time.perf_counter() - t)
            cpus.append(time.process_time() - c)
        t = time.perf_counter()
        e3_control()
        t_alt.append(time.perf_counter() - t)
    row = result("E3, printer, 10^5 frequencies", float(np.median(walls)),
                 float(np.median(t_alt)),
                 "python-control frequency_response + numpy batched SVD",
                 max_relative_difference=agree, mimoilc_first_call=t_cold,
                 mimoilc_best=min(walls), mimoilc_cpu_time=float(np.median(cpus)),
                 mimoilc_cpu_best=min(cpus),
                 reference="128-bit ball arithmetic (python-flint), 200 frequencies",
                 reference_error_mimoilc=err_ours, reference_error_control=err_ctrl,
                 reference_error_mimoilc_pointwise=err_ours_pt,
                 reference_error_control_pointwise=err_ctrl_pt,
                 lbar_states=L.lbar.n_states, lbar_route=_route(L.lbar), sp_route=_route(sp))
    return [row], agree


def main() -> None:
    import control

    from mimoilc.analysis.criteria import lifted_convergence
    from mimoilc.analysis.qtuning import tune_q
    from mimoilc.inversion.mimo_zpetc import design_mimo_zpetc
    from mimoilc.studies.printer.study import printer_setup

    su = printer_setup()
    sp = su.sp_model
    L = design_mimo_zpetc(sp).filter
    Q = tune_q(su.frf_SP, L, 3).filter
    print(f"printer: SP {sp.n_states} states, L {L.lbar.n_states} states (preview {L.preview}),"
          f" Q order {Q.order}")

    # ---- 1. E3 on 10^5 frequencies
    w = np.linspace(0.0, np.pi, 100_000)
    rows, agree = e3_rows(sp, L, Q, w)
    if os.environ.get("MIMOILC_BENCH_ONLY_E3"):
        return

    # ---- 2. finite-trial verdict
    t0 = time.perf_counter()
    lc = lifted_convergence(sp, L, Q, 2001, method="operator")
    t_op = time.perf_counter() - t0
    t0 = time.perf_counter()
    lc_small = lifted_convergence(sp, L, Q, N_DENSE, method="operator")
    t_op_small = time.perf_counter() - t0
    t0 = time.perf_counter()
    dense = lifted_convergence(sp, L, Q, N_DENSE, method="dense")
    t_dense = time.perf_counter() - t0
    rows.append(result("finite-trial verdict, printer, N = 2001 (operator)", t_op, None, None,
                       norm=lc.norm, norm_bound=lc.norm_bound, bound=lc.bound,
                       spectral_radius=lc.spectral_radius, verdict=lc.describe()))
    rows.append(result(f"finite-trial verdict, printer, N = {N_DENSE}", t_op_small, t_dense,
                       "dense lifted matrices, numpy norm + eigvals",
                       norm_difference=abs(lc_small.norm - dense.norm),
                       bound_holds=bool(lc_small.norm_bound is None
                                        or lc_small.norm_bound >= dense.norm)))

    # ---- 3. one ILC trial
    prob = su.problem
    e0 = prob.initial_error()
    f = 1e-3 * np.random.default_rng(0).standard_normal(e0.shape)
    spp = prob.sp
    spp_c, lb_c = spp.to_control(), L.lbar.to_control()
    p = L.preview

    def trial_mimoilc():
        return Q.apply(f + L.apply(e0 - spp.simulate(f)))

    def trial_control():
        y = np.atleast_2d(control.forced_response(spp_c, U=f.T).outputs).T
        le = np.atleast_2d(control.forced_response(lb_c, U=(e0 - y).T).outputs).T
        le = np.vstack([le[p:], np.zeros((p, le.shape[1]))])
        return Q.apply(f + le)

    # first trial with fresh models: includes the forms and the impulse responses that the
    # following trials of the same length reuse
    spp_keep, L_keep = spp, L
    spp, L = _fresh(spp_keep), dataclasses.replace(L_keep, lbar=_fresh(L_keep.lbar))
    t0 = time.perf_counter()
    a = trial_mimoilc()
    t_first = time.perf_counter() - t0
    spp, L = spp_keep, L_keep
    b = trial_control()
    rel = float(np.max(np.abs(a - b)) / np.max(np.abs(b)))
    t_trial, t_trial_ctrl = interleaved_times(trial_mimoilc, trial_control, 5)
    rows.append(result("one ILC trial, printer, N = 2001", t_trial,
                       t_trial_ctrl, "control.forced_response (SP and Lbar)",
                       max_relative_difference=rel, mimoilc_first_trial=t_first))

    # ---- 4. H-infinity synthesis, as the machine is and (MIMOILC_BENCH_BUSY=1) loaded
    rows += hinf_rows(sp, Q)

    print()
    print(f"{'what':58s} {'mimoilc':>10s} {'alternative':>12s} {'ratio':>7s}")
    for r in rows:
        alt = "" if r["alternative"] is None else f"{r['alternative']:10.3f} s"
        ratio = "" if r["ratio"] is None else f"{r['ratio']:6.1f}x"
        print(f"{r['name']:58s} {r['mimoilc']:8.3f} s {alt:>12s} {ratio:>7s}")
    print(f"verdict at N = 2001: {lc.describe()}")
    print(f"agreement: E3 {agree:.1e} relative; trial {rel:.1e} relative; operator vs dense norm "
          f"at N = {N_DENSE}: {abs(lc_small.norm - dense.norm):.1e}")


if __name__ == "__main__":
    main()
