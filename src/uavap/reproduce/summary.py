"""The human-readable ``summary.md`` of a reproduction, from its ``summary.json`` content."""

from __future__ import annotations

import math
from typing import Any


def _fmt(value: Any, spec: str = ".4f") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return format(value, spec)


def summary_markdown(summary: dict[str, Any]) -> str:
    """The human-readable ``summary.md`` of a :func:`uavap.reproduce.reproduce` summary."""
    compare = summary["methods"]
    opt = summary["static_optimum"]
    rows = summary["horizons"]
    settings = summary["settings"]
    n_rule = ("solver default (V T / N <= h / 10)" if settings["steps_per_time"] is None
              else f"N = ceil({settings['steps_per_time']:g} T)")
    lines = [
        f"# uavap reproduce ({summary['mode']})",
        "",
        f"Scenario `{summary['scenario'].get('name', '')}`: start "
        f"{tuple(summary['scenario']['uav']['start'])}, end "
        f"{tuple(summary['scenario']['uav']['end'])}, {len(summary['scenario']['users'])} "
        f"users (our coordinates; the paper does not give them). x* = ({opt['point'][0]:.4f}, "
        f"{opt['point'][1]:.4f}), C* = {opt['value']:.6f} bit/s/Hz.",
        f"NLP/auto grid: {n_rule}; DP: lattice step {settings['dp_grid_step']:g}, stencil "
        f"`{settings['dp_stencil']}`; nlp starts from flyhover.",
        "",
        "## Throughput J (bit/Hz)",
        "",
        "| T | " + " | ".join(compare) + " | upper bound | gap (auto) |",
        "|---:|" + "---:|" * (len(compare) + 2),
    ]
    for row in rows:
        cells = [_fmt(row["methods"][m]["throughput"]) for m in compare]
        lines.append(f"| {row['horizon']:g} | " + " | ".join(cells)
                     + f" | {_fmt(row['upper_bound'])} | {_fmt(100 * row['gap'], '.2f')} % |")
    lines += [
        "",
        "## Large-T properties of the auto plans (Props. 1-3)",
        "",
        "| T | path to x* | hover point to x* | hover time | time away | travel time via x* "
        "| non-hover time at V | moving time away from x* at V | loss C*T - J "
        "| fly-hover loss |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row in rows:
        a = row["auto"]
        lines.append(
            f"| {row['horizon']:g} | {_fmt(a['distance_to_xstar'], '.2e')} | "
            f"{_fmt(a['hover_distance_to_xstar'], '.2e')} | {_fmt(a['hover_time'], '.3f')} | "
            f"{_fmt(a['time_away'], '.3f')} | {_fmt(a['travel_time'], '.3f')} | "
            f"{_fmt(100 * a['fraction_non_hover_at_max_speed'], '.2f')} % | "
            f"{_fmt(100 * a['fraction_away_at_max_speed'], '.2f')} % | "
            f"{_fmt(a['loss'], '.4f')} | {_fmt(a['flyhover_loss'], '.4f')} |")
    names = list(rows[0]["auto"]["checks"]) if rows else []
    lines += [
        "",
        "Props. 1-3 are `n/a` where x* cannot be reached within T ("
        + (", ".join(f"T = {r['horizon']:g}" for r in rows if not r["auto"]["asymptotic"])
           or "none here") + "). \"Path to "
        "x*\" is the least distance of the path to x* (Prop. 1); the hover point is the mean "
        "of the longest hover arc (speed <= 1e-3 V). \"Non-hover time at V\" counts the few "
        "grid steps in which the discrete optimum slows down geometrically into x* (within "
        "h/20 of it) as not at V; the next column leaves them out (Prop. 2). The time away "
        "from x* (farther than h/20) stays at the travel time via x* as T grows (Prop. 3).",
        "",
        "## Checks of the auto plans (`uavap.checks.check_result`)",
        "",
        "| check | " + " | ".join(f"T = {row['horizon']:g}" for row in rows) + " |",
        "|---|" + ":---:|" * len(rows),
    ]
    for name in names:
        lines.append(f"| {name} | " + " | ".join(row["auto"]["checks"][name] for row in rows)
                     + " |")
    lines.append("| **overall** | " + " | ".join(
        "**PASS**" if row["auto"]["passed"] else "**FAIL**" for row in rows) + " |")
    lines += [
        "",
        "## Overall check verdict per method",
        "",
        "| T | " + " | ".join(compare) + " |",
        "|---:|" + ":---:|" * len(compare),
    ]
    for row in rows:
        cells = []
        for m in compare:
            entry = row["methods"][m]
            cells.append("PASS" if entry["checks_passed"] else
                         "FAIL (" + ", ".join(entry["failed_checks"]) + ")")
        lines.append(f"| {row['horizon']:g} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "The straight line and fly-hover-fly are not extremals (they fail the Pontryagin "
        "checks by design); the DP plan lives on a lattice with moves at V and V/sqrt(2), so "
        "it fails the continuous conditions too.",
        "",
        "## Prop. 3: time away from x* over T",
        "",
        "| method | " + " | ".join(f"T = {t:g}" for t in summary["prop3"]["horizons"])
        + " | increase over the last doubling | allowed | bounded |",
        "|---|" + "---:|" * (len(summary["prop3"]["horizons"]) + 2) + ":---:|",
    ]
    for method in ("auto", "flyhover", "straight"):
        p = summary["prop3"][method]
        lines.append(
            f"| {method} | " + " | ".join(_fmt(v, ".3f") for v in p["time_away"])
            + f" | {_fmt(p['increase'], '.3f')} (T {p['reference_horizon']:g} -> "
            f"{p['last_horizon']:g}) | {_fmt(p['tolerance'], '.3f')} | "
            f"{'PASS' if p['bounded'] else 'FAIL'} |")
    lines += [
        "",
        "## Fig. 6: DP and its NLP polish",
        "",
        "| T | DP J | DP path to x* | NLP from DP J | its path to x* | auto J | "
        "NLP-from-DP checks |",
        "|---:|---:|---:|---:|---:|---:|:---:|",
    ]
    for item in summary["fig6"]:
        d, p = item["dp"], item["dp_nlp"]
        lines.append(
            f"| {item['horizon']:g} | {_fmt(d['throughput'])} | "
            f"{_fmt(d['distance_to_xstar'], '.2e')} | {_fmt(p['throughput'])} | "
            f"{_fmt(p['distance_to_xstar'], '.2e')} | {_fmt(item['auto_throughput'])} | "
            f"{'PASS' if p['checks_passed'] else 'FAIL'} |")
    if "stages" in summary:
        total = sum(s["seconds"] for s in summary["stages"])
        lines += ["", f"## Stages ({total:.1f} s in all)", "", "| stage | seconds | detail |",
                  "|---|---:|---|"]
        lines += [f"| {s['name']} | {s['seconds']:.2f} | {s['detail']} |"
                  for s in summary["stages"]]
    if "files" in summary:
        lines += ["", "## Files", ""]
        lines += [f"- `{name}`" for name in summary["files"] if not name.startswith("results/")]
        lines.append("- `results/*.json`: every result (`uavap plot`, `uavap animate`, "
                     "`uavap check` read them)")
    return "\n".join(lines) + "\n"
