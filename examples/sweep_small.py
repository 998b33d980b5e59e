"""A small Monte Carlo sweep in a few seconds: throughput against the horizon over user drops.

Run with ``python examples/sweep_small.py [OUT_DIR]``. It parses a sweep (the same structure
as a sweep file, see docs/sweeps.md), solves it on a local process pool into a SQLite store,
runs it again to show that finished cases are skipped, and writes a CSV and a figure.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from uavap import plotting
from uavap.sweeps import (
    SweepStore,
    export,
    parse_sweep,
    run_sweep,
    status_table,
    summarise,
    summary_records,
)

ROOT = Path(__file__).resolve().parent

SWEEP = {
    "name": "sweep-small",
    "base": str(ROOT / "scenarios" / "default.toml"),
    "methods": ["straight", "flyhover", "nlp"],
    "axes": {
        "horizon": [12.0, 16.0, 20.0, 24.0],
        "users": {"count": 4, "drops": 4, "area": [[0.0, 0.0], [8.0, 8.0]], "seed": 1},
    },
    "options": {"nlp": {"n_intervals": 30}},
    "run": {"continuation": True, "batch_seconds": 0.5},
}


def main(out_dir: Path) -> None:
    spec = parse_sweep(SWEEP, source="sweep_small")
    store_path = out_dir / "sweep-small.sqlite"
    with SweepStore(store_path) as store:
        report = run_sweep(spec, store, workers=2, progress=False)
        print(f"solved {report.solved} of {report.total} in {report.wall_time_s:.1f} s")
        again = run_sweep(spec, store, workers=2, progress=False)
        print(f"second run: {again.skipped} already stored, {again.solved} solved")
        print(status_table(spec, store))
        export(spec, store, out_dir / "sweep-small.csv")
        records = summary_records(store, "horizon")
    throughput = summarise(records, "horizon")
    for method, s in sorted(throughput.items()):
        cells = "  ".join(f"T={x:g}: {m:6.2f} [{lo:6.2f}, {hi:6.2f}]"
                          for x, m, lo, hi in zip(s["x"], s["mean"], s["low"], s["high"],
                                                  strict=True))
        print(f"{method:<9} {cells}")
    fig, axes = plotting.new_figure(1, 2, figsize=(10.0, 4.0))
    plotting.plot_sweep(throughput, "horizon", ax=axes[0])
    plotting.plot_sweep(summarise(records, "horizon", "gap"), "horizon", y="gap", ax=axes[1])
    plotting.save_figure(fig, out_dir / "sweep-small.png")
    plotting.close(fig)
    print(f"store, CSV and figure in {out_dir}")


if __name__ == "__main__":
    if len(sys.argv) > 1:
        target = Path(sys.argv[1])
        target.mkdir(parents=True, exist_ok=True)
        main(target)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            main(Path(tmp))
