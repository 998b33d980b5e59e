"""The run itself: solve, check, draw Figs. 3-6 and the large-T figures, write the summary."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from uavap.analysis.static import static_optimum
from uavap.checks import OptimalityReport, bounded_verdict, check_result, grid_step, prop1_report
from uavap.io.atomic import atomic_write_text
from uavap.io.results import write_result
from uavap.io.scenarios import default_scenario, load_scenario
from uavap.model import units
from uavap.model.scenario import Scenario
from uavap.reproduce.config import (
    BASE_METHODS,
    DP_HORIZONS,
    EXTRA_HORIZON,
    HORIZONS,
    SHOWCASE_HORIZON,
    Settings,
)
from uavap.reproduce.measures import _label, _method_entry, _properties, _solve_all
from uavap.reproduce.report import Reproduction, _Progress
from uavap.reproduce.summary import summary_markdown
from uavap.solvers import Result, methods, solve
from uavap.util import jsonable


def reproduce(
    out_dir: str | Path = "uavap-out",
    *,
    quick: bool = False,
    scenario: Scenario | str | Path | None = None,
    log: Callable[[str], None] | None = print,
) -> Reproduction:
    """Reproduce the paper's figures and properties on a scenario (see :mod:`uavap.reproduce`).

    Parameters
    ----------
    out_dir : str or Path
        Output folder (created; existing files of the same names are replaced atomically).
    quick : bool
        Coarse grids and small figures (for tests): a few seconds instead of ~30 s.
    scenario : Scenario or path, optional
        Default: :func:`uavap.io.default_scenario` (the packaged
        ``uavap/data/default.toml``). Its horizon is replaced by each of :data:`HORIZONS`.
    log : callable, optional
        Receives one line per stage (name, what it did, wall time); None: silent.

    Returns
    -------
    Reproduction
        The files written, the summary (also in ``summary.json``) and the stage timings.
    """
    from uavap import plotting

    settings = Settings.make(quick)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    report = Reproduction(out_dir=out)
    progress = _Progress(report, log, total=10)
    compare = [*BASE_METHODS, *(["sca"] if "sca" in methods() else [])]
    mode = "quick" if quick else "full"
    progress.say(f"uavap reproduce ({mode}) -> {out}")

    def saved(path: Path) -> Path:
        report.files.append(path)
        return path

    def save(figure: Any, name: str) -> None:
        plotting.save_figure(figure, saved(out / name), dpi=settings.dpi)
        plotting.close(figure)

    # 1. scenario and static optimum
    with progress.stage("scenario", "load, x*, C*") as detail:
        if scenario is None:
            base = default_scenario()
        else:
            base = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        optimum = static_optimum(base)
        detail.append(f"x* = ({optimum.point[0]:.4f}, {optimum.point[1]:.4f}), "
                      f"C* = {optimum.value:.4f}")

    # 2. solve every method for every horizon
    results: dict[float, dict[str, Result]] = {}
    with progress.stage("solve", f"{', '.join(compare)} for T = "
                        f"{', '.join(f'{t:g}' for t in HORIZONS)}") as detail:
        for horizon in HORIZONS:
            started = time.perf_counter()
            results[horizon] = _solve_all(base, horizon, settings, compare)
            best = results[horizon]["auto"]
            progress.say(f"      T = {horizon:4g} {units.time_unit(base)}: auto "
                         f"{best.objective_text(4)} ({best.verdict}), "
                         f"{time.perf_counter() - started:.1f} s")

    # 3. checks and large-T properties
    checks: dict[float, dict[str, OptimalityReport]] = {}
    with progress.stage("checks", "Props. 1-3 and Pontryagin for every result") as detail:
        for horizon, by_method in results.items():
            checks[horizon] = {m: check_result(r, optimum=optimum) for m, r in by_method.items()}
        n_pass = sum(checks[t]["auto"].passed for t in HORIZONS)
        detail.append(f"auto passes at {n_pass}/{len(HORIZONS)} horizons")

    # 4. Prop. 3 over T (one more, longer horizon)
    with progress.stage("large-T", f"time away from x* over T (+ T = {EXTRA_HORIZON:g})") \
            as detail:
        extra_sc = base.with_horizon(EXTRA_HORIZON)
        n_extra = settings.n_intervals(EXTRA_HORIZON)
        extra = {
            "auto": solve(extra_sc, "auto", None if n_extra is None else
                          {"n_intervals": n_extra}),
            "flyhover": solve(extra_sc, "flyhover"),
            "straight": solve(extra_sc, "straight"),
        }
        sweep_t = [t for t in HORIZONS if checks[t]["auto"].asymptotic] + [EXTRA_HORIZON]
        if len(sweep_t) < 2:  # another scenario: x* out of reach at every horizon but 80
            sweep_t = [HORIZONS[-1], EXTRA_HORIZON]
        prop3: dict[str, Any] = {"horizons": sweep_t}
        for method in ("auto", "flyhover", "straight"):
            plans = [results[t][method] for t in sweep_t[:-1]] + [extra[method]]
            away = [prop1_report(p.scenario, p.trajectory, optimum.array).time_away
                    for p in plans]
            abs_tol = 2.0 * max(grid_step(p.trajectory) for p in plans)
            verdict = bounded_verdict(sweep_t, away, abs_tol=abs_tol)
            prop3[method] = {"time_away": away, **jsonable(verdict)}
        detail.append(f"auto bounded: {prop3['auto']['bounded']}, straight bounded: "
                      f"{prop3['straight']['bounded']}")

    # 5. Fig. 3 and Fig. 4
    auto_results = [results[t]["auto"] for t in HORIZONS]
    labels = [f"T = {plotting.time_text(t, base, 'g')}: {r.objective_text()}"
              + ("" if checks[t]["auto"].asymptotic else " (x* out of reach)")
              for t, r in zip(HORIZONS, auto_results, strict=True)]
    with progress.stage("fig3-4", "trajectories and speeds"):
        # Once x* is reachable the path no longer changes with T, only the time at x* does:
        # plot_trajectory draws the shared path once and lists each T with that time.
        handles = plotting.plot_trajectory(
            auto_results, labels=labels, resolution=settings.resolution, time_tick_every=2.0,
            time_ticks="flight",
            title=f"Fig. 3: optimal (auto) trajectories, {base.name or 'scenario'}; dots "
                  f"every {plotting.time_text(2.0, base, 'g')} of flight",
        )
        save(handles.ax.figure, "fig3_trajectories.png")
        # Against t the plans share their full-speed parts: one row per horizon there
        # (small multiples); against t / T they differ, so they share one axes.
        figure, _ = plotting.new_figure(0, 0, figsize=(11.0, 6.0))
        left, right = figure.subfigures(1, 2, width_ratios=(1.0, 1.15))
        rows = left.subplots(len(HORIZONS), 1, sharex=True)
        colors = [f"C{i}" for i in range(len(HORIZONS))]
        speed_labels = [f"T = {plotting.time_text(t, base, 'g')}" for t in HORIZONS]
        for row, result, label, color in zip(rows, auto_results, speed_labels, colors,
                                             strict=True):
            plotting.plot_speed(result, ax=row, labels=[label], legend=False, colors=[color])
            row.set_ylabel("")
            row.set_yticks([0.0, 1.0])
            row.text(1.02, 0.5, label, transform=row.transAxes, va="center", ha="left",
                     fontsize="small", color=color)
            if row is not rows[-1]:
                row.set_xlabel("")
        left.supylabel("speed / V", fontsize="medium")
        left.suptitle("Fig. 4: speed along the optimal trajectories, against t",
                      fontsize="medium")
        ax = right.subplots()
        plotting.plot_speed(auto_results, ax=ax, labels=speed_labels, normalised_time=True,
                            colors=colors)
        ax.set_title("against t / T (the hover grows with T)", fontsize="medium")
        save(figure, "fig4_speed.png")

    # 6. Fig. 5
    with progress.stage("fig5", "DP action stencil"):
        figure, ax = _one_axes(plotting, (4.2, 4.8))
        plotting.plot_stencil(settings.dp_stencil, ax=ax, grid_step=settings.dp_grid_step,
                              scenario=base)
        ax.set_title(f"Fig. 5: DP actions ({settings.dp_stencil}, step "
                     f"{settings.dp_grid_step:g})", fontsize="medium")
        save(figure, "fig5_stencil.png")

    # 7. Fig. 6: DP and its NLP polish
    fig6: list[dict[str, Any]] = []
    with progress.stage("fig6", "DP and NLP polish for T = "
                        f"{', '.join(f'{t:g}' for t in DP_HORIZONS)}") as detail:
        width, height = plotting.trajectory_figsize(
            [results[t]["dp"] for t in DP_HORIZONS], legend_rows=4)
        figure, _ = plotting.new_figure(0, 0, figsize=(len(DP_HORIZONS) * width, height))
        panels = figure.subfigures(1, len(DP_HORIZONS))
        for panel, horizon in zip(panels, DP_HORIZONS, strict=True):
            dp = results[horizon]["dp"]
            n = settings.n_intervals(horizon)
            polish = solve(dp.scenario, "nlp", {"init": dp, **({} if n is None else
                                                               {"n_intervals": n})})
            write_result(saved(out / "results" / f"dp_nlp-{_label(horizon)}.json"), polish)
            polish_check = check_result(polish, optimum=optimum)
            fig6.append({
                "horizon": horizon,
                "dp": {**_method_entry(dp, checks[horizon]["dp"]),
                       **_properties(dp, checks[horizon]["dp"], optimum)},
                "dp_nlp": {**_method_entry(polish, polish_check),
                           **_properties(polish, polish_check, optimum)},
                "auto_throughput": results[horizon]["auto"].throughput,
            })
            which = "the paper's text" if horizon == 20 else "the paper's caption"
            plotting.plot_trajectory(
                [dp, polish], ax=panel.subplots(), resolution=settings.resolution,
                time_tick_every=2.0, legend="outside",
                labels=[f"DP, lattice step {settings.dp_grid_step:g}: {dp.objective_text()}",
                        f"NLP started from the DP plan: {polish.objective_text()}"],
                title=f"Fig. 6: T = {plotting.time_text(horizon, base, 'g')} ({which}); dots "
                      f"every {plotting.time_text(2.0, base, 'g')}",
            )
            detail.append(f"T = {horizon:g}: DP {dp.throughput:.3f} -> {polish.throughput:.3f}")
        save(figure, "fig6_dp.png")

    # 8. Prop. 3 figure and per-user rates
    showcase = results[SHOWCASE_HORIZON]["auto"]
    with progress.stage("rates", "time away over T; per-user rates for T = "
                        f"{SHOWCASE_HORIZON:g}"):
        travel = checks[SHOWCASE_HORIZON]["auto"].prop1.travel_time
        figure, (left, right) = plotting.new_figure(1, 2, figsize=(11.0, 3.8))
        plotting.plot_time_away(
            sweep_t, {m: prop3[m]["time_away"] for m in ("straight", "flyhover", "auto")},
            ax=left, travel_time=travel, scenario=base,
        )
        bounded = [*prop3["flyhover"]["time_away"], *prop3["auto"]["time_away"], travel]
        plotting.plot_time_away(
            sweep_t, {m: prop3[m]["time_away"] for m in ("straight", "flyhover", "auto")},
            ax=right, travel_time=travel, scenario=base,
            title="zoom (within h/20 of x* counts as at x*)",
            ylim=(min(bounded) - 0.1, max(bounded) + 0.1),
        )
        save(figure, "large_T.png")
        rates = plotting.plot_user_rates(showcase)
        save(rates.axes[0].figure, f"rates_{_label(SHOWCASE_HORIZON)}.png")

    # 9. animation
    with progress.stage("animation", f"{settings.frames} frames, T = {SHOWCASE_HORIZON:g}"):
        movie = plotting.animate(showcase, saved(out / "flight.gif"), frames=settings.frames,
                                 resolution=settings.resolution // 2)
        plotting.close(movie.figure)

    # 10. results and summary
    with progress.stage("summary", "result JSON, summary.md, summary.json"):
        for horizon, by_method in results.items():
            for method, result in by_method.items():
                write_result(saved(out / "results" / f"{method}-{_label(horizon)}.json"), result)
        rows = []
        for horizon in HORIZONS:
            auto_check = checks[horizon]["auto"]
            rows.append({
                "horizon": horizon,
                "upper_bound": results[horizon]["auto"].upper_bound,
                "gap": results[horizon]["auto"].gap,
                "methods": {m: _method_entry(r, checks[horizon][m])
                            for m, r in results[horizon].items()},
                "auto": _properties(results[horizon]["auto"], auto_check, optimum),
            })
        summary = {
            "format": "uavap-reproduce/1",
            "mode": mode,
            "settings": jsonable(settings),
            "scenario": base.to_dict(),
            "static_optimum": {"point": list(optimum.point), "value": optimum.value},
            "methods": compare,
            "horizons": rows,
            "prop3": prop3,
            "fig6": fig6,
        }
        report.summary = summary
        summary_json = saved(out / "summary.json")
        summary_md = saved(out / "summary.md")
    # the stage list is complete only now: write both files after the last stage closed
    summary["stages"] = [{"name": s.name, "seconds": s.seconds, "detail": s.detail}
                         for s in report.stages]
    summary["files"] = [p.relative_to(out).as_posix() for p in report.files]
    summary["passed"] = report.passed
    atomic_write_text(summary_json, json.dumps(jsonable(summary), indent=2) + "\n")
    atomic_write_text(summary_md, summary_markdown(summary))
    progress.say(f"done in {report.seconds:.1f} s: {len(report.files)} files in {out}; "
                 f"auto checks {'PASS' if report.passed else 'FAIL'}")
    return report


def _one_axes(plotting: Any, size: tuple[float, float]) -> tuple[Any, Any]:
    return plotting.new_figure(1, 1, figsize=size)


def _two_axes(plotting: Any, *, vertical: bool) -> tuple[Any, Any]:
    if vertical:
        return plotting.new_figure(2, 1, figsize=(6.4, 6.0))
    return plotting.new_figure(1, 2, figsize=(12.0, 5.4))
