"""Quantities against a swept parameter: time away from x* over T (Prop. 3), sweep summaries."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes

from uavap.model.scenario import Scenario
from uavap.plotting.figures import plt  # pyplot: the backend is set there
from uavap.plotting.labels import _times_normalised, time_text


def plot_time_away(
    horizons: Sequence[float],
    series: dict[str, Sequence[float]],
    ax: Axes | None = None,
    *,
    travel_time: float | None = None,
    ylabel: str = "time away from x*",
    title: str | None = None,
    scenario: Scenario | None = None,
    ylim: tuple[float, float] | None = None,
) -> list[Any]:
    """Time spent away from x* (or any per-horizon quantity) against the horizon T (Prop. 3).

    Parameters
    ----------
    horizons : sequence of float
        The horizons, shared by every series.
    series : dict of str to sequence of float
        Label -> one value per horizon (None or NaN: not drawn).
    ax : Axes, optional
        Where to draw; a new figure by default.
    travel_time : float, optional
        Draw the least possible time away of a plan through x*, ``(|x* - start| +
        |end - x*|) / V``, as a dotted line.
    ylabel : str
        Label of the y axis (the time unit is appended).
    title : str, optional
        Axes title; default "Prop. 3: time away from x* stays bounded".
    scenario : Scenario, optional
        Whose units label the axes (``"T / (h/V)"``).
    ylim : (float, float), optional
        The y range; a series with no value inside it is left out, and the legend says so
        (instead of listing a curve that is off the scale).

    Returns
    -------
    list
        One line per drawn series, then the travel-time line when drawn.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 3.8), layout="constrained")
    t = np.asarray(horizons, dtype=float)
    lines = []
    markers = "osD^v<>"
    off_scale = []
    unit = " / (h/V)" if scenario is not None and _times_normalised(scenario) else ""
    for index, (label, values) in enumerate(series.items()):
        y = np.array([np.nan if v is None else float(v) for v in values], dtype=float)
        if y.shape != t.shape:
            raise ValueError(f"series {label!r} needs one value per horizon")
        if ylim is not None and not np.any((y >= ylim[0]) & (y <= ylim[1])):
            off_scale.append(label)
            continue
        (line,) = ax.plot(t, y, marker=markers[index % len(markers)], label=label,
                          color=f"C{index % 10}")  # the same colour with or without ylim
        lines.append(line)
    if travel_time is not None:
        shown = (f"{travel_time:.4g}" if scenario is None
                 else time_text(travel_time, scenario, ".4g"))
        lines.append(ax.axhline(travel_time, color="k", ls=":", lw=1,
                                label=f"travel time via x* ({shown})"))
    if off_scale:
        ax.plot([], [], ls="", label=f"off the scale: {', '.join(off_scale)}")
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.set_xlabel(f"horizon T{unit}" if unit else "horizon T")
    ax.set_ylabel(f"{ylabel}{unit}")
    ax.set_title(title if title is not None else "Prop. 3: time away from x* stays bounded",
                 fontsize="medium")
    ax.legend(loc="best", fontsize="small")
    return lines


#: Axis labels of the swept parameters (in the units of the sweep's scenarios).
_SWEEP_AXES = {
    "horizon": "horizon T", "max_speed": "speed limit V", "altitude": "altitude h",
    "path_loss_exponent": "path-loss exponent alpha", "noise_power": "noise power sigma^2",
    "power": "transmit power P", "n_users": "number of users K",
}
_BIT_PREFIXES = ((1e12, "T"), (1e9, "G"), (1e6, "M"), (1e3, "k"))


def plot_sweep(
    summary: Mapping[str, Mapping[str, Any]],
    x: str,
    *,
    y: str = "throughput",
    ax: Axes | None = None,
    level: float = 0.95,
) -> dict[str, Any]:
    """A sweep summary: ``y`` against the swept ``x``, one line per method.

    Each point is the mean over the rows sharing the method and the value of ``x`` (the
    user drops and any other axis); the band is the Student-t interval of that mean. The
    statistics are computed by the caller (:func:`uavap.sweeps.summarise`).

    Parameters
    ----------
    summary : mapping
        ``method -> {"x", "mean", "low", "high", "n"}`` (arrays sorted by x), as returned by
        ``uavap.sweeps.summarise(records, x, y, level)``.
    x : str
        The swept parameter (``"horizon"``, ``"n_users"``, ...), for the axis label.
    y : str
        ``"throughput"`` or ``"gap"`` (drawn in per cent): what ``summary`` summarises.
    ax : Axes, optional
        Where to draw; a new figure by default.
    level : float
        Confidence level the summary was computed at, in (0, 1), for the title.

    Returns
    -------
    dict
        ``{"ax": Axes, "lines": {method: Line2D}, "bands": {method: PolyCollection}}``.
    """
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    if not summary:
        raise ValueError(f"plot_sweep: no rows with a value of {y!r}")
    if ax is None:
        _, ax = plt.subplots(figsize=(5.5, 4.0), layout="constrained")
    scale = 100.0 if y == "gap" else 1.0
    ylabel = ("gap to the upper bound [%]" if y == "gap" else
              "throughput [bit/Hz]" if y == "throughput" else y)
    if y == "throughput_bits":  # physical units: a readable prefix for the largest mean
        largest = max(float(np.max(np.abs(s["mean"]))) for s in summary.values())
        factor, prefix = next(((f, p) for f, p in _BIT_PREFIXES if largest >= f), (1.0, ""))
        scale, ylabel = 1.0 / factor, f"throughput [{prefix}bit]"
    lines: dict[str, Any] = {}
    bands: dict[str, Any] = {}
    for method in sorted(summary):
        s = summary[method]
        (line,) = ax.plot(s["x"], scale * s["mean"], marker="o", ms=3, label=method)
        lines[method] = line
        bands[method] = ax.fill_between(s["x"], scale * s["low"], scale * s["high"],
                                        color=line.get_color(), alpha=0.2, lw=0)
    n_max = max(int(s["n"].max()) for s in summary.values())
    ax.set_xlabel(_SWEEP_AXES.get(x, x.replace("_", " ")))
    ax.set_ylabel(ylabel)
    ax.set_title(f"{y.removesuffix('_bits')} vs {x}: mean and {100 * level:g} % interval "
                 f"(up to {n_max} rows/point)", fontsize="medium")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    return {"ax": ax, "lines": lines, "bands": bands}
