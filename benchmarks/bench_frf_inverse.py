"""frf-inverse (from the measured FRF alone) against MIMO ZPETC on the printer surrogate.

Both laws learn on the *true* printer loop (``printer_setup().problem``: true SP and S, the
study's reference, N = 2001); Q is tuned by ``tune_q`` on the measured FRF ``frf_SP`` (the
study's simulated measurement, 0.5-500 Hz, 2 % noise). MIMO ZPETC is designed on the perturbed
design model; frf-inverse uses only the FRF (Tikhonov rel = 1e-2, zero outside the band). The
error is run for many trials, so its last values are the asymptotic error (the change over the
last trial is printed). A second frf-inverse line uses a measurement down to 0.05 Hz, to show
what the unmeasured band below 0.5 Hz costs. Run: ``python benchmarks/bench_frf_inverse.py``.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

warnings.simplefilter("ignore")


def main(n_trials: int = 300) -> None:
    import mimoilc as mi
    from mimoilc.analysis.criteria import e3
    from mimoilc.analysis.qtuning import tune_q
    from mimoilc.analysis.trials import ilc_update
    from mimoilc.learning.frf_inverse import design_frf_inverse
    from mimoilc.studies.printer.model import measured_frf
    from mimoilc.studies.printer.study import printer_setup

    su = printer_setup()
    pb = su.problem
    e0 = pb.initial_error()

    def run(update):
        f = np.zeros((pb.n_samples, 2))
        norms = []
        for j in range(n_trials + 1):
            e = pb.error(f, e0)
            norms.append(np.linalg.norm(e))
            if j < n_trials:
                f = update(f, e, j)
        return np.array(norms), e

    rows = []
    t0 = time.perf_counter()
    d = mi.design(su.sp_model, "mimo-zpetc")
    t = tune_q(su.frf_SP, d.filter, 2)
    e3_true = e3(su.loop.SP, d.filter, t.filter).max
    nz, ez = run(lambda f, e, j: ilc_update(f, e, d.filter, t.filter))
    rows.append(("MIMO ZPETC (model), Q tuned on FRF", t.cutoff_hz, e3_true, nz, ez))

    def frf_inverse(frf):
        d0 = design_frf_inverse(frf, None)
        tq = tune_q(frf, d0.law.filter_frf(), 2)
        law = design_frf_inverse(frf, tq.filter).law
        wd = np.linspace(frf.w[0], frf.w[-1], 4000)
        Lt = mi.FRF(wd, law.response(wd), frf.Ts)
        return law, tq, e3(mi.FRF.from_model(su.loop.SP, wd), Lt, tq.filter).max

    law, tq, e3i = frf_inverse(su.frf_SP)
    # per-line contraction of the law on the true plant (Q = 1 there): spectral radius of I - L SP
    G0 = su.loop.SP.freqresp(su.frf_SP.w)
    rho = np.max(np.abs(np.linalg.eigvals(np.eye(2) - law.L @ G0)), axis=1)
    print(f"frf-inverse per-line contraction on the true plant: max {rho.max():.3g} at "
          f"{su.frf_SP.freq_hz[np.argmax(rho)]:.4g} Hz, median {np.median(rho):.3g}")
    ni, ei = run(law.update)
    rows.append(("frf-inverse, FRF 0.5-500 Hz", tq.cutoff_hz, e3i, ni, ei))
    fP = measured_frf(su.params_true, f_min_hz=0.05, n_freq=600)
    Pm, Cm = fP.data, su.C.freqresp(fP.w)
    frf2 = mi.FRF(fP.w, np.linalg.solve(np.eye(2) + Pm @ Cm, Pm), su.Ts)
    law2, tq2, e3i2 = frf_inverse(frf2)
    n2, e2 = run(law2.update)
    rows.append(("frf-inverse, FRF 0.05-500 Hz", tq2.cutoff_hz, e3i2, n2, e2))
    print(f"printer surrogate, N = {pb.n_samples}, {n_trials} trials on the true loop "
          f"({time.perf_counter() - t0:.0f} s)")
    print(f"{'law':38s} {'Q cut-off':>10s} {'E3 true':>8s} {'||e_0||':>9s} "
          f"{'||e_end||':>10s} {'ratio':>9s} {'peak |e_end| x':>14s} {'last change':>11s}")
    for name, fc, e3v, n, e in rows:
        print(f"{name:38s} {fc:8.4g} Hz {e3v:8.4g} {n[0]:9.4g} {n[-1]:10.4g} "
              f"{n[-1] / n[0]:9.3g} {np.max(np.abs(e[:, 0])):14.3g} "
              f"{abs(n[-1] - n[-2]) / n[-1]:11.2g}")


if __name__ == "__main__":
    main()
