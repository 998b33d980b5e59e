"""Figures: each returns its handles and draws into a given axes."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt

from uavap import plotting, solve


def test_plot_trajectory_overlays_results(default_scenario, tmp_path):
    results = [solve(default_scenario, m, {"n_intervals": 48}) for m in ("straight", "flyhover")]
    fig, ax = plt.subplots()
    handles = plotting.plot_trajectory(results, ax=ax)
    assert handles.ax is ax and len(handles.paths) == 2
    assert [t.get_text() for t in ax.get_legend().get_texts()][-2:] == [
        f"{r.method} ({r.throughput:.3f})" for r in results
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
