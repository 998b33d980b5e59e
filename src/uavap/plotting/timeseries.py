"""Quantities along one plan against time: speed (Fig. 4), per-user rates and cumulative bits."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from matplotlib.axes import Axes

from uavap.model import units
from uavap.model.channel import rates
from uavap.plotting.figures import _as_results, plt  # pyplot: the backend is set there
from uavap.plotting.labels import HOVER_SPEED, _legend_width, time_label, time_text
from uavap.result import Result


def _short_throughput(result: Result) -> str:
    """``"9.997 Gbit"`` with a bandwidth, else the bit/Hz to 3 decimals (as in legends)."""
    bits = result.throughput_bits
    return f"{result.throughput:.3f}" if bits is None else units.format_bits(bits)


def plot_speed(
    results: Result | Sequence[Result],
    ax: Axes | None = None,
    *,
    labels: Sequence[str] | None = None,
    normalised_time: bool = False,
    legend: bool = True,
    colors: Sequence[str] | None = None,
) -> list[Any]:
    """Speed / V against time (or t/T) for each result, with the speed limit V.

    Curves that stay at V longest are drawn last, thinner and dashed, so that a plan that
    never slows down (it lies on the others' full-speed parts) stays visible. ``colors``
    gives one colour per result (default: the colour cycle, in the order of ``results``);
    ``legend=False`` leaves the legend out.

    Returns
    -------
    list
        The line artists (in the order of ``results``), the limit line last.
    """
    items = _as_results(results)
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 3.6), layout="constrained")
    at_speed = []
    for result in items:
        traj = result.trajectory
        fast = traj.speeds >= (1 - HOVER_SPEED) * result.scenario.uav.max_speed
        at_speed.append(float(traj.durations[fast].sum() / traj.horizon))
    order = np.argsort(at_speed, kind="stable")  # most time at V: drawn last, on top
    styles = ["-", "--", "-.", (0, (4, 1.5, 1, 1.5, 1, 1.5)), ":"]
    colors = list(colors) if colors else plt.rcParams["axes.prop_cycle"].by_key()["color"]
    lines: list[Any] = [None] * len(items)
    for rank, index in enumerate(order):
        result = items[index]
        traj = result.trajectory
        scale = traj.horizon if normalised_time else 1.0
        speed = traj.speeds / result.scenario.uav.max_speed
        label = (labels[index] if labels else
                 f"{result.method}, T = {time_text(traj.horizon, result.scenario)}")
        (line,) = ax.step(traj.times / scale, np.append(speed, speed[-1]), where="post",
                          label=label, color=colors[index % len(colors)],
                          ls=styles[rank % len(styles)] if rank else "-",
                          lw=2.6 - 1.4 * rank / max(len(items) - 1, 1), zorder=2 + rank)
        lines[index] = line
    limit = ax.axhline(1.0, color="0.45", ls="-", lw=0.8, zorder=1, label="V (speed limit)")
    scenario = items[0].scenario
    ax.set_xlabel("t / T" if normalised_time else time_label(scenario))
    ax.set_ylabel("speed / V")
    ax.set_ylim(-0.05, 1.15)
    if legend:  # in the order of ``results``, whatever the drawing order
        ax.legend([*lines, limit], [line.get_label() for line in [*lines, limit]],
                  loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize="small",
                  frameon=False)
    return [*lines, limit]


@dataclass
class UserRatesPlot:
    """Artists drawn by :func:`plot_user_rates`.

    Attributes
    ----------
    axes : list of Axes
        The axes drawn into: ``[rates]``, ``[bits]`` or ``[rates, bits]``.
    rate_lines : list
        One line per user (rate against time), then the weighted sum C(t) when drawn.
    bits_lines : list
        One line per user (cumulative bits against time).
    demand_lines : list
        One dotted horizontal line per user with a demand ``D_k``, in the user's colour.
    """

    axes: list[Axes]
    rate_lines: list[Any] = field(default_factory=list)
    bits_lines: list[Any] = field(default_factory=list)
    demand_lines: list[Any] = field(default_factory=list)


_RATE_KINDS = ("both", "rate", "bits")


def _dense_times(result: Result, samples: int) -> np.ndarray:
    """A uniform time grid plus the plan's own waypoint times (so corners are kept)."""
    traj = result.trajectory
    return np.union1d(np.linspace(0.0, traj.horizon, max(int(samples), 2)), traj.times)


def plot_user_rates(
    result: Result,
    ax: Axes | None = None,
    *,
    kind: str = "both",
    samples: int = 600,
    sum_rate_line: bool = True,
    title: str | None = None,
) -> UserRatesPlot:
    """Per-user rate ``R_k(t)`` and cumulative bits ``int_0^t R_k`` along a plan.

    Parameters
    ----------
    result : Result
        The plan to draw.
    ax : Axes, optional
        Where to draw; only with ``kind="rate"`` or ``kind="bits"`` (one axes). By default a
        new figure: two stacked axes for ``kind="both"``, one otherwise.
    kind : {"both", "rate", "bits"}
        What to draw.
    samples : int
        Uniform time samples (the waypoint times are added).
    sum_rate_line : bool
        Also draw the weighted sum-rate C(t) on the rate axes (black, dashed). The
        per-user rates and bits are unweighted; C(t) is weighted (the labels say so).
    title : str, optional
        Title of the top axes; default names the method, horizon and objective.

    Returns
    -------
    UserRatesPlot
        The axes and the line artists.

    Notes
    -----
    The cumulative bits use the trapezoidal rule on the dense time grid (a drawing, not the
    evaluator); their end values agree with ``result.per_user_bits`` to plotting accuracy.
    Users with a demand (``users[k].demand``) get a dotted line at ``D_k`` on the bits axes.
    """
    if kind not in _RATE_KINDS:
        raise ValueError(f"kind must be one of {_RATE_KINDS}, got {kind!r}")
    if ax is not None and kind == "both":
        raise ValueError("kind='both' draws two axes; pass ax only with kind='rate' or 'bits'")
    scenario = result.scenario
    if ax is not None:
        axes = [ax]
    elif kind == "both":
        _, (top, bottom) = plt.subplots(2, 1, figsize=(6.4, 6.2), sharex=True,
                                        layout="constrained")
        axes = [top, bottom]
    else:
        _, single = plt.subplots(figsize=(6.4, 4.0), layout="constrained")
        axes = [single]
    t = _dense_times(result, samples)
    r = rates(scenario, result.trajectory.sample(t))  # (M, K)
    out = UserRatesPlot(axes=axes)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    names = [
        f"user {k + 1} at ({p[0]:g}, {p[1]:g}), w = {w:g}"
        for k, (p, w) in enumerate(zip(scenario.user_positions, scenario.weights, strict=True))
    ]
    rate_ax = axes[0] if kind in ("both", "rate") else None
    bits_ax = axes[-1] if kind in ("both", "bits") else None
    handles: list[Any] = []
    # Physical units with a bandwidth: rates in bit/s and amounts in bits (readable prefixes).
    rate_factor, rate_unit = units.rate_scale(scenario)
    bits_factor, bits_unit = units.bits_scale(
        scenario, float(np.max(result.per_user_bits, initial=0.0)))
    if rate_ax is not None:
        for k in range(scenario.n_users):
            (line,) = rate_ax.plot(t, rate_factor * r[:, k], color=colors[k % len(colors)],
                                   lw=1.4, label=names[k])
            out.rate_lines.append(line)
        if sum_rate_line:
            (line,) = rate_ax.plot(t, rate_factor * (r @ scenario.weights), "k--", lw=1.2,
                                   label=r"$C(t) = \sum_k w_k R_k$ (weighted)")
            out.rate_lines.append(line)
        rate_ax.set_ylabel(f"rate $R_k$ [{rate_unit}]\n(unweighted)")
        rate_ax.set_ylim(0.0, None)
        handles = list(out.rate_lines)
    if bits_ax is not None:
        increments = 0.5 * (r[1:] + r[:-1]) * np.diff(t)[:, None]
        bits = np.vstack([np.zeros(scenario.n_users), np.cumsum(increments, axis=0)])
        for k in range(scenario.n_users):
            (line,) = bits_ax.plot(t, bits_factor * bits[:, k], color=colors[k % len(colors)],
                                   lw=1.4, label=names[k])
            out.bits_lines.append(line)
        for k, demand in enumerate(scenario.demands):
            if np.isfinite(demand):
                out.demand_lines.append(bits_ax.axhline(
                    bits_factor * demand, color=colors[k % len(colors)], ls=":", lw=1.1,
                    label=f"demand $D_{{{k + 1}}}$ = {bits_factor * demand:g} {bits_unit}"))
        bits_ax.set_ylabel(f"bits $b_k(t)$ [{bits_unit}]\n(unweighted)")
        if rate_ax is None:
            handles = list(out.bits_lines)
        handles += out.demand_lines
    axes[-1].set_xlabel(time_label(scenario))
    axes[0].set_title(
        title if title is not None
        else f"{result.method}, T = {time_text(scenario.horizon, scenario)}: "
             f"{result.objective_text(4)}", fontsize="medium")
    labels = [h.get_label() for h in handles]
    if ax is None:
        figure = axes[0].figure
        width = figure.bbox.width / figure.dpi
        columns = int(max(1, min(3, width // _legend_width(labels))))
        figure.legend(handles, labels, loc="outside lower center", fontsize="small",
                      ncols=columns, frameon=False)
    else:
        ax.legend(handles, labels, loc="best", fontsize="x-small", framealpha=0.8)
    return out
