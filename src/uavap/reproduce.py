"""Reproduce the paper's results with one call: Figs. 3-6, the large-T properties, a summary.

:func:`reproduce` (``uavap reproduce [--out DIR] [--quick]``) works on the default scenario
(:func:`uavap.io.default_scenario`, shipped as ``uavap/data/default.toml``: the paper's
Section VI setting with uavap's own user coordinates, which the paper does not give) and
writes into ``out_dir``:

``fig3_trajectories.png``
    Optimal trajectories (method ``auto``) for T in :data:`HORIZONS` on the rate map.
``fig4_speed.png``
    Speed along each of them against t and against t / T.
``fig5_stencil.png``
    The DP's action stencil (hover plus the 8 neighbours, our reading of Fig. 5).
``fig6_dp.png``
    The DP trajectory (lattice step 0.1, paper stencil) for T = 20 (the paper's text) and
    T = 24 (its caption), each with the NLP polish of it (``nlp`` with ``init`` = the DP
    result).
``large_T.png``
    Time away from x* against T (Prop. 3) for auto, fly-hover-fly and the straight line.
``rates_T24.png``, ``flight.gif``
    Per-user rates and cumulative bits, and an animation, of the auto plan for T = 24.
``summary.md``, ``summary.json``
    Per horizon: throughput of every method, the upper bound and gap, the hover point's
    distance to x*, the time away from x*, the share of non-hover time at max speed, and
    the Props. 1-3 and Pontryagin checks (PASS/FAIL/n/a); the Prop. 3 verdict over T; the
    Fig. 6 numbers; the stage timings.
``results/<method>-T<T>.json``
    Every result, readable with :func:`uavap.io.load_result` (``uavap plot``, ``uavap
    animate``, ``uavap check``).

Every file is written atomically. ``quick=True`` uses coarser grids (N = 2.5 T time steps,
lattice step 0.2, fewer animation frames, lower resolution) for tests (about 10 s); the full
run takes about 20 s on two idle cores (``auto`` for seven horizons is most of it).

The default scenario is package data, so this works from any installation and any working
directory; another scenario is passed as ``scenario=`` (``--scenario``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from uavap.analysis.static import StaticOptimum, static_optimum
from uavap.checks import (
    OptimalityReport,
    bounded_verdict,
    check_result,
    grid_step,
    prop1_report,
    speed_classes,
)
from uavap.io.atomic import atomic_write_text
from uavap.io.results import write_result
from uavap.io.scenarios import default_scenario, load_scenario
from uavap.model import units
from uavap.model.scenario import Scenario
from uavap.solvers import Result, methods, options_type, solve
from uavap.util import jsonable

#: Horizons of Figs. 3-4 and of the summary table.
HORIZONS: tuple[float, ...] = (12.0, 14.0, 16.0, 20.0, 24.0, 40.0)
#: Horizons of Fig. 6 (the paper's text says 20, its caption 24).
DP_HORIZONS: tuple[float, ...] = (20.0, 24.0)
#: Extra horizon of the Prop. 3 sweep (so that the horizons span a doubling above 40).
EXTRA_HORIZON = 80.0
#: Horizon of the per-user rate figure and of the animation (the paper's Fig. 6 caption).
SHOWCASE_HORIZON = 24.0
#: The baseline and solver methods compared in the summary, in table order.
BASE_METHODS: tuple[str, ...] = ("straight", "flyhover", "nlp", "dp", "auto")


@dataclass(frozen=True)
class Settings:
    """Discretisation and output settings of a reproduction.

    Attributes
    ----------
    quick : bool
        Coarse settings (tests) instead of the paper's.
    steps_per_time : float or None
        NLP/auto time steps per unit of T (N = ceil(steps_per_time T)); None: the solvers'
        default (``V T / N <= h / 10``, i.e. 10 T for the default scenario).
    dp_grid_step : float
        DP lattice step (the paper's 0.1; 0.2 in quick mode).
    dp_stencil : str
        DP action stencil (``"paper"``: hover plus the 8 neighbours).
    frames : int
        Animation frames.
    dpi : int
        Resolution of the PNG figures.
    resolution : int
        Heat-map grid points per side.
    """

    quick: bool = False
    steps_per_time: float | None = None
    dp_grid_step: float = 0.1
    dp_stencil: str = "paper"
    frames: int = 48
    dpi: int = 110
    resolution: int = 200

    @classmethod
    def make(cls, quick: bool) -> Settings:
        """The full (paper) or quick settings."""
        if quick:
            return cls(quick=True, steps_per_time=2.5, dp_grid_step=0.2, frames=12, dpi=72,
                       resolution=80)
        return cls()

    def n_intervals(self, horizon: float) -> int | None:
        """N for a horizon (None: the solver's default)."""
        if self.steps_per_time is None:
            return None
        return max(20, math.ceil(self.steps_per_time * horizon))


@dataclass(frozen=True)
class Stage:
    """One stage of the run and its wall time in seconds."""

    name: str
    seconds: float
    detail: str = ""


@dataclass
class Reproduction:
    """What :func:`reproduce` did.

    Attributes
    ----------
    out_dir : Path
        The output folder.
    files : list of Path
        Every file written, in order.
    summary : dict
        The content of ``summary.json``.
    stages : list of Stage
        Wall time per stage.
    """

    out_dir: Path
    files: list[Path] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)
    stages: list[Stage] = field(default_factory=list)

    @property
    def seconds(self) -> float:
        """Total wall time."""
        return float(sum(s.seconds for s in self.stages))

    @property
    def passed(self) -> bool:
        """Every auto result succeeded and passed its checks (also the Prop. 3 verdict)."""
        rows = self.summary.get("horizons", [])
        ok = all(row["methods"]["auto"]["success"] and row["methods"]["auto"]["checks_passed"]
                 for row in rows)
        return bool(ok and self.summary.get("prop3", {}).get("auto", {}).get("bounded", False))


class _Progress:
    """Prints one line per stage with its wall time (and optional sub-lines)."""

    def __init__(self, report: Reproduction, log: Callable[[str], None] | None, total: int):
        self.report = report
        self.log = log
        self.total = total
        self.index = 0

    def say(self, text: str) -> None:
        if self.log is not None:
            self.log(text)

    @contextmanager
    def stage(self, name: str, what: str) -> Iterator[list[str]]:
        self.index += 1
        detail: list[str] = []
        started = time.perf_counter()
        yield detail
        seconds = time.perf_counter() - started
        self.report.stages.append(Stage(name, seconds, "; ".join(detail)))
        extra = f" ({'; '.join(detail)})" if detail else ""
        self.say(f"[{self.index}/{self.total}] {name:<10} {what}{extra}: {seconds:.1f} s")


def _label(horizon: float) -> str:
    return f"T{horizon:g}"


def _hover_point(result: Result) -> np.ndarray | None:
    """Mean position of the longest hover arc (speed <= SPEED_TOL V), or None."""
    hover, _ = speed_classes(result.scenario, result.trajectory)
    if not hover.any():
        return None
    best, best_time, start = None, -1.0, None
    durations = result.trajectory.durations
    for i, flag in enumerate([*hover.tolist(), False]):
        if flag and start is None:
            start = i
        elif not flag and start is not None:
            arc_time = float(durations[start:i].sum())
            if arc_time > best_time:
                best, best_time = (start, i), arc_time
            start = None
    assert best is not None
    return result.trajectory.waypoints[best[0] : best[1] + 1].mean(axis=0)


def _fraction_away_at_max_speed(report: OptimalityReport) -> float:
    """Share of the moving time away from x* spent at max speed (Prop. 2's quantity).

    The moving time away is the non-hover time minus the time at an intermediate speed
    within the distance tolerance of x* (a discrete optimum slows down geometrically over
    its last steps into x*; :mod:`uavap.checks` counts that as "at x*").
    """
    p2 = report.prop2
    moving_away = report.horizon - p2.hover_time - (p2.slow_time - p2.slow_time_away)
    if moving_away <= 0:
        return 1.0
    return float(min(1.0, max(0.0, 1.0 - p2.slow_time_away / moving_away)))


def _method_entry(result: Result, report: OptimalityReport) -> dict[str, Any]:
    return {
        "throughput": result.throughput,
        "status": result.status,
        "verdict": result.verdict,
        "success": result.success,
        "n_segments": result.trajectory.n_segments,
        "wall_time_s": result.stats.get("wall_time_s"),
        "gap": result.gap,
        "checks_passed": report.passed,
        "failed_checks": [c.name for c in report.failed],
    }


def _properties(result: Result, report: OptimalityReport, optimum: StaticOptimum) -> dict:
    """The large-T quantities of one plan (Props. 1-3)."""
    hover = _hover_point(result)
    return {
        "distance_to_xstar": report.prop1.distance,
        "hover_point": None if hover is None else hover.tolist(),
        "hover_distance_to_xstar": (
            None if hover is None else float(np.linalg.norm(hover - optimum.array))),
        "hover_time": report.prop2.hover_time,
        "time_away": report.prop1.time_away,
        "travel_time": report.prop1.travel_time,
        "fraction_non_hover_at_max_speed": report.prop2.fraction_at_max_speed,
        "fraction_away_at_max_speed": _fraction_away_at_max_speed(report),
        "loss": report.prop3.loss,
        "flyhover_loss": report.prop3.reference_loss,
        "asymptotic": report.asymptotic,
        "checks": {c.name: c.verdict for c in report.checks},
        "passed": report.passed,
    }


def _solve_all(
    scenario: Scenario, horizon: float, settings: Settings, compare: Sequence[str]
) -> dict[str, Result]:
    sc = scenario.with_horizon(horizon)
    n = settings.n_intervals(horizon)
    sized = {} if n is None else {"n_intervals": n}
    options: dict[str, dict[str, Any]] = {
        "straight": {},
        "flyhover": {},
        "nlp": {"init": "flyhover", **sized},
        "dp": {"grid_step": settings.dp_grid_step, "stencil": settings.dp_stencil,
               "progress": False},
        "auto": dict(sized),
    }
    out: dict[str, Result] = {}
    for method in compare:
        if method not in options:  # e.g. sca: its defaults, on the same time grid
            known = {f.name for f in dataclasses.fields(options_type(method))}
            options[method] = {k: v for k, v in sized.items() if k in known}
        out[method] = solve(sc, method, options[method])
    return out


def _fmt(value: Any, spec: str = ".4f") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return format(value, spec)


def reproduce(
    out_dir: str | Path = "uavap-out",
    *,
    quick: bool = False,
    scenario: Scenario | str | Path | None = None,
    log: Callable[[str], None] | None = print,
) -> Reproduction:
    """Reproduce the paper's figures and properties on a scenario (module docstring).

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


def summary_markdown(summary: dict[str, Any]) -> str:
    """The human-readable ``summary.md`` of a :func:`reproduce` summary."""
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


__all__ = [
    "DP_HORIZONS",
    "EXTRA_HORIZON",
    "HORIZONS",
    "Reproduction",
    "Settings",
    "Stage",
    "reproduce",
    "summary_markdown",
]
