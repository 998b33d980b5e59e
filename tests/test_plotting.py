"""Figures: each returns its handles and draws into a given axes."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest

from uavap import plotting, solve


def test_plot_trajectory_overlays_results(default_scenario, tmp_path):
    results = [solve(default_scenario, m, {"n_intervals": 48}) for m in ("straight", "flyhover")]
    fig, ax = plt.subplots()
    handles = plotting.plot_trajectory(results, ax=ax)
    assert handles.ax is ax and len(handles.paths) == 2
    # the legend (below or beside the map when the axes is alone) names each objective
    assert [t.get_text() for t in handles.legend.get_texts()][-2:] == [
        f"{r.method}: J = {r.throughput:.2f} bit/Hz" for r in results
    ]
    out = tmp_path / "t.png"
    plotting.save_figure(fig, out)
    assert out.read_bytes()[:4] == b"\x89PNG" and out.stat().st_size > 10_000
    plotting.close(fig)


def test_plot_speed_and_stencil(default_scenario):
    result = solve(default_scenario, "flyhover", {"n_intervals": 48})
    fig, (a, b, c) = plt.subplots(1, 3)
    lines = plotting.plot_speed(result, ax=a, normalised_time=True)
    assert len(lines) == 2 and lines[-1].get_ydata()[0] == default_scenario.uav.max_speed
    paper = plotting.plot_stencil("paper", ax=b)
    assert len(paper) == 8 + 2  # 8 arrows, lattice, hover marker
    disk = plotting.plot_stencil(("disk", 2), ax=c)
    assert len(disk) == 12 + 2  # |d| <= 2: 13 moves incl. hover
    plotting.close(fig)


# --------------------------------------------------------------------------- issue 6


@pytest.fixture(scope="module")
def flyhover(default_scenario):
    return solve(default_scenario, "flyhover", {"n_intervals": 48})


def test_plot_user_rates_two_axes_and_bits_match_the_evaluator(flyhover):
    handles = plotting.plot_user_rates(flyhover)
    assert len(handles.axes) == 2
    k = flyhover.scenario.n_users
    assert len(handles.rate_lines) == k + 1  # users + C(t)
    assert len(handles.bits_lines) == k
    ends = np.array([line.get_ydata()[-1] for line in handles.bits_lines])
    np.testing.assert_allclose(ends, flyhover.per_user_bits, rtol=1e-3)
    plotting.close(handles.axes[0].figure)


@pytest.mark.parametrize("kind", ["rate", "bits"])
def test_plot_user_rates_into_one_axes(flyhover, kind):
    fig, ax = plt.subplots()
    handles = plotting.plot_user_rates(flyhover, ax=ax, kind=kind, sum_rate_line=False)
    assert handles.axes == [ax]
    k = flyhover.scenario.n_users
    assert len(handles.rate_lines if kind == "rate" else handles.bits_lines) == k
    plotting.close(fig)


def test_plot_user_rates_rejects_bad_arguments(flyhover):
    fig, ax = plt.subplots()
    with pytest.raises(ValueError, match="two axes"):
        plotting.plot_user_rates(flyhover, ax=ax)
    with pytest.raises(ValueError, match="kind"):
        plotting.plot_user_rates(flyhover, kind="speed")
    with pytest.raises(TypeError):
        plotting.plot_user_rates(flyhover, color="red")  # explicit parameters only
    plotting.close(fig)


def test_every_plot_rejects_unknown_keywords(flyhover, tmp_path):
    with pytest.raises(TypeError):
        plotting.plot_trajectory(flyhover, linewidth=3)
    with pytest.raises(TypeError):
        plotting.plot_speed(flyhover, color="k")
    with pytest.raises(TypeError):
        plotting.animate(flyhover, tmp_path / "a.gif", writer="ffmpeg")
    with pytest.raises(TypeError):
        plotting.plot_time_away([1, 2], {"a": [1, 2]}, marker="x")
    assert not (tmp_path / "a.gif").exists()
    plt.close("all")


def test_animate_writes_a_gif_atomically(flyhover, tmp_path):
    from PIL import Image

    out = tmp_path / "sub" / "flight.gif"
    handles = plotting.animate(flyhover, out, frames=5, fps=5)
    assert handles.n_frames == 5 and handles.path == str(out)
    assert handles.marker.axes is handles.background.ax
    with Image.open(out) as gif:
        assert gif.format == "GIF" and gif.n_frames == 5
    assert [p.name for p in out.parent.iterdir()] == ["flight.gif"]  # no temporary left
    # the last frame shows the UAV at the end
    np.testing.assert_allclose(np.ravel(handles.marker.get_data()),
                               flyhover.scenario.end, atol=1e-12)
    plotting.close(handles.figure)


def test_animate_into_given_axes_and_failure_leaves_no_file(flyhover, tmp_path):
    fig, ax = plt.subplots()
    handles = plotting.animate(flyhover, tmp_path / "a.gif", ax=ax, frames=2)
    assert handles.figure is fig
    with pytest.raises(ValueError, match="frames"):
        plotting.animate(flyhover, tmp_path / "b.gif", frames=1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif"]
    plotting.close(fig)


def test_plot_time_away_and_new_figure():
    fig, ax = plotting.new_figure()
    lines = plotting.plot_time_away([10, 20, 40], {"a": [1, 1, 1], "b": [1, None, 3]}, ax=ax,
                                    travel_time=1.0)
    assert len(lines) == 3 and lines[0].axes is ax
    with pytest.raises(ValueError, match="one value per horizon"):
        plotting.plot_time_away([10, 20], {"a": [1]}, ax=ax)
    plotting.close(fig)


def test_result_plot_delegates(flyhover):
    handles = flyhover.plot(rate_map=False, colorbar=False)
    assert handles.rate_map is None and len(handles.paths) == 1
    plotting.close(handles.ax.figure)


def test_user_rates_draw_the_demands() -> None:
    import dataclasses

    from uavap.io import load_scenario
    from uavap.plotting import close, plot_user_rates
    from uavap.solvers import solve

    scenario = load_scenario("examples/scenarios/default.toml")
    users = tuple(dataclasses.replace(u, demand=3.0 + k) for k, u in enumerate(scenario.users))
    scenario = dataclasses.replace(scenario, users=users).with_objective("capped_sum")
    result = solve(scenario, "straight", {"n_intervals": 60})
    plot = plot_user_rates(result)
    assert [line.get_ydata()[0] for line in plot.demand_lines] == [3.0, 4.0, 5.0, 6.0, 7.0]
    assert all(line.axes is plot.axes[-1] for line in plot.demand_lines)
    close(plot.axes[0].figure)
