"""Compact HTML summaries for Jupyter: ``Scenario._repr_html_`` and ``Result._repr_html_``.

A table of the key numbers in the scenario's units (bits where the channel has a bandwidth,
metres and seconds or h and h/V; :mod:`uavap.model.units`) and a small inline figure (the
rate map with the users and the plan, drawn by :mod:`uavap.plotting` as a PNG). The figure
is skipped, with a note, when it cannot be drawn; the table always is.
"""

from __future__ import annotations

import base64
import html
import io
from collections.abc import Sequence
from typing import Any

from uavap.model import units
from uavap.model.physical import watts_to_dbm
from uavap.model.scenario import Scenario
from uavap.result import HEURISTIC, Result, make_result
from uavap.solvers.baselines import straight_trajectory
from uavap.util import format_si

#: Size of the inline figure in inches and its resolution.
FIGURE_SIZE = (4.2, 3.6)
FIGURE_DPI = 80


def _table(title: str, rows: Sequence[tuple[str, str]]) -> str:
    body = "".join(
        f"<tr><th style='text-align:left;padding-right:1em'>{html.escape(k)}</th>"
        f"<td style='text-align:left'>{html.escape(v)}</td></tr>" for k, v in rows)
    return (f"<table style='border-collapse:collapse;font-size:90%'><caption "
            f"style='text-align:left;font-weight:bold'>{html.escape(title)}</caption>"
            f"{body}</table>")


def _png(draw: Any) -> str:
    """``<img>`` of the figure drawn by ``draw(ax)``, or a note when it cannot be drawn."""
    try:
        from uavap import plotting

        fig, ax = plotting.new_figure(figsize=FIGURE_SIZE)
        try:
            draw(ax)
            buffer = io.BytesIO()
            fig.savefig(buffer, format="png", dpi=FIGURE_DPI)
        finally:
            plotting.close(fig)
    except Exception as err:  # a summary must display even without a working matplotlib
        why = html.escape(f"{type(err).__name__}: {err}")
        return f"<p><i>(no figure: {why})</i></p>"
    data = base64.b64encode(buffer.getvalue()).decode("ascii")
    return f"<img src='data:image/png;base64,{data}' alt='plan on the rate map'/>"


def _layout(table: str, figure: str) -> str:
    return (f"<div style='display:flex;gap:1.5em;align-items:flex-start'><div>{table}</div>"
            f"<div>{figure}</div></div>")


def _channel_rows(scenario: Scenario) -> list[tuple[str, str]]:
    ch = scenario.channel
    if scenario.units == units.NORMALISED:
        gains = scenario.snr_gains
        return [("channel", f"sigma^2 = {ch.noise_power:g}, alpha = {ch.path_loss_exponent:g}"),
                ("SNR gains P/sigma^2", f"{gains.min():.4g} .. {gains.max():.4g}")]
    noise = (f"{ch.noise_dbm:g} dBm" if ch.noise_dbm is not None
             else f"{ch.noise_dbm_per_hz:g} dBm/Hz")
    rows = [("channel", f"noise {noise}, beta0 {ch.reference_gain_db:g} dB at 1 m, "
                        f"alpha = {ch.path_loss_exponent:g}")]
    if ch.bandwidth_hz is not None:
        rows.append(("bandwidth", format_si(ch.bandwidth_hz, "Hz")))
    powers = [u.power_dbm if u.power_dbm is not None else watts_to_dbm(u.power)
              for u in scenario.users]
    rows.append(("user power", f"{min(powers):.4g} .. {max(powers):.4g} dBm"))
    return rows


def scenario_rows(scenario: Scenario) -> list[tuple[str, str]]:
    """The key numbers of a scenario, with units."""
    uav = scenario.uav
    return [
        ("units", scenario.units),
        ("users", str(scenario.n_users)),
        ("horizon T", f"{units.format_time(scenario, scenario.horizon)} (shortest "
                      f"{units.format_time(scenario, scenario.min_horizon)})"),
        ("UAV", f"altitude {units.format_length(scenario, uav.altitude)}, speed <= "
                f"{units.format_speed(scenario, uav.max_speed)}"),
        ("start -> end", f"{units.format_point(scenario, uav.start)} -> "
                         f"{units.format_point(scenario, uav.end)}"),
        *_channel_rows(scenario),
        ("objective", scenario.objective.kind),
    ]


def scenario_html(scenario: Scenario, *, figure: bool = True) -> str:
    """HTML summary of a scenario: its numbers and the rate map with the straight line."""
    table = _table(f"Scenario {scenario.name or ''}".strip(), scenario_rows(scenario))
    if not figure:
        return table
    line = make_result(scenario, straight_trajectory(scenario, 1), method="straight",
                       status=HEURISTIC)

    def draw(ax: Any) -> None:
        from uavap import plotting

        plotting.plot_trajectory(line, ax=ax, resolution=120, colorbar=False,
                                 labels=["straight line"], title=scenario.name or "scenario")

    return _layout(table, _png(draw))


def result_rows(result: Result) -> list[tuple[str, str]]:
    """The key numbers of a result, with units."""
    sc = result.scenario
    rows = [("method", result.method),
            ("status", result.status + ("" if result.success else " (not a success)")),
            ("throughput", units.format_throughput(sc, result.throughput)
             + ("" if result.throughput_bits is None
                else f" ({result.throughput:.6g} {units.BIT_PER_HZ})")),
            ("average rate", units.format_rate(sc, result.average_rate, 4))]
    if sc.objective.kind != "weighted_sum":
        rows.append(("objective", f"{sc.objective.kind} = "
                                  f"{units.format_objective(sc, result.objective)}"))
    if result.upper_bound is not None:
        gap = "" if result.gap is None else f" (gap {100 * result.gap:.3f} %)"
        rows.append(("upper bound", units.format_objective(sc, result.upper_bound) + gap))
    bits = result.per_user_throughput_bits
    per_user = result.per_user_bits if bits is None else bits
    low, high = float(min(per_user)), float(max(per_user))
    if bits is None:
        rows.append(("per user", f"{low:.4g} .. {high:.4g} {units.BIT_PER_HZ}"))
    else:
        rows.append(("per user", f"{units.format_bits(low)} .. {units.format_bits(high)}"))
    traj = result.trajectory
    feasible = "feasible" if result.feasibility is None or result.feasibility.feasible \
        else "INFEASIBLE"
    rows.append(("plan", f"{traj.n_segments} segments, length "
                         f"{units.format_length(sc, traj.length, 5)}, {feasible}"))
    if result.energy_j is not None:
        rows.append(("energy", f"{result.energy_j:.6g} J (mean power "
                               f"{result.energy_j / traj.horizon:.4g} W)"))
    wall = result.stats.get("wall_time_s")
    if wall is not None:
        rows.append(("wall time", f"{wall:.3g} s"))
    return rows


def result_html(result: Result, *, figure: bool = True) -> str:
    """HTML summary of a result: its numbers and the plan on the rate map."""
    table = _table(f"Result of {result.method}", result_rows(result))
    if not figure:
        return table

    def draw(ax: Any) -> None:
        from uavap import plotting

        plotting.plot_trajectory(result, ax=ax, resolution=120, colorbar=False)

    return _layout(table, _png(draw))


__all__ = ["result_html", "result_rows", "scenario_html", "scenario_rows"]
