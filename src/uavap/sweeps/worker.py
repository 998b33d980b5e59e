"""What a worker does: solve a batch of (case, method) items, plain data in, plain data out.

:func:`run_batch` runs in a pool worker process or on a Dask worker. It receives the
scenario of each item in the scenario-file structure and returns one row dict per item (the
store's columns that only a solve can fill); it never touches the store and never raises
for a bad case. Methods that can be prepared once per structure (the NLP: one compiled
``DirectSolver`` for a chain of horizons) are prepared through the method protocol and kept
in a small per-thread cache by :func:`_prepared_solver`.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
import traceback
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.solvers import Result, solve
from uavap.solvers.base import check_accepts, finish, get_method
from uavap.sweeps.cases import canonical_json
from uavap.sweeps.store import encode_trajectory
from uavap.util import jsonable

_LOCAL = threading.local()
_SOLVER_CACHE_SIZE = 8


def _prepared_solver(method: str, scenario: Scenario, options: Mapping[str, Any]) -> Any:
    """A prepared solver of ``method`` for the structure of ``scenario``, or None.

    Through the method protocol: a method with ``prepare`` is prepared once per (method,
    ``structure_key``, options) and thread and reused for every scenario of that structure
    (other horizons, speeds or weights); the ``init`` option is not part of the key, it is
    passed to each solve. None when the method has nothing to prepare (or the objective is
    horizon-free): it is then solved through :func:`uavap.solvers.solve`.
    """
    entry = get_method(method)
    if entry.prepare is None or entry.structure_key is None or scenario.objective.horizon_free:
        return None
    opts = {k: v for k, v in options.items() if k != "init"}
    parsed = entry.parse_options(opts)
    check_accepts(entry, scenario)
    key = (method, entry.structure_key(scenario, parsed), canonical_json(opts))
    cache: dict[Any, Any] | None = getattr(_LOCAL, "solvers", None)
    if cache is None:
        cache = _LOCAL.solvers = {}
    if key not in cache:
        if len(cache) >= _SOLVER_CACHE_SIZE:
            cache.pop(next(iter(cache)))
        cache[key] = entry.prepare(scenario, parsed)
    return cache[key]


def _solve_item(item: Mapping[str, Any], init: Trajectory | None) -> Result:
    """Solve one (case, method), through a prepared solver when the method has one."""
    scenario = Scenario.from_dict(item["scenario"])
    method, options = item["method"], dict(item["options"])
    solver = _prepared_solver(method, scenario, options)
    if solver is None:
        return solve(scenario, method, options)
    started = time.perf_counter()
    result = solver.solve(scenario, init=init if init is not None else options.get("init"))
    return finish(result, time.perf_counter() - started)


def _row_of(item: Mapping[str, Any], result: Result, wall: float) -> dict[str, Any]:
    traj = result.trajectory
    gap = result.gap
    stats = jsonable({**result.stats, "objective": {
        "kind": result.scenario.objective.kind, "value": result.objective}})
    if result.scenario.channel.bandwidth_hz is not None:  # physical units: exports in bits
        stats["bandwidth_hz"] = result.scenario.channel.bandwidth_hz
    return {
        "case_id": item["case_id"], "method": item["method"],
        "config_hash": item["config_hash"], "status": result.status,
        "success": bool(result.success), "message": result.message,
        "throughput": float(result.throughput),
        "upper_bound": None if result.upper_bound is None else float(result.upper_bound),
        "gap": None if gap is None else float(gap),
        "wall_time_s": float(wall),
        "stats": canonical_json(stats), "n_points": int(traj.times.size),
        "trajectory": encode_trajectory(traj.times, traj.waypoints), "error": None,
    }


def _error_row(item: Mapping[str, Any], err: BaseException, wall: float) -> dict[str, Any]:
    text = "".join(traceback.format_exception(err))[-4000:]
    return {
        "case_id": item["case_id"], "method": item["method"],
        "config_hash": item["config_hash"], "status": "error", "success": False,
        "message": f"{type(err).__name__}: {err}"[:500], "throughput": None,
        "upper_bound": None, "gap": None, "wall_time_s": wall, "stats": "{}",
        "n_points": None, "trajectory": None, "error": text,
    }


def run_batch(units: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Solve a batch of units in this (worker) process; return one row dict per item.

    A unit is ``{"items": [...]}``, solved in order. A continuation item (``nlp`` on a
    horizon chain) is warm-started from its predecessor ``prev``: the plan solved earlier
    in this unit, or the stored plan ``init``; from the method's own initial guess when the
    predecessor failed or there is none. A case that raises gives a row with status
    ``error`` and the traceback; the batch itself never raises.
    """
    if multiprocessing.parent_process() is not None:
        # Workers run side by side on the cores: one NLP evaluation thread each.
        os.environ.setdefault("UAVAP_THREADS", "1")
    rows = []
    for unit in units:
        solved: dict[tuple[str, str], Any] = {}
        for item in unit["items"]:
            init: Any = None
            if item.get("continuation") and item.get("prev") is not None:
                key = (item["prev"], item["method"])
                if key in solved:
                    init = solved[key]
                elif item.get("init") is not None:
                    init = Trajectory(np.asarray(item["init"]["times"]),
                                      np.asarray(item["init"]["waypoints"]))
            started = time.perf_counter()
            try:
                result = _solve_item(item, init)
                rows.append(_row_of(item, result, time.perf_counter() - started))
                ok = result.success
                solved[(item["case_id"], item["method"])] = result.trajectory if ok else None
            except Exception as err:  # a bad case must not take the batch down
                rows.append(_error_row(item, err, time.perf_counter() - started))
                solved[(item["case_id"], item["method"])] = None
    return rows
