"""Energy budgets and bits per joule on examples/scenarios/energy-1km.toml (prints tables).

1. The throughput-vs-budget sweep: nlp (default N) without a budget, then with budgets
   from well above the free answer's energy down to 1 % above the cheapest admissible
   flight. Checks: a budget above the free answer's energy gives today's answer (relative
   difference printed), every answer's exact energy is within its budget, and the
   throughput decreases as the budget shrinks (to the solver's tolerance, 1e-8 relative).
   The figure ``energy_budget_sweep.png`` (in OUT_DIR) plots throughput and bits per joule
   against the budget.
2. ``energy_efficiency``: nlp and auto against every energy seed (the objective of each),
   and the cruise speeds of the answers next to v_mp and v_mr; then nlp at horizons 60, 80,
   120 and 200 s (the cruise speed against D / T, v_mp and v_mr).

Columns
-------
budget kJ    the energy budget (``-``: none)
thr          throughput of the nlp answer (Gbit, 1 MHz)
E kJ         its exact propulsion energy
bit/J        throughput / energy
cruise       time-weighted mean speed of the segments faster than 1.01 v_mp
loiter       time spent at most 1.01 v_mp (hovering or circling)
status, s    nlp status and wall time

Run: ``.venv/bin/python benchmarks/energy.py [OUT_DIR] [--quick]`` (about two minutes on
2 cores; ``--quick``: five budgets, N = 150).
"""

from __future__ import annotations

import itertools
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from uavap import solve
from uavap.io import load_scenario
from uavap.model.energy import power_model_summary
from uavap.model.energy_problems import EnergyBudget, scenario_cheapest_flight
from uavap.result import make_result
from uavap.solvers.energy_plans import energy_seeds, plan_summary

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    quick = "--quick" in sys.argv
    out = Path(args[0]) if args else Path(tempfile.mkdtemp(prefix="uavap-energy-"))
    out.mkdir(parents=True, exist_ok=True)
    scenario = load_scenario(ROOT / "examples" / "scenarios" / "energy-1km.toml")
    options = {"n_intervals": 150} if quick else {}
    model = power_model_summary(scenario.propulsion, scenario.uav.max_speed)
    v_mp, v_mr = model["min_power_speed_m_s"], model["max_range_speed_m_s"]
    least = scenario_cheapest_flight(scenario).energy
    print(f"v_mp = {v_mp:.3f} m/s, v_mr = {v_mr:.3f} m/s, cheapest flight {least / 1e3:.3f} kJ")

    started = time.perf_counter()
    free = solve(scenario, "nlp", options)
    free_time = time.perf_counter() - started
    fractions = ([1.5, 0.95, 0.8, 0.7, 0.62] if quick else
                 [1.5, 1.0, 0.95, 0.9, 0.85, 0.8, 0.75, 0.7, 0.66, 0.63, 0.61, 0.6])
    budgets = [max(f * free.energy_j, 1.01 * least) for f in fractions]
    budgets = sorted(set(round(b, 3) for b in budgets), reverse=True)
    print(f"\n{'budget kJ':>9} {'thr Gbit':>10} {'E kJ':>8} {'bit/J':>8} {'cruise':>7} "
          f"{'loiter':>7} {'status':<15} {'s':>5}")

    def row(label: str, result, sc, elapsed: float) -> None:
        s = plan_summary(sc, result.trajectory)
        print(f"{label:>9} {result.throughput_bits / 1e9:10.6f} {result.energy_j / 1e3:8.3f} "
              f"{result.throughput_bits / result.energy_j / 1e3:7.1f}k "
              f"{s['cruise_speed_m_s']:7.2f} {s['loiter_time_s']:7.1f} {result.status:<15} "
              f"{elapsed:5.1f}")

    row("-", free, scenario, free_time)
    sweep = []
    for budget in budgets:
        sc = replace(scenario, constraints=(EnergyBudget(budget),))
        started = time.perf_counter()
        result = solve(sc, "nlp", options)
        row(f"{budget / 1e3:.3f}", result, sc, time.perf_counter() - started)
        sweep.append((budget, result))

    generous = [r for b, r in sweep if b >= free.energy_j]
    within = all(r.energy_j <= b for b, r in sweep)
    values = [r.throughput for _, r in sweep]
    monotone = all(b <= a * (1 + 1e-8) for a, b in itertools.pairwise(values))
    print("\ngenerous budget vs no budget: rel. diff "
          + ", ".join(f"{abs(r.throughput - free.throughput) / free.throughput:.1e}"
                      for r in generous))
    print(f"every answer within its budget: {within}; every success: "
          f"{all(r.success for _, r in sweep)}; throughput non-increasing as the budget "
          f"shrinks (1e-8 rel.): {monotone}")

    from uavap import plotting

    figure, ax = plotting.plt.subplots(figsize=(6.4, 4.0), layout="constrained")
    xs = [b / 1e3 for b, _ in sweep]
    ax.plot(xs, [r.throughput_bits / 1e9 for _, r in sweep], "o-", label="throughput")
    ax.axhline(free.throughput_bits / 1e9, color="0.5", ls="--", lw=0.8,
               label=f"no budget ({free.energy_j / 1e3:.1f} kJ spent)")
    ax.axvline(least / 1e3, color="C3", ls=":", lw=0.8, label="cheapest admissible flight")
    ax.set_xlabel("energy budget [kJ]")
    ax.set_ylabel("throughput [Gbit]")
    twin = ax.twinx()
    twin.plot(xs, [r.throughput_bits / r.energy_j / 1e3 for _, r in sweep], "s--", color="C1",
              label="bit per joule")
    twin.set_ylabel("kbit per joule", color="C1")
    ax.legend(fontsize="small", loc="lower right")
    ax.grid(alpha=0.3)
    ax.set_title("energy-1km (nlp): throughput against the energy budget", fontsize="medium")
    plotting.save_figure(figure, out / "energy_budget_sweep.png")
    plotting.close(figure)

    print("\nenergy_efficiency (bit/Hz per J; x 1e6 for bit/J):")
    sc = scenario.with_objective("energy_efficiency")
    seeds = {name: make_result(sc, plan, method="seed", status="heuristic").objective
             for name, plan in energy_seeds(sc)}
    seeds["straight"] = solve(sc, "straight").objective
    for name, value in seeds.items():
        print(f"  seed {name:<22} {value:.6f}")
    for method in ("nlp", "auto"):
        started = time.perf_counter()
        result = solve(sc, method, options)
        s = plan_summary(sc, result.trajectory)
        beats = all(result.objective > v for v in seeds.values())
        print(f"  {method:<27} {result.objective:.6f}  ({result.status}, "
              f"{time.perf_counter() - started:.1f} s; beats every seed: {beats}; bound "
              f"{result.upper_bound:.6f}, gap {100 * result.gap:.2f} %)")
        print(f"      cruise {s['cruise_speed_m_s']:.2f} m/s over {s['cruise_time_s']:.1f} s, "
              f"loiter {s['loiter_time_s']:.1f} s; v_mp = {v_mp:.2f}, v_mr = {v_mr:.2f} m/s; "
              f"energy {result.energy_j / 1e3:.3f} kJ (least {least / 1e3:.3f} kJ)")
    print("\nenergy_efficiency against the horizon (nlp): the cruise speed is pushed towards "
          "max(D / T, v_mp); v_mr is the answer only when the distance, not the time, binds")
    print(f"{'T s':>6} {'D/T':>6} {'bit/J':>8} {'cruise':>7} {'cruise s':>8} {'loiter s':>8} "
          f"{'E kJ':>7} {'E_min kJ':>8}")
    horizons = (60.0, 80.0, 120.0, 200.0) if not quick else (80.0, 200.0)
    for horizon in horizons:
        sc_t = scenario.with_horizon(horizon).with_objective("energy_efficiency")
        result = solve(sc_t, "nlp", options)
        s = plan_summary(sc_t, result.trajectory)
        print(f"{horizon:6.0f} {scenario.uav.travel_distance / horizon:6.2f} "
              f"{result.throughput_bits / result.energy_j / 1e3:7.1f}k "
              f"{s['cruise_speed_m_s']:7.2f} {s['cruise_time_s']:8.1f} {s['loiter_time_s']:8.1f} "
              f"{result.energy_j / 1e3:7.3f} {scenario_cheapest_flight(sc_t).energy / 1e3:8.3f}"
              f"{'' if result.success else '  ' + result.status}")
    print(f"wrote {out / 'energy_budget_sweep.png'}")


if __name__ == "__main__":
    main()
