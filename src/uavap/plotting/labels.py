"""Units and labels: axis labels and time captions in the scenario's units, legends, colour bars."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes

from uavap.model import units
from uavap.model.scenario import Scenario

#: Speeds at most this fraction of V count as hovering (as in :mod:`uavap.checks`).
HOVER_SPEED = 1e-3


def _lengths_normalised(scenario: Scenario) -> bool:
    return scenario.uav.altitude == 1.0


def _times_normalised(scenario: Scenario) -> bool:
    return scenario.uav.altitude == 1.0 and scenario.uav.max_speed == 1.0


def length_label(scenario: Scenario, name: str = "x") -> str:
    """Axis label of a length: ``"x [m]"`` (physical), ``"x / h"`` (normalised, h = 1)."""
    if units.is_si(scenario):
        return units.length_label(scenario, name)
    if _lengths_normalised(scenario):
        return f"{name} / h"
    return f"{name}  (scenario units, h = {scenario.uav.altitude:g})"


def time_label(scenario: Scenario, name: str = "t") -> str:
    """Axis label of a time: ``"t [s]"`` (physical), ``"t / (h/V)"`` (h = V = 1)."""
    if units.is_si(scenario):
        return units.time_label(scenario, name)
    if _times_normalised(scenario):
        return f"{name} / (h/V)"
    return f"{name}  (scenario units)"


def time_text(value: float, scenario: Scenario, spec: str = ".3g") -> str:
    """A time with its unit for captions: ``"2 h/V"`` (normalised) or ``"2 s"`` (physical)."""
    unit = " s" if units.is_si(scenario) else " h/V" if _times_normalised(scenario) else ""
    return f"{value:{spec}}{unit}"


def _nice_step(value: float) -> float:
    """The largest 1, 2 or 5 times a power of ten that is at most ``value``."""
    if not np.isfinite(value) or value <= 0:
        return 1.0
    exponent = np.floor(np.log10(value))
    for mantissa in (5.0, 2.0, 1.0):
        if mantissa * 10.0**exponent <= value * (1 + 1e-12):
            return float(mantissa * 10.0**exponent)
    return float(10.0**exponent)  # pragma: no cover - mantissa 1 always fits


def side_colorbar(ax: Axes, mappable: Any, label: str) -> Any:
    """A colour bar exactly as tall as ``ax``, on any aspect ratio.

    An inset axes at the right of ``ax`` (constrained layout makes room for it), where
    ``figure.colorbar(ax=ax)`` would take the height of the axes' layout cell instead.
    """
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    ratio = abs((y1 - y0) / (x1 - x0)) if ax.get_aspect() == 1.0 and x1 != x0 else 1.0
    scale = np.sqrt(max(1.0, ratio))  # a tall axes: wider in its width, thin for its height
    cax = ax.inset_axes((1.0 + 0.03 * scale, 0.0, 0.045 * scale, 1.0))
    return ax.figure.colorbar(mappable, cax=cax, label=label)


def _legend_width(labels: Sequence[str]) -> float:
    """Inches a one-column legend of these labels takes (small font: ~0.05 in a char)."""
    return 0.05 * max((len(s) for s in labels), default=10) + 0.7


def _place_legend(ax: Axes, handles: list[Any], labels: list[str], where: str, *,
                  side: bool = True) -> Any:
    """The legend in the axes (``"inside"``) or outside its (sub)figure.

    Outside: at the right (``side``) or below, in as many columns as fit the width.
    """
    if where == "none" or not handles:
        return None
    if where == "auto":
        others = [a for a in ax.figure.axes if a is not ax and a not in ax.child_axes]
        where = "inside" if others else "outside"
    if where == "inside":
        return ax.legend(handles, labels, loc="best", fontsize="small", framealpha=0.85)
    figure = ax.figure
    # matplotlib places "outside right" legends of subfigures badly: below the map there
    if side and figure is ax.get_figure(root=True):
        return figure.legend(handles, labels, loc="outside right upper", fontsize="small",
                             frameon=False)
    width = figure.bbox.width / figure.dpi  # inches, also for a subfigure
    columns = int(max(1, min(len(labels), width // _legend_width(labels))))
    return figure.legend(handles, labels, loc="outside lower center", fontsize="small",
                         ncols=columns, frameon=False)
