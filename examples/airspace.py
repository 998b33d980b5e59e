"""No-fly zones and an operating area: every method's answer is checked on every segment.

The default scenario with a no-fly zone over its best static point x*, a non-convex
"building" across the straight path and an operating area (examples/scenarios/airspace.toml).

Usage: python examples/airspace.py [OUT_DIR]   (default: a new temporary folder)
"""

import sys
import tempfile
from pathlib import Path

from uavap import plotting, solve
from uavap.io import load_scenario
from uavap.model.geodesic import shortest_admissible_length

HERE = Path(__file__).resolve().parent
out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="uavap-"))

scenario = load_scenario(HERE / "scenarios" / "airspace.toml")
print(f"shortest admissible path start -> end: {shortest_admissible_length(scenario):.4f} "
      f"(straight line {scenario.uav.travel_distance:.4f}); shortest horizon "
      f"{scenario.min_horizon:.4f}, T = {scenario.horizon:g}")

results = []
for method in ("straight", "flyhover", "dp", "nlp", "auto"):
    result = solve(scenario, method)
    worst = min(c.worst_margin for c in result.feasibility.checks
                if c.name.startswith(("no_fly_zone", "area")))
    print(f"{method:9s} J = {result.throughput:8.4f}  {result.status:10s} "
          f"{result.feasibility.summary()}; worst airspace margin {worst:+.2e}")
    assert result.feasibility.feasible, result.feasibility.summary()
    results.append(result)

auto = results[-1]
hover = auto.trajectory.waypoints[len(auto.trajectory.waypoints) // 2]
print(f"auto hovers near ({hover[0]:.3f}, {hover[1]:.3f}), on the border of the zone over x*")
handles = plotting.plot_trajectory([results[1], auto])
plotting.save_figure(handles.ax.figure, out / "airspace.png")
plotting.close(handles.ax.figure)
print(f"wrote {out / 'airspace.png'}")
