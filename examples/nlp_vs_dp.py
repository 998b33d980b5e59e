"""The paper's two numerical methods side by side (Sec. V, Figs. 3 and 6) for T = 16.

* NLP (direct method, eq. 11) from the straight line and from fly-hover-fly: the straight
  start ends in a local optimum 19 % worse (it detours to the secondary users: the
  problem is non-convex);
* DP on the paper's lattice (step 0.1, hover + 8 neighbours, eqs. 12-17): the exact lattice
  optimum, slower than the continuum because axis moves fly at V / sqrt(2);
* the NLP started from the DP plan, which recovers the continuous optimum.

Usage: python examples/nlp_vs_dp.py [OUT_DIR]   (default: a new temporary folder)
"""

import sys
import tempfile
from pathlib import Path

from uavap import plotting, solve
from uavap.checks import check_result
from uavap.io import load_scenario

HERE = Path(__file__).resolve().parent
out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="uavap-"))
scenario = load_scenario(HERE / "scenarios" / "default.toml").with_horizon(16.0)

dp = solve(scenario, "dp", {"grid_step": 0.1, "stencil": "paper", "progress": False})
runs = {
    "nlp from straight": solve(scenario, "nlp", {"init": "straight"}),
    "nlp from flyhover": solve(scenario, "nlp", {"init": "flyhover"}),
    "dp (step 0.1, paper stencil)": dp,
    "nlp from dp": solve(scenario, "nlp", {"init": dp}),
}
print(f"T = {scenario.horizon:g}, upper bound {dp.upper_bound:.4f}")
for name, result in runs.items():
    verdict = "PASS" if check_result(result).passed else "FAIL"
    print(f"  {name:<30} J = {result.throughput:8.4f}  gap {100 * result.gap:5.2f} %  "
          f"checks {verdict}  {result.stats['wall_time_s']:.2f} s  ({result.verdict})")

# Plans with the same path (the three NLP optima) are drawn once and listed together.
drawn = plotting.plot_trajectory(
    list(runs.values()), time_tick_every=2.0,
    title=f"NLP vs DP, T = {plotting.time_text(scenario.horizon, scenario)}",
    labels=[f"{name}: {r.objective_text()}" for name, r in runs.items()],
)
figure = drawn.ax.figure
plotting.save_figure(figure, out / "nlp_vs_dp.png")
plotting.close(figure)
print(f"wrote {out / 'nlp_vs_dp.png'}")
