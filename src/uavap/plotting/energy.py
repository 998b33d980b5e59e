"""Energy figures: a propulsion model's P(v), and power and cumulative energy along plans."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes

from uavap.model import units
from uavap.model.energy import cumulative_energy, power_model_summary, segment_powers
from uavap.model.energy_problems import energy_budgets
from uavap.plotting.figures import _as_results, plt  # pyplot: the backend is set there
from uavap.result import Result


def plot_power_model(propulsion: Any, max_speed: float | None = None,
                     ax: Axes | None = None) -> Axes:
    """P(v) of a propulsion model with the speeds of minimum power and maximum range.

    The energy per metre P(v) / v on a second axis; the maximum-range speed is where the
    line from the origin touches P(v). ``max_speed`` (V) is marked and bounds the drawn
    range at ``max(1.2 V, 1.3 v_mr)``.
    """
    summary = power_model_summary(propulsion, max_speed)
    v_mp, v_mr = summary["min_power_speed_m_s"], summary["max_range_speed_m_s"]
    top = max(1.3 * v_mr, 1.2 * max_speed if max_speed else 0.0)
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 4.0), layout="constrained")
    v = np.linspace(0.0, top, 600)
    p = propulsion.power(v)
    ax.plot(v, p, color="C0", lw=2, label="P(v)")
    ax.plot([0.0, top], [0.0, top * summary["max_range_energy_j_per_m"]], color="C0", lw=0.8,
            ls=":", label="tangent from the origin")
    ax.plot([v_mp], [summary["min_power_w"]], "o", color="C2",
            label=f"min power: {v_mp:.3g} m/s, {summary['min_power_w']:.4g} W")
    ax.plot([v_mr], [propulsion.power(v_mr)], "s", color="C3",
            label=f"max range: {v_mr:.3g} m/s, {summary['max_range_energy_j_per_m']:.3g} J/m")
    if max_speed:
        ax.axvline(max_speed, color="0.45", lw=0.8, ls="--",
                   label=f"V = {max_speed:.3g} m/s, P(V) = {summary['power_at_max_speed_w']:.4g} W")
    ax.set_xlabel("speed v [m/s]")
    ax.set_ylabel("propulsion power P(v) [W]")
    ax.set_ylim(0.0, 1.1 * float(np.max(p)))
    ax.set_xlim(0.0, top)
    ax.grid(alpha=0.3)
    twin = ax.twinx()
    vv = v[v > 0.05 * top]
    twin.plot(vv, propulsion.energy_per_metre(vv), color="C1", lw=1.2, ls="--",
              label="P(v) / v")
    twin.set_ylabel("energy per metre P(v) / v [J/m]", color="C1")
    twin.set_ylim(0.0, 4.0 * summary["max_range_energy_j_per_m"])
    handles, labels = ax.get_legend_handles_labels()
    h2, l2 = twin.get_legend_handles_labels()
    ax.legend(handles + h2, labels + l2, fontsize="small", loc="upper center")
    ax.set_title(f"propulsion power ({propulsion.model.replace('_', ' ')})", fontsize="medium")
    return ax


def plot_power(results: Result | Sequence[Result], axes: Sequence[Axes] | None = None, *,
               labels: Sequence[str] | None = None) -> list[Axes]:
    """Propulsion power and cumulative energy against time (exact: constant per segment).

    Two stacked panels: the power P(v_i) of every segment (a step curve, W) and the energy
    spent so far (piecewise linear, kJ), with each result's energy budget, if any, dashed.

    Returns
    -------
    list of Axes
        ``[power axes, energy axes]``.
    """
    items = _as_results(results)
    if any(r.scenario.propulsion is None for r in items):
        raise ValueError("plot_power needs results whose scenario has a propulsion model")
    if axes is None:
        _, pair = plt.subplots(2, 1, figsize=(6.4, 5.2), sharex=True, layout="constrained")
        axes = list(pair)
    top, bottom = axes[0], axes[1]
    for index, result in enumerate(items):
        traj = result.trajectory
        sc = result.scenario
        power = segment_powers(sc.propulsion, traj)
        label = labels[index] if labels else (
            f"{result.method}: {result.energy_j / 1e3:.4g} kJ")
        color = f"C{index % 10}"
        top.step(traj.times, np.append(power, power[-1]), where="post", color=color,
                 label=label)
        bottom.plot(traj.times, cumulative_energy(sc.propulsion, traj) / 1e3, color=color,
                    label=label)
        for budget in energy_budgets(sc):
            bottom.axhline(budget.joules / 1e3, color=color, ls="--", lw=0.8)
    sc = items[0].scenario
    hover = float(sc.propulsion.power(0.0))
    top.axhline(hover, color="0.45", lw=0.8, ls=":", label=f"hover {hover:.4g} W")
    top.set_ylabel("power [W]")
    bottom.set_ylabel("energy spent [kJ]")
    bottom.set_xlabel(units.time_label(sc))
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    top.legend(fontsize="small")
    top.set_title("propulsion power and cumulative energy (budgets dashed)",
                  fontsize="medium")
    return [top, bottom]
