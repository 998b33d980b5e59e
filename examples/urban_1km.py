"""An urban cell in the field's units: every method, its normalised twin, and flight plans.

H = 100 m, V = 30 m/s, 8 users over 1 km x 1 km at 20 dBm, noise -110 dBm, beta0 = -60 dB,
1 MHz, T = 200 s (scenarios/urban-1km.toml). Prints each method's throughput in bits, its
time and its agreement with the same problem in normalised units; writes the figure of the
README (axes in metres) and the auto plan as CSV, GeoJSON, KML and a QGroundControl plan.

Usage: python examples/urban_1km.py [OUT_DIR]   (default: a new temporary folder)
"""

import sys
import tempfile
import time
from pathlib import Path

from uavap import plotting, solve
from uavap.io import load_scenario, write_result
from uavap.io.exports import Origin, export_result
from uavap.model.units import format_throughput, normalise
from uavap.result import make_result
from uavap.util import format_bits

HERE = Path(__file__).resolve().parent
out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="uavap-"))

scenario = load_scenario(HERE / "scenarios" / "urban-1km.toml")
twin = normalise(scenario)  # h = V = 1, SNR gains g h^-alpha: the paper's units
print(f"{'method':<9} {'throughput':>11} {'bit/Hz':>11} {'gap':>7} {'time':>7}  normalised twin")
results = {}
for method in ("straight", "flyhover", "dp", "sca", "nlp", "auto"):
    started = time.perf_counter()
    result = solve(scenario, method)
    elapsed = time.perf_counter() - started
    same = twin.throughput(solve(twin.scenario, method).throughput)
    results[method] = result
    print(f"{method:<9} {format_throughput(scenario, result.throughput):>11} "
          f"{result.throughput:11.4f} {100 * result.gap:6.3f}% {elapsed:6.2f}s  "
          f"rel. diff {abs(same - result.throughput) / result.throughput:.1e}")

best = results["auto"]
write_result(out / "urban-auto.json", best)
origin = Origin(48.8566, 2.3522, 35.0)  # the scenario's (0, 0): x east, y north
reports = {fmt: export_result(best, fmt, out / f"urban{suffix}", origin=origin)
           for fmt, suffix in (("csv", ".csv"), ("geojson", ".geojson"), ("kml", ".kml"),
                               ("qgc-plan", ".plan"))}
for report in reports.values():
    print(report.summary())
# The QGroundControl mission as flown (straight legs at the commanded speeds, a loiter at x*).
mission = reports["qgc-plan"].simplification
flown = make_result(scenario, mission.trajectory, method="qgc-plan", status="heuristic")
handles = plotting.plot_trajectory(
    [best, flown, results["straight"]],
    labels=[f"auto ({format_bits(best.throughput_bits)})",
            f"QGC mission, {mission.n_after} waypoints ({format_bits(flown.throughput_bits)}, "
            f"-{100 * mission.loss:.2f} %)",
            f"straight ({format_bits(results['straight'].throughput_bits)})"],
    title="urban-1km: H = 100 m, V = 30 m/s, T = 200 s, 1 MHz")
plotting.save_figure(handles.ax.figure, out / "urban_1km.png")
plotting.close(handles.ax.figure)
print(f"wrote {out}")
