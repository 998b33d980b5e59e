"""Quick start: solve the default scenario, check the answer, save a result and a figure.

Usage: python examples/quick_start.py [OUT_DIR]   (default: a new temporary folder)
"""

import sys
import tempfile
from pathlib import Path

from uavap import plotting, solve
from uavap.checks import check_result, format_report
from uavap.io import load_scenario, write_result

HERE = Path(__file__).resolve().parent
out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="uavap-"))

scenario = load_scenario(HERE / "scenarios" / "default.toml")  # the paper's setting, T = 24
result = solve(scenario)  # method="auto": seeds polished by the NLP
print(f"{result.method}: {result.verdict}; J = {result.throughput:.4f} bit/Hz, "
      f"upper bound {result.upper_bound:.4f} (gap {100 * result.gap:.2f} %)")
print(format_report(check_result(result)))  # Props. 1-3 and Pontryagin, PASS/FAIL

write_result(out / "result.json", result)  # reload with uavap.io.load_result
handles = result.plot()  # the trajectory over the rate map
plotting.save_figure(handles.ax.figure, out / "trajectory.png")
plotting.close(handles.ax.figure)
print(f"wrote {out / 'result.json'} and {out / 'trajectory.png'}")
