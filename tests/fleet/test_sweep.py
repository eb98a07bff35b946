"""Sweeps over many plants: identical rows under every scheduler, bad inputs, lost workers,
the robust law and the printer Monte Carlo (seeded)."""

from __future__ import annotations

import csv
import json
import os
import sys

import cloudpickle
import numpy as np
import pytest

import mimoilc as mi
from mimoilc.cli import main
from mimoilc.fleet import SweepSpec, TaskFailure, run_tasks, sweep
from mimoilc.fleet.engine import chunk_indices
from mimoilc.studies.example7 import example7_plant

distributed = pytest.importorskip("distributed")  # the optional [dask] extra

cloudpickle.register_pickle_by_value(sys.modules[__name__])

SCALES = (1.0, 1.05, 0.95, 1.1, 0.9, 1.2)


def _write_plants(folder, scales=SCALES, bad_at=2):
    G = example7_plant()
    paths = []
    for k, s in enumerate(scales):
        g = G.scaled(s)
        path = folder / f"p{k}.npz"
        np.savez(path, A=g.A, B=g.B, C=g.C, D=g.D, Ts=g.Ts)
        paths.append(str(path))
    bad = folder / "bad.npz"
    bad.write_text("not an archive")
    paths.insert(bad_at, str(bad))
    return paths


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster

    c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                     silence_logs=40)
    yield c
    c.close()


def _strip(rows):
    return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]


SPEC = SweepSpec("multiloop-zpetc", q_order=2, q_tune=True, criterion="E8", trial_length=60)


def test_chunks_cover_every_index_once():
    for n, w in [(0, 2), (1, 4), (7, 2), (200, 2), (5, 10)]:
        ch = chunk_indices(n, w)
        assert sorted(i for c in ch for i in c) == list(range(n))
        assert len(ch) <= max(1, 4 * w)


def test_rows_are_independent_of_the_design_run_directly(tmp_path):
    """Each row equals the library calls it stands for (tune_q, e8, lifted_convergence)."""
    paths = _write_plants(tmp_path)
    rows = sweep(paths, SPEC)
    assert [r["input"] for r in rows] == paths  # input order
    bad = rows[2]
    assert bad["error"].startswith("FileFormatError") and bad["criterion_max"] is None
    for path, r in zip(paths, rows):
        if path.endswith("bad.npz"):
            continue
        g = mi.load_plant(path)
        L = mi.design_multiloop_zpetc(g).filter
        t = mi.tune_q(g, L, 2, criterion="E8")
        lc = mi.lifted_convergence(g, L, t.filter, 60)
        assert r["error"] == ""
        assert r["q_cutoff_rad_per_sample"] == t.cutoff
        assert r["criterion_max"] == pytest.approx(t.criterion.max, rel=1e-12)
        # the tuned maximum is verified on a refined grid: never below the default grid's
        assert r["criterion_max"] >= mi.e8(g, L, t.filter).max * (1 - 1e-12)
        assert r["criterion_holds"] == (r["criterion_max"] < 1)
        assert r["finite_trial_spectral_radius"] == pytest.approx(lc.spectral_radius,
                                                                  rel=1e-9)
        assert r["finite_trial_converges"] == (lc.spectral_radius < 1)


@pytest.mark.slow
def test_identical_rows_serial_processes_and_tcp_cluster(tmp_path, cluster):
    paths = _write_plants(tmp_path)
    serial = sweep(paths, SPEC)
    procs = sweep(paths, SPEC, scheduler="processes", workers=2)
    tcp = sweep(paths, SPEC, scheduler=cluster.scheduler_address)
    assert _strip(serial) == _strip(procs) == _strip(tcp)
    assert sum(bool(r["error"]) for r in serial) == 1


def _die_once(item):
    """Kill the worker process the first time item 3 is seen (marker file), then succeed."""
    marker, value = item
    if value == 3 and not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(1)
    return value * 10


def _die_always(item):
    if item == 3:
        os._exit(1)
    return item * 10


@pytest.mark.slow
def test_worker_killed_mid_sweep_is_retried(tmp_path, cluster):
    marker = str(tmp_path / "died")
    out = run_tasks(_die_once, [(marker, k) for k in range(8)],
                    scheduler=cluster.scheduler_address)
    assert os.path.exists(marker)  # a worker really died
    assert out == [10 * k for k in range(8)]


@pytest.mark.slow
def test_task_that_always_kills_its_worker_is_reported_not_dropped(cluster):
    out = run_tasks(_die_always, list(range(8)), scheduler=cluster.scheduler_address)
    failed = [r for r in out if isinstance(r, TaskFailure)]
    assert failed and 3 in [r.index for r in failed]
    # every other item is either computed or reported: nothing silently missing
    for k, r in enumerate(out):
        assert r == 10 * k or (isinstance(r, TaskFailure) and r.index == k)


def test_cli_sweep_table_and_robust_law(tmp_path):
    paths = _write_plants(tmp_path)
    out = tmp_path / "table.csv"
    law = tmp_path / "law.npz"
    code = main([*paths, "--method", "mimo-zpetc", "--q-order", "2", "--q-tune",
                 "--out", str(out), "--robust-law", str(law), "--json"][0:0] +
                ["sweep", str(tmp_path), "--method", "mimo-zpetc", "--q-order", "2",
                 "--q-tune", "--margin", "0.01", "--out", str(out), "--robust-law", str(law)])
    assert code == 0
    with open(out) as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(paths) and sum(bool(r["error"]) for r in rows) == 1
    from mimoilc.learning.lawfile import load_law

    loaded = load_law(law)
    # independent check: the saved law's Q satisfies E3 on every good input
    good = [p for p in paths if not p.endswith("bad.npz")]
    worst = max(mi.e3(mi.load_plant(p), loaded.L, loaded.Q).max for p in good)
    assert worst < 0.99
    # and no higher cut-off in a 5 % step does for all of them (it is the limiting one)
    Q_hi = mi.ZeroPhaseFilter.butterworth(2, 1.05 * loaded.Q.cutoff, 2, loaded.L.Ts)
    assert max(mi.e3(mi.load_plant(p), loaded.L, Q_hi).max for p in good) >= 0.99


@pytest.mark.parametrize("argv, phrase", [
    (["sweep", "x.npz", "--method", "mimo-zpetc", "--out", "t.txt"], ".csv or .parquet"),
    (["sweep", "x.npz", "--method", "mimo-zpetc", "--out", "t.csv", "--scheduler", "mpi"],
     "scheduler must be one of"),
    (["sweep", "--out", "t.csv"], "give INPUT files"),
    (["sweep", "x.npz", "--method", "mimo-zpetc", "--q-cutoff", "0.1", "--out", "t.csv"],
     "needs a Q order"),
])
def test_cli_sweep_bad_options(tmp_path, capsys, argv, phrase):
    os.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and phrase in err[0]
    assert not (tmp_path / "t.csv").exists()


def test_monte_carlo_is_seeded_and_reproducible(tmp_path):
    from mimoilc.studies.printer.monte_carlo import draw_parameters

    a, b, c = draw_parameters(5, 11), draw_parameters(5, 11), draw_parameters(5, 12)
    assert a == b and a != c
    out = tmp_path / "mc"
    argv = ["sweep", "--printer-monte-carlo", "3", "--seed", "4", "--trial-length", "40",
            "--out", str(out)]
    assert main(argv) == 0
    first = json.loads((out / "monte_carlo.json").read_text())
    assert main(argv) == 0
    second = json.loads((out / "monte_carlo.json").read_text())
    assert first["laws"] == second["laws"]
    robust = first["laws"]["mimo-zpetc (E3, robust over the draws)"]
    assert robust["fraction_e3_holds"] == 1.0  # by construction, verified per machine
    assert (out / "monte_carlo_spectral_radius.png").stat().st_size > 1000
