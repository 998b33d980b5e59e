"""Energy: a rotary-wing UAV access point on a battery budget, and bits per joule.

The urban cell of urban_1km.py (H = 100 m, V = 30 m/s, 8 users over 1 km x 1 km, T = 200 s,
1 MHz) with the rotary-wing propulsion model of Zeng, Xu and Zhang 2019 (Table I defaults,
scenarios/energy-1km.toml). Solves for throughput without a budget and under three energy
budgets, and for energy efficiency (bits per joule); prints throughput, exact energy, bits
per joule and the cruise speed of each answer next to the speeds of minimum power and of
maximum range; writes the figures of the paths, the speed profiles and the power.

Usage: python examples/energy.py [OUT_DIR]   (default: a new temporary folder)
"""

import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from uavap import plotting, solve
from uavap.io import load_scenario
from uavap.model.energy import power_model_summary
from uavap.model.energy_problems import EnergyBudget, scenario_cheapest_flight
from uavap.solvers.energy_plans import plan_summary
from uavap.util import format_bits

HERE = Path(__file__).resolve().parent
out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="uavap-"))

scenario = load_scenario(HERE / "scenarios" / "energy-1km.toml")
model = power_model_summary(scenario.propulsion, scenario.uav.max_speed)
v_mp, v_mr = model["min_power_speed_m_s"], model["max_range_speed_m_s"]
least = scenario_cheapest_flight(scenario)
print(f"power model: hover {model['hover_power_w']:.1f} W, min power {model['min_power_w']:.1f} W "
      f"at v_mp = {v_mp:.2f} m/s, max range {model['max_range_energy_j_per_m']:.2f} J/m at "
      f"v_mr = {v_mr:.2f} m/s, P(V) = {model['power_at_max_speed_w']:.1f} W")
print(f"cheapest admissible flight of T = {scenario.horizon:g} s: {least.energy / 1e3:.2f} kJ "
      f"({least.path_length:.0f} m at {least.speeds[0]:.2f} m/s)")

free = solve(scenario, "nlp")
cases = [("no budget", scenario)]
for share in (0.85, 0.7, 0.62):
    joules = round(share * free.energy_j, -2)
    cases.append((f"budget {joules / 1e3:.1f} kJ",
                  replace(scenario, constraints=(EnergyBudget(joules),))))
cases.append(("bits per joule", scenario.with_objective("energy_efficiency")))

print(f"\n{'problem':<17} {'throughput':>10} {'energy':>9} {'bit/J':>9} {'cruise':>11} "
      f"{'loiter':>7} {'time':>6}")
results = []
for label, sc in cases:
    started = time.perf_counter()
    result = free if sc is scenario else solve(sc, "nlp")
    elapsed = time.perf_counter() - started
    s = plan_summary(sc, result.trajectory)
    results.append((label, result))
    print(f"{label:<17} {format_bits(result.throughput_bits):>10} "
          f"{result.energy_j / 1e3:7.2f}kJ {result.throughput_bits / result.energy_j / 1e3:6.1f}k "
          f"{s['cruise_speed_m_s']:6.2f} m/s {s['loiter_time_s']:6.1f}s {elapsed:5.1f}s"
          f"{'' if result.success else '  (' + result.status + ')'}")
print(f"\ncruise speeds above; speed of maximum range v_mr = {v_mr:.2f} m/s, of minimum power "
      f"v_mp = {v_mp:.2f} m/s. With the horizon fixed every second costs at least "
      f"P(v_mp), so the loiter circles at v_mp and the legs speed up only as far as the "
      f"budget allows.")

# The speed of maximum range is the answer when the distance, not the time, is what costs:
# at T = 200 s every second costs at least P(v_mp), so bits per joule cruises slowly; at a
# horizon near the one the straight flight at v_mr needs, the legs fly near v_mr.
short = replace(scenario, horizon=80.0).with_objective("energy_efficiency")
tight = solve(short, "nlp")
cruise = plan_summary(short, tight.trajectory)["cruise_speed_m_s"]
print(f"bits per joule at T = {short.horizon:g} s (the straight line at v_mr takes "
      f"{scenario.uav.travel_distance / v_mr:.0f} s): cruise {cruise:.2f} m/s against "
      f"v_mr = {v_mr:.2f} m/s; at T = {scenario.horizon:g} s it cruises at "
      f"{plan_summary(cases[-1][1], results[-1][1].trajectory)['cruise_speed_m_s']:.2f} m/s: "
      "with time to spare, flying slowly costs less than loitering.")

labels = [f"{label}: {format_bits(r.throughput_bits)}, {r.energy_j / 1e3:.1f} kJ"
          for label, r in results]
handles = plotting.plot_trajectory([r for _, r in results], labels=labels,
                                   title="energy-1km: paths (H = 100 m, V = 30 m/s, T = 200 s)")
plotting.save_figure(handles.ax.figure, out / "energy_paths.png")
plotting.close(handles.ax.figure)
figure, axes = plotting.plt.subplots(3, 1, figsize=(7.0, 8.0), sharex=True,
                                     layout="constrained")
plotting.plot_speed([r for _, r in results], ax=axes[0], labels=[lb for lb, _ in results])
axes[0].axhline(v_mr / scenario.uav.max_speed, color="C3", lw=0.8, ls=":")
axes[0].axhline(v_mp / scenario.uav.max_speed, color="C2", lw=0.8, ls=":")
axes[0].set_title(f"speed profiles (dotted: v_mr = {v_mr:.1f} m/s, v_mp = {v_mp:.1f} m/s)",
                  fontsize="medium")
plotting.plot_power([r for _, r in results], axes=axes[1:], labels=[lb for lb, _ in results])
plotting.save_figure(figure, out / "energy_profiles.png")
plotting.close(figure)
print(f"wrote {out}")
