"""Every figure, checked from its artists: colour bars as tall as their axes, no two text
labels overlapping, no label over a path, nothing outside the figure (issue 19).

Each figure function is drawn for a square scenario (the paper's), a very wide and a very
tall one; every figure ``uavap reproduce`` saves is checked too, on the wide scenario.
"""

from __future__ import annotations

import itertools

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.legend import Legend
from matplotlib.text import Text

from uavap import Channel, Scenario, Uav, User, plotting, solve
from uavap.io import default_scenario
from uavap.sweeps import summarise

#: Pixels two boxes may share (antialiasing, rounding) before they count as overlapping.
SLACK = 1.0


def wide() -> Scenario:
    """Extent about 13 x 2.3 (ratio ~ 5.6): users along a corridor, unequal weights."""
    users = (User((2.0, 0.4), weight=1.0), User((5.5, -0.2), weight=3.0),
             User((9.0, 0.3), weight=0.5))
    return Scenario(users, Channel(), Uav((0.0, 0.0), (11.0, 0.0)), horizon=20.0, name="wide")


def tall() -> Scenario:
    """The wide scenario turned on its side (ratio ~ 1/5.6)."""
    base = wide()
    users = tuple(User((u.position[1], u.position[0]), weight=u.weight) for u in base.users)
    return Scenario(users, Channel(), Uav((0.0, 0.0), (0.0, 11.0)), horizon=20.0, name="tall")


SCENARIOS = {"square": default_scenario, "wide": wide, "tall": tall}


@pytest.fixture(scope="module", params=sorted(SCENARIOS))
def plans(request):
    scenario = SCENARIOS[request.param]()
    return [solve(scenario, "flyhover", {"n_intervals": 60}),
            solve(scenario, "nlp", {"n_intervals": 60})]


# --------------------------------------------------------------------------- the checks


def _all_axes(figure) -> list[Axes]:
    return [a for a in figure.findobj(Axes) if a.get_visible()]


def _texts(figure) -> list[Text]:
    """Every visible, non-empty text the figure draws (tick labels: only those in view)."""
    plotting.settle_layout(figure)  # as save_figure does, then the draw that saves
    figure.canvas.draw()
    axes = _all_axes(figure)
    ticks = set()
    for ax in axes:
        for axis in (ax.xaxis, ax.yaxis):
            for tick in [*axis.get_major_ticks(), *axis.get_minor_ticks()]:
                ticks.update({id(tick.label1), id(tick.label2)})
    shown = [t for t in figure.findobj(Text) if id(t) not in ticks]
    for ax in axes:
        for axis in (ax.xaxis, ax.yaxis):
            shown += _drawn_tick_labels(axis)
    return [t for t in shown if t.get_visible() and t.get_text().strip()
            and t.get_window_extent().width > 0]


def _drawn_tick_labels(axis) -> list[Text]:
    """The tick labels an axis draws (matplotlib's own selection: those in view)."""
    if not axis.get_visible():
        return []
    ticks = axis._update_ticks()  # what Axis.draw draws
    return [label for tick in ticks for label, on in ((tick.label1, tick.label1.get_visible()),
                                                      (tick.label2, tick.label2.get_visible()))
            if on]


def _boxes_overlap(a, b) -> bool:
    return (min(a.x1, b.x1) - max(a.x0, b.x0) > SLACK
            and min(a.y1, b.y1) - max(a.y0, b.y0) > SLACK)


def check_figure(figure, *, paths: bool = True) -> None:
    """The properties every figure of uavap must have (see the module docstring)."""
    texts = _texts(figure)
    boxes = [(t, t.get_window_extent()) for t in texts]
    for (a, box_a), (b, box_b) in itertools.combinations(boxes, 2):
        assert not _boxes_overlap(box_a, box_b), (
            f"labels overlap: {a.get_text()!r} {box_a.bounds} and {b.get_text()!r} "
            f"{box_b.bounds}")
    frame = figure.bbox
    for text, box in boxes:
        assert (box.x0 >= frame.x0 - SLACK and box.x1 <= frame.x1 + SLACK
                and box.y0 >= frame.y0 - SLACK and box.y1 <= frame.y1 + SLACK), (
            f"{text.get_text()!r} {box.bounds} is cut off by the figure {frame.bounds}")
    for ax in _all_axes(figure):
        for image in ax.images:
            bar = getattr(image, "colorbar", None)
            if bar is not None:
                inner, outer = ax.get_window_extent(), bar.ax.get_window_extent()
                assert abs(inner.height - outer.height) <= 0.5, (
                    f"colour bar {outer.height:.1f} px tall, its axes {inner.height:.1f} px")
                assert abs(inner.y0 - outer.y0) <= 0.5
    if not paths:
        return
    # No label or legend over a path: no path vertex inside a text's or a legend's box.
    covers = [box for text, box in boxes if not _is_tick_label(text)]
    covers += [legend.get_window_extent() for legend in figure.findobj(Legend)]
    for ax in _all_axes(figure):
        inside = ax.get_window_extent()
        for line in ax.get_lines():
            xy = line.get_transform().transform(np.asarray(line.get_xydata(), dtype=float))
            xy = xy[(xy[:, 0] >= inside.x0) & (xy[:, 0] <= inside.x1)
                    & (xy[:, 1] >= inside.y0) & (xy[:, 1] <= inside.y1)]
            for box in covers:
                hit = ((xy[:, 0] > box.x0 + SLACK) & (xy[:, 0] < box.x1 - SLACK)
                       & (xy[:, 1] > box.y0 + SLACK) & (xy[:, 1] < box.y1 - SLACK))
                assert not hit.any(), f"a label at {box.bounds} covers the path"


def _is_tick_label(text: Text) -> bool:
    ax = text.axes
    return ax is not None and any(text is label for axis in (ax.xaxis, ax.yaxis)
                                  for label in _drawn_tick_labels(axis))


# --------------------------------------------------------------------------- the figures


def test_trajectory_figure(plans):
    handles = plotting.plot_trajectory(plans, resolution=60)
    figure = handles.ax.figure
    check_figure(figure)
    assert handles.colorbar is not None
    # one legend entry names each plan's objective with its unit
    texts = [t.get_text() for t in handles.legend.get_texts()]
    for result in plans:
        assert f"{result.method}: J = {result.throughput:.2f} bit/Hz" in texts
    assert handles.ax.get_xlabel() == "x / h" and handles.ax.get_ylabel() == "y / h"
    assert " h/V" in handles.ax.get_title()  # the horizon and the time marks with units
    plotting.close(figure)


def test_trajectory_single_plan_and_animation_background(plans, tmp_path):
    handles = plotting.plot_trajectory(plans[1], resolution=60)
    check_figure(handles.ax.figure)
    plotting.close(handles.ax.figure)
    movie = plotting.animate(plans[1], tmp_path / "a.gif", frames=3, resolution=30)
    check_figure(movie.figure)
    assert "t = " in movie.clock.get_text() and "h/V" in movie.clock.get_text()
    plotting.close(movie.figure)


def test_speed_rates_stencil_time_away_figures(plans):
    lines = plotting.plot_speed(plans)
    check_figure(lines[0].axes.figure, paths=False)
    assert lines[0].axes.get_ylabel() == "speed / V"
    plotting.close(lines[0].axes.figure)
    rates = plotting.plot_user_rates(plans[1])
    check_figure(rates.axes[0].figure, paths=False)
    plotting.close(rates.axes[0].figure)
    handles = plotting.plot_stencil("disk:2", grid_step=0.2, scenario=plans[0].scenario)
    check_figure(handles[0].axes.figure, paths=False)
    plotting.close(handles[0].axes.figure)
    lines = plotting.plot_time_away([14, 20, 40], {"straight": [14, 20, 40], "auto": [13, 13, 13]},
                                    travel_time=12.9, scenario=plans[0].scenario,
                                    ylim=(12.0, 13.5))
    ax = lines[0].axes
    check_figure(ax.figure, paths=False)
    # the zoom does not list a curve that is off its scale as if it were drawn
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "straight" not in labels and "off the scale: straight" in labels
    plotting.close(ax.figure)


def test_sweep_figure():
    records = [{"method": m, "horizon": t, "throughput": t * (1 + 0.1 * i), "gap": 0.01 * i}
               for i, m in enumerate(("nlp", "flyhover")) for t in (12, 16, 20) for _ in range(3)]
    figure, axes = plotting.new_figure(1, 2, figsize=(10.0, 4.0))
    plotting.plot_sweep(summarise(records, "horizon"), "horizon", ax=axes[0])
    plotting.plot_sweep(summarise(records, "horizon", "gap"), "horizon", y="gap", ax=axes[1])
    check_figure(figure, paths=False)
    plotting.close(figure)


def test_user_marker_sizes_are_explained_when_weights_differ(plans):
    handles = plotting.plot_trajectory(plans[0], resolution=30)
    texts = [t.get_text() for t in handles.legend.get_texts()]
    weights = plans[0].scenario.weights
    if np.all(weights == weights[0]):
        assert any(t.startswith("users (equal weights") for t in texts)
        assert np.ptp(handles.users.get_sizes()) == 0
    else:
        assert sum(t.startswith("user, w = ") for t in texts) == np.unique(weights).size
        sizes = handles.users.get_sizes()
        assert sizes[np.argmax(weights)] > sizes[np.argmin(weights)]
    plotting.close(handles.ax.figure)


def test_a_user_at_xstar_stays_visible():
    # one user: x* is the user's position
    scenario = Scenario((User((3.0, 2.0)),), Channel(), Uav((0.0, 0.0), (6.0, 0.0)), 12.0)
    handles = plotting.plot_trajectory(solve(scenario, "flyhover"), resolution=30)
    user, star = handles.users, handles.static_optimum
    np.testing.assert_allclose(star.get_offsets()[0], user.get_offsets()[0], atol=1e-6)
    # the star is drawn on top and is smaller than the user's disc, which rings it
    assert star.get_zorder() > user.get_zorder()
    assert np.sqrt(star.get_sizes()[0]) < np.sqrt(user.get_sizes()[0])
    plotting.close(handles.ax.figure)


def test_shared_paths_are_drawn_once_and_each_horizon_is_listed():
    scenario = default_scenario()
    results = [solve(scenario.with_horizon(t), "flyhover", {"n_intervals": 10 * int(t)})
               for t in (16.0, 24.0, 40.0)]
    handles = plotting.plot_trajectory(results, labels=["T = 16", "T = 24", "T = 40"],
                                       time_tick_every=2.0, time_ticks="flight",
                                       resolution=40)
    assert handles.groups == [[0, 1, 2]] and len(handles.paths) == 1
    texts = [t.get_text() for t in handles.legend.get_texts()]
    for horizon, text in zip((16, 24, 40), ("T = 16", "T = 24", "T = 40"), strict=True):
        entry = next(t for t in texts if t.startswith(text + ","))
        assert entry.endswith(" h/V at x*")
        spent = float(entry.split(", ")[1].split()[0])
        assert spent == pytest.approx(horizon - 12.87, abs=0.1)  # flyhover: T - travel
    # flight-time marks of a shared path are drawn once
    assert len(handles.time_ticks) == 1
    check_figure(handles.ax.figure)
    plotting.close(handles.ax.figure)


def test_every_figure_of_reproduce_on_a_wide_scenario(tmp_path, monkeypatch):
    from uavap import reproduce as reproduce_module

    checked = []
    save = plotting.save_figure

    def checking_save(figure, path, **kwargs):
        check_figure(figure, paths="fig3" in str(path) or "fig6" in str(path))
        checked.append(path.name)
        save(figure, path, **kwargs)

    monkeypatch.setattr(plotting, "save_figure", checking_save)
    scenario = Scenario(wide().users, Channel(), Uav((0.0, 0.0), (10.0, 0.0)), 12.0, "wide")
    reproduce_module.reproduce(tmp_path, quick=True, scenario=scenario, log=None)
    assert sorted(checked) == sorted(["fig3_trajectories.png", "fig4_speed.png",
                                      "fig5_stencil.png", "fig6_dp.png", "large_T.png",
                                      "rates_T24.png"])
    plt.close("all")
