"""Scaling of ``uavap sweep``: 200 cases on 1 and 2 workers, process pool and Dask.

The sweep: the default scenario's geometry (start (0,0), end (8,8), h = V = 1) with 10 random
drops of 5 users in the 8 x 8 square and 20 horizons T = 12 ... 31, method ``nlp`` (N = 60,
continuation along the horizon), 200 (case, method) pairs. Each configuration solves the
whole sweep into a fresh store:

* ``pool``: :class:`concurrent.futures.ProcessPoolExecutor` (forkserver), 1 and 2 workers;
* ``dask``: a ``LocalCluster`` with 1 and 2 single-threaded worker processes (started
  before the clock; ``MALLOC_TRIM_THRESHOLD_`` not set, see :func:`uavap.sweeps.configure_dask`);
* ``--trim`` adds Dask with 2 workers and Dask's default ``MALLOC_TRIM_THRESHOLD_=65536``.

Columns: wall time (pool start-up included), start-up (pool: starting the workers;
Dask: connecting, the cluster is started before the clock), the run phase ``wall -
startup``, speed-ups against the same executor on 1 worker (on the wall time and on the run
phase), case time (sum over cases of the worker-side time per case, bound and evaluation
included) and the per-case overhead ``(run * workers - case time) / cases``: scheduling,
pickling, commits and idle workers at the tail. Every configuration must store the same
results.

Run: ``.venv/bin/python benchmarks/sweep_scaling.py [--quick] [--trim]``. Not a test.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

from uavap.sweeps import SweepStore, configure_dask, parse_sweep, run_sweep

ROOT = Path(__file__).resolve().parents[1]


def sweep_spec(drops: int, horizons: int) -> dict:
    return {
        "name": "scaling",
        "base": str(ROOT / "examples" / "scenarios" / "default.toml"),
        "methods": ["nlp"],
        "axes": {
            "horizon": [12.0 + i for i in range(horizons)],
            "users": {"count": 5, "drops": drops, "area": [[0, 0], [8, 8]], "seed": 2024},
        },
        "options": {"nlp": {"n_intervals": 60}},
        "run": {"continuation": True, "chain_length": 5, "batch_seconds": 1.0},
    }


def results_of(path: Path) -> dict:
    with SweepStore(path, readonly=True) as store:
        return {(r["case_id"], r["method"]): (r["throughput"], r["trajectory"])
                for r in store.records()}


def run_pool(spec, folder: Path, workers: int):
    path = folder / f"pool-{workers}.sqlite"
    with SweepStore(path) as store:
        report = run_sweep(spec, store, workers=workers, progress=False)
    return report, path


def run_dask(spec, folder: Path, workers: int, trim: bool = False):
    import dask
    from distributed import LocalCluster

    configure_dask()
    label = "trim" if trim else "dask"
    path = folder / f"{label}-{workers}.sqlite"
    environ = {"MALLOC_TRIM_THRESHOLD_": 65536} if trim else {}
    with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_":
                          environ.get("MALLOC_TRIM_THRESHOLD_")}):
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster:
            with SweepStore(path) as store:
                report = run_sweep(spec, store, scheduler=cluster.scheduler_address,
                                   progress=False)
    if trim:
        os.environ.pop("MALLOC_TRIM_THRESHOLD_", None)  # the nanny leaked it into this process
    return report, path


def main() -> None:
    quick = "--quick" in sys.argv
    trim = "--trim" in sys.argv
    drops, horizons = (4, 10) if quick else (10, 20)
    spec = parse_sweep(sweep_spec(drops, horizons), source="sweep_scaling")
    n = drops * horizons
    print(f"sweep_scaling: {n} cases (nlp, N = 60, {drops} drops x {horizons} horizons), "
          f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    rows = []
    reference = None
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        configs = [("pool", 1), ("pool", 2), ("dask", 1), ("dask", 2)]
        if trim:
            configs.append(("dask+trim", 2))
        for kind, workers in configs:
            if kind == "pool":
                report, path = run_pool(spec, folder, workers)
            else:
                report, path = run_dask(spec, folder, workers, trim=kind == "dask+trim")
            got = results_of(path)
            if reference is None:
                reference = got
            differ = [k for k in reference if got.get(k) != reference[k]]
            worst = max((abs(got[k][0] - reference[k][0]) for k in differ if k in got),
                        default=0.0)
            same = "yes" if not differ else f"{len(differ)} differ ({worst:.1e})"
            rows.append((kind, workers, report, same))
            print(f"  {kind:<10} {workers} workers: {report.wall_time_s:6.1f} s "
                  f"(load {os.getloadavg()[0]:.2f})", flush=True)
    base = {kind: r for kind, w, r, _ in rows if w == 1}
    print()
    print(f"{'executor':<10} {'workers':>7} {'wall s':>8} {'startup s':>10} {'speed-up':>9} "
          f"{'run s':>7} {'speed-up':>9} {'case s':>8} {'overhead ms/case':>17} "
          f"{'same results':>14}")
    print(f"{'':<10} {'':>7} {'':>8} {'':>10} {'(wall)':>9} {'':>7} {'(run)':>9}")
    for kind, workers, r, same in rows:
        one = base.get(kind.split("+")[0])
        run = r.wall_time_s - r.startup_s
        speed = f"{one.wall_time_s / r.wall_time_s:.2f}x" if one else "-"
        speed_run = f"{(one.wall_time_s - one.startup_s) / run:.2f}x" if one else "-"
        overhead = (run * workers - r.case_time_s) / max(1, r.solved)
        print(f"{kind:<10} {workers:>7} {r.wall_time_s:>8.2f} {r.startup_s:>10.2f} {speed:>9} "
              f"{run:>7.2f} {speed_run:>9} {r.case_time_s:>8.2f} {1000 * overhead:>17.1f} "
              f"{same:>14}")
    print(f"\nload average after: {os.getloadavg()[0]:.2f}; finished {time.strftime('%H:%M:%S')}")


if __name__ == "__main__":
    main()
