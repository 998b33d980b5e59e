"""Parameter sweeps and Monte Carlo studies: sweep files, cases, the result store, the runner.

A *sweep file* (TOML, documented in ``docs/sweeps.md``) names a base scenario, the axes to
vary, how to combine them (``product`` or ``zip``), the methods to run and their options.
:func:`load_sweep` parses and validates it (errors name the field), :func:`expand_cases`
turns it into :class:`Case` objects, each with a stable id (a hash of the canonical JSON of
its scenario, seed and drop), and :func:`run_sweep` solves every (case, method) pair that
the :class:`SweepStore` (SQLite, WAL) does not hold yet, on a local process pool or on an
existing Dask cluster, committing each result as it arrives.

Only the parent process writes to the store; workers receive plain data and return plain
data (:func:`run_batch`). Dask is imported only for ``scheduler=...``.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import csv
import difflib
import hashlib
import io
import itertools
import json
import math
import os
import sqlite3
import sys
import threading
import time
import traceback
import zlib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from uavap import __version__
from uavap.errors import FileFormatError, SweepError, ValidationError
from uavap.io.atomic import atomic_path
from uavap.io.scenarios import load_scenario, read_structured
from uavap.model.scenario import Scenario
from uavap.util import jsonable

FORMAT = "uavap-sweep-store/1"

#: Scalar axes: name -> (path in the scenario-file structure, rule).
SCALAR_AXES: dict[str, tuple[tuple[str, ...], str]] = {
    "horizon": (("horizon",), "> 0"),
    "max_speed": (("uav", "max_speed"), "> 0"),
    "altitude": (("uav", "altitude"), "> 0"),
    "path_loss_exponent": (("channel", "path_loss_exponent"), ">= 2"),
    "noise_power": (("channel", "noise_power"), "> 0"),
    "power": (("users", "*", "power"), "> 0"),
}
#: Point axes: a list of [x, y].
POINT_AXES = {"start": ("uav", "start"), "end": ("uav", "end")}
#: Every axis name a sweep file may use.
AXES = (*SCALAR_AXES, *POINT_AXES, "weights", "users")
#: Scenario validation field -> axis name (to name the axis in an error).
_FIELD_TO_AXIS = {
    "horizon": "horizon",
    "uav.max_speed": "max_speed",
    "uav.altitude": "altitude",
    "channel.path_loss_exponent": "path_loss_exponent",
    "channel.noise_power": "noise_power",
    "uav.start": "start",
    "uav.end": "end",
}
TOP_KEYS = ("name", "description", "base", "axes", "combine", "methods", "options", "run")
RUN_KEYS = ("continuation", "chain_length", "batch_seconds")
USERS_KEYS = ("count", "drops", "area", "seed", "weight", "power")
#: Columns of the result table that hold a case's scenario parameters (plottable x axes).
PARAM_COLUMNS = ("horizon", "max_speed", "altitude", "path_loss_exponent", "noise_power",
                 "n_users", "seed", "drop_index")


# --------------------------------------------------------------------------- canonical JSON


def canonical_json(value: Any) -> str:
    """JSON with sorted keys, no spaces and ``repr`` floats: equal data, equal text."""
    return json.dumps(jsonable(value), sort_keys=True, separators=(",", ":"), allow_nan=False)


def stable_hash(value: Any, length: int = 16) -> str:
    """The first ``length`` hex digits of the SHA-256 of :func:`canonical_json`."""
    return hashlib.sha256(canonical_json(value).encode("utf-8")).hexdigest()[:length]


# --------------------------------------------------------------------------- the sweep file


@dataclass(frozen=True)
class UsersAxis:
    """Random user drops: ``drops`` independent drops of ``count`` users in ``area``.

    Drop ``d`` of ``count`` users is drawn from ``numpy.random.default_rng([seed, count, d])``
    (uniform in the area), so it depends on nothing else in the sweep.
    """

    counts: tuple[int, ...]
    drops: int
    area: tuple[tuple[float, float], tuple[float, float]]
    seed: int
    weight: float = 1.0
    power: float = 1.0

    def positions(self, count: int, drop: int) -> np.ndarray:
        """User positions of drop ``drop`` with ``count`` users, shape (count, 2)."""
        rng = np.random.default_rng([self.seed, count, drop])
        lo = np.array(self.area[0], dtype=float)
        hi = np.array(self.area[1], dtype=float)
        return lo + rng.random((count, 2)) * (hi - lo)


@dataclass(frozen=True)
class MethodSpec:
    """A method of the sweep with its options and the hash of that configuration."""

    name: str
    options: dict[str, Any]
    continuation: bool
    config_hash: str


@dataclass(frozen=True)
class SweepSpec:
    """A parsed and validated sweep file.

    Attributes
    ----------
    name : str
    base : Scenario
        The base scenario every case modifies.
    axes : dict
        Axis name -> tuple of values, in file order (``users`` excluded).
    users : UsersAxis or None
    combine : {"product", "zip"}
    methods : tuple of MethodSpec
    chain_length : int
        Longest horizon continuation chain (0: unlimited).
    batch_seconds : float
        Target duration of one task (cases are batched up to it).
    source : str
        Where the spec came from (a file name), for messages.
    """

    name: str
    base: Scenario
    axes: dict[str, tuple[Any, ...]]
    users: UsersAxis | None
    combine: str
    methods: tuple[MethodSpec, ...]
    chain_length: int = 0
    batch_seconds: float = 1.0
    source: str = ""
    raw: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)
    _cache: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

    def method(self, name: str) -> MethodSpec:
        """The :class:`MethodSpec` called ``name``."""
        for spec in self.methods:
            if spec.name == name:
                return spec
        raise KeyError(name)


def _err(field_name: str, rule: str, value: Any, source: str) -> ValidationError:
    return ValidationError(field_name, rule, value, source or None)


def _unknown(key: str, allowed: Sequence[str], where: str, source: str) -> ValidationError:
    hint = difflib.get_close_matches(str(key), list(allowed), n=1)
    tip = f"; did you mean {hint[0]!r}?" if hint else f"; known: {', '.join(allowed)}"
    kind = "axis" if where == "axes" else "field"
    return _err(f"{where}.{key}" if where else str(key), f"is not a known {kind}{tip}", key,
                source)


def _is_number(value: Any) -> bool:
    return (not isinstance(value, bool) and isinstance(value, (int, float))
            and math.isfinite(float(value)))


def _int_field(value: Any, name: str, low: int, source: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise _err(name, f"must be an integer >= {low}", value, source)
    return int(value)


def _nonempty_list(value: Any, name: str, source: str) -> list[Any]:
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence):
        raise _err(name, "must be a list of values", value, source)
    if len(value) == 0:
        raise _err(name, "must be a non-empty list", [], source)
    return list(value)


def _parse_axis(name: str, raw: Any, base: Scenario, source: str) -> tuple[Any, ...]:
    where = f"axes.{name}"
    values = _nonempty_list(raw, where, source)
    out: list[Any] = []
    for i, value in enumerate(values):
        label = f"{where}[{i}]"
        if name in SCALAR_AXES:
            if not _is_number(value):
                raise _err(label, "must be a finite number", value, source)
            rule = SCALAR_AXES[name][1]
            ok = value >= 2 if rule == ">= 2" else value > 0
            if not ok:
                raise _err(label, f"must be {rule}", value, source)
            out.append(float(value))
        elif name in POINT_AXES:
            if (isinstance(value, (str, bytes)) or not isinstance(value, Sequence)
                    or len(value) != 2 or not all(_is_number(v) for v in value)):
                raise _err(label, "must be a point [x, y] of finite numbers", value, source)
            out.append((float(value[0]), float(value[1])))
        else:  # weights
            if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or not value:
                raise _err(label, "must be a non-empty list of per-user weights", value, source)
            if not all(_is_number(v) and v >= 0 for v in value):
                raise _err(label, "must hold finite numbers >= 0", value, source)
            if not any(v > 0 for v in value):
                raise _err(label, "must not be all zero", value, source)
            out.append(tuple(float(v) for v in value))
    return tuple(out)


def _parse_users(raw: Any, base: Scenario, source: str) -> UsersAxis:
    where = "axes.users"
    if not isinstance(raw, Mapping):
        raise _err(where, "must be a table {count = [...], drops = N, area = [[x0, y0], "
                   "[x1, y1]], seed = S}", raw, source)
    for key in raw:
        if key not in USERS_KEYS:
            raise _unknown(key, USERS_KEYS, where, source)
    if "count" not in raw:
        raise _err(f"{where}.count", "is required (the number of users, or a list of them)",
                   None, source)
    counts_raw = raw["count"]
    counts_list = counts_raw if isinstance(counts_raw, list) else [counts_raw]
    if not counts_list:
        raise _err(f"{where}.count", "must be a non-empty list", [], source)
    counts = tuple(_int_field(c, f"{where}.count", 1, source) for c in counts_list)
    drops = _int_field(raw.get("drops", 1), f"{where}.drops", 1, source)
    seed = _int_field(raw.get("seed", 0), f"{where}.seed", 0, source)
    if "area" in raw:
        area = raw["area"]
        if (not isinstance(area, Sequence) or len(area) != 2
                or not all(isinstance(p, Sequence) and len(p) == 2
                           and all(_is_number(v) for v in p) for p in area)):
            raise _err(f"{where}.area", "must be [[x_min, y_min], [x_max, y_max]]", area, source)
        lo = (float(area[0][0]), float(area[0][1]))
        hi = (float(area[1][0]), float(area[1][1]))
        if hi[0] < lo[0] or hi[1] < lo[1]:
            raise _err(f"{where}.area", "must have x_max >= x_min and y_max >= y_min", area,
                       source)
    else:
        pts = np.array([base.uav.start, base.uav.end])
        lo = (float(pts[:, 0].min()), float(pts[:, 1].min()))
        hi = (float(pts[:, 0].max()), float(pts[:, 1].max()))
    weight = raw.get("weight", 1.0)
    if not _is_number(weight) or weight <= 0:
        raise _err(f"{where}.weight", "must be a number > 0", weight, source)
    power = raw.get("power", 1.0)
    if not _is_number(power) or power <= 0:
        raise _err(f"{where}.power", "must be a number > 0", power, source)
    return UsersAxis(counts, drops, (lo, hi), seed, float(weight), float(power))


def _parse_methods(data: Mapping[str, Any], continuation: bool, chain_length: int,
                   source: str) -> tuple[MethodSpec, ...]:
    from uavap.solvers import methods as known_methods
    from uavap.solvers.base import parse_options

    raw = data.get("methods", ["flyhover"])
    names = [raw] if isinstance(raw, str) else _nonempty_list(raw, "methods", source)
    options = data.get("options", {})
    if not isinstance(options, Mapping):
        raise _err("options", "must be a table of method tables ([options.nlp] ...)", options,
                   source)
    known = known_methods()
    out = []
    for i, name in enumerate(names):
        if not isinstance(name, str) or name not in known:
            hint = difflib.get_close_matches(str(name), known, n=1)
            tip = f"; did you mean {hint[0]!r}?" if hint else f"; known: {', '.join(known)}"
            raise _err(f"methods[{i}]", f"is not a known method{tip}", name, source)
        if name in names[:i]:
            raise _err(f"methods[{i}]", "appears twice", name, source)
    for key in options:
        if key not in names:
            raise _err(f"options.{key}", f"is not one of the sweep's methods ({', '.join(names)})",
                       key, source)
    from uavap.solvers import options_type

    for name in names:
        opts = options.get(name, {})
        if not isinstance(opts, Mapping):
            raise _err(f"options.{name}", "must be a table", opts, source)
        opts = dict(opts)
        try:
            parse_options(options_type(name), opts, name)
        except ValidationError as err:
            field_name = err.field if err.field.startswith("options.") else f"options.{err.field}"
            field_name = field_name.replace("options.", f"options.{name}.", 1)
            raise _err(field_name, err.rule, err.value, source) from None
        except TypeError as err:
            raise _err(f"options.{name}", f"is invalid ({err})", opts, source) from None
        cont = continuation and name == "nlp"
        # The version is part of the configuration: results of an older uavap are stale.
        config = {"method": name, "options": opts, "uavap": __version__}
        if cont:
            config["continuation"] = {"chain_length": chain_length}
        out.append(MethodSpec(name, opts, cont, stable_hash(config)))
    return tuple(out)


def parse_sweep(data: Mapping[str, Any], source: str = "", root: Path | None = None) -> SweepSpec:
    """Validate the plain data of a sweep file into a :class:`SweepSpec`.

    Parameters
    ----------
    data : mapping
        The parsed TOML/JSON.
    source : str
        A file name for error messages.
    root : Path, optional
        Folder against which a ``base = "path"`` is resolved (default: the working folder).

    Raises
    ------
    ValidationError
        Naming the offending field (``axes.horizon[2]``, ``users.count``, ...).
    """
    if not isinstance(data, Mapping):
        raise _err("sweep", "must be a table", data, source)
    for key in data:
        if key not in TOP_KEYS:
            raise _unknown(key, TOP_KEYS, "", source)
    name = data.get("name", Path(source).stem if source else "sweep")
    if not isinstance(name, str):
        raise _err("name", "must be a string", name, source)
    if "base" not in data:
        raise _err("base", "is required (a scenario table or the path of a scenario file)",
                   None, source)
    base_raw = data["base"]
    if isinstance(base_raw, str):
        path = Path(base_raw)
        if not path.is_absolute() and root is not None:
            path = root / path
        try:
            base = load_scenario(path)
        except FileNotFoundError:
            raise _err("base", "names a scenario file that does not exist", str(path),
                       source) from None
        except (ValidationError, FileFormatError) as err:
            raise _err("base", f"is not a valid scenario file ({err})", str(path),
                       source) from None
    elif isinstance(base_raw, Mapping):
        try:
            base = Scenario.from_dict(base_raw)
        except ValidationError as err:
            raise _err(f"base.{err.field}", err.rule, err.value, source) from None
    else:
        raise _err("base", "must be a scenario table or a path", base_raw, source)

    axes_raw = data.get("axes", {})
    if not isinstance(axes_raw, Mapping):
        raise _err("axes", "must be a table of axis = [values]", axes_raw, source)
    axes: dict[str, tuple[Any, ...]] = {}
    users: UsersAxis | None = None
    for key, raw in axes_raw.items():
        if key not in AXES:
            raise _unknown(key, AXES, "axes", source)
        if key == "users":
            users = _parse_users(raw, base, source)
        else:
            axes[key] = _parse_axis(key, raw, base, source)
    counts = users.counts if users is not None else (base.n_users,)
    for i, weights in enumerate(axes.get("weights", ())):
        if any(len(weights) != c for c in counts):
            raise _err(f"axes.weights[{i}]", f"must have one weight per user ({counts[0]}"
                       + (" for every users.count" if users else "") + ")", list(weights),
                       source)

    combine = data.get("combine", "product")
    if combine not in ("product", "zip"):
        raise _err("combine", "must be 'product' or 'zip'", combine, source)
    lengths = {k: len(v) for k, v in axes.items()}
    if users is not None:
        lengths["users.count"] = len(users.counts)
    if combine == "zip":
        long = {k: n for k, n in lengths.items() if n > 1}
        if len(set(long.values())) > 1:
            detail = ", ".join(f"{k}: {n}" for k, n in long.items())
            raise _err("combine", f"'zip' needs axes of equal length (or length 1); got {detail}",
                       combine, source)

    run = data.get("run", {})
    if not isinstance(run, Mapping):
        raise _err("run", "must be a table", run, source)
    for key in run:
        if key not in RUN_KEYS:
            raise _unknown(key, RUN_KEYS, "run", source)
    continuation = run.get("continuation", True)
    if not isinstance(continuation, bool):
        raise _err("run.continuation", "must be true or false", continuation, source)
    chain_length = _int_field(run.get("chain_length", 0), "run.chain_length", 0, source)
    batch_seconds = run.get("batch_seconds", 1.0)
    if not _is_number(batch_seconds) or batch_seconds < 0:
        raise _err("run.batch_seconds", "must be a number >= 0", batch_seconds, source)
    methods = _parse_methods(data, continuation, chain_length, source)
    spec = SweepSpec(name=name, base=base, axes=axes, users=users, combine=combine,
                     methods=methods, chain_length=chain_length,
                     batch_seconds=float(batch_seconds), source=source, raw=dict(data))
    expand_cases(spec)  # validates every combination (e.g. a horizon too short for a speed)
    return spec


def load_sweep(path: str | os.PathLike[str]) -> SweepSpec:
    """Read and validate a sweep file (TOML or JSON); ``base`` paths are relative to it."""
    file = Path(path)
    data = read_structured(file)
    return parse_sweep(data, source=str(file), root=file.parent)


# --------------------------------------------------------------------------- cases


@dataclass(frozen=True)
class Case:
    """One scenario of the sweep.

    Attributes
    ----------
    case_id : str
        Hash of the canonical JSON of the scenario (without its name), seed and drop.
    scenario : Scenario
    params : dict
        The axis values of this case (``n_users``, ``drop``, ``seed`` for user drops).
    seed, drop : int or None
        The users axis seed and drop index (None without random drops).
    """

    case_id: str
    scenario: Scenario
    params: dict[str, Any]
    seed: int | None = None
    drop: int | None = None

    @property
    def scenario_dict(self) -> dict[str, Any]:
        """The scenario in the scenario-file structure."""
        return self.scenario.to_dict()

    @property
    def chain_key(self) -> str:
        """Everything but the horizon: cases sharing it form a continuation chain."""
        data = self.scenario_dict
        data.pop("horizon")
        data.pop("name")
        return canonical_json({"scenario": data, "seed": self.seed, "drop": self.drop})


def case_id_of(scenario: Scenario, seed: int | None, drop: int | None) -> str:
    """The stable id of a case: hash of its scenario (name excluded), seed and drop."""
    data = scenario.to_dict()
    data.pop("name", None)
    return stable_hash({"scenario": data, "seed": seed, "drop": drop})


def _combinations(spec: SweepSpec) -> Iterator[dict[str, Any]]:
    axes = dict(spec.axes)
    if spec.users is not None:
        axes["n_users"] = spec.users.counts
    names = list(axes)
    if spec.combine == "product":
        rows: Iterable[tuple[Any, ...]] = itertools.product(*(axes[n] for n in names))
    else:
        size = max((len(v) for v in axes.values()), default=1)
        rows = zip(*((v * size if len(v) == 1 else v) for v in (axes[n] for n in names)),
                   strict=True)
    for row in rows:
        yield dict(zip(names, row, strict=True))


def _index_of(spec: SweepSpec, axis: str, value: Any) -> int:
    return spec.axes[axis].index(value) if axis in spec.axes else 0


def expand_cases(spec: SweepSpec) -> list[Case]:
    """Every case of the sweep, in a fixed order (duplicates merged).

    Raises
    ------
    ValidationError
        When a combination is not a valid scenario; the message names the axis values.
    """
    if "cases" in spec._cache:
        return list(spec._cache["cases"])
    base = spec.base.to_dict()
    drops = range(spec.users.drops) if spec.users is not None else [None]
    cases: dict[str, Case] = {}
    for combo in _combinations(spec):
        for drop in drops:
            data = json.loads(json.dumps(base))
            params: dict[str, Any] = {}
            if spec.users is not None:
                count = combo["n_users"]
                pts = spec.users.positions(count, drop)  # type: ignore[arg-type]
                data["users"] = [
                    {"position": [float(x), float(y)], "weight": spec.users.weight,
                     "power": spec.users.power} for x, y in pts
                ]
            for axis, value in combo.items():
                params[axis] = list(value) if isinstance(value, tuple) else value
                if axis in SCALAR_AXES and axis != "power":
                    path = SCALAR_AXES[axis][0]
                    target = data
                    for key in path[:-1]:
                        target = target.setdefault(key, {})
                    target[path[-1]] = value
                elif axis == "power":
                    for user in data["users"]:
                        user["power"] = value
                elif axis in POINT_AXES:
                    data["uav"][POINT_AXES[axis][1]] = list(value)
                elif axis == "weights":
                    for user, weight in zip(data["users"], value, strict=True):
                        user["weight"] = weight
            seed = spec.users.seed if spec.users is not None else None
            if spec.users is not None:
                params["drop_index"] = drop
                params["seed"] = seed
            try:
                scenario = Scenario.from_dict(data)
            except ValidationError as err:
                axis = _FIELD_TO_AXIS.get(err.field)
                where = ", ".join(f"{k} = {v}" for k, v in params.items() if k != "seed")
                if axis in combo:
                    name = f"axes.{axis}[{_index_of(spec, axis, combo[axis])}]"
                    rule = f"{err.rule} (in the case {where})"
                else:
                    name, rule = f"base.{err.field}", f"{err.rule} (in the case {where})"
                raise _err(name, rule, err.value, spec.source) from None
            cid = case_id_of(scenario, seed, drop)
            cases.setdefault(cid, Case(cid, scenario, params, seed, drop))
    spec._cache["cases"] = tuple(cases.values())
    return list(cases.values())


# --------------------------------------------------------------------------- trajectories


def encode_trajectory(times: np.ndarray, waypoints: np.ndarray) -> bytes:
    """Compress ``[times; x; y]`` (shape (3, n)) as zlib of its float64 LE bytes (exact)."""
    data = np.vstack([np.asarray(times, dtype=float), np.asarray(waypoints, dtype=float).T])
    return zlib.compress(np.ascontiguousarray(data, dtype="<f8").tobytes(), 6)


def decode_trajectory(blob: bytes, n_points: int) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`encode_trajectory`: ``(times, waypoints)``."""
    data = np.frombuffer(zlib.decompress(blob), dtype="<f8").reshape(3, n_points)
    return data[0].copy(), data[1:].T.copy()


# --------------------------------------------------------------------------- workers

_LOCAL = threading.local()
_SOLVER_CACHE_SIZE = 8


def _direct_solver(scenario: Scenario, options: Mapping[str, Any]) -> Any:
    """A cached :class:`~uavap.solvers.nlp.DirectSolver` for this structure, N and options."""
    from uavap.solvers.baselines import default_n_intervals
    from uavap.solvers.nlp import DirectSolver
    from uavap.solvers.nlp import structure_key as _structure_key

    cache: dict[Any, Any] = getattr(_LOCAL, "solvers", None) or {}
    _LOCAL.solvers = cache
    n = options.get("n_intervals") or default_n_intervals(scenario)
    opts = {k: v for k, v in options.items() if k != "init"}
    key = (_structure_key(scenario), n, canonical_json(opts))
    if key not in cache:
        if len(cache) >= _SOLVER_CACHE_SIZE:
            cache.pop(next(iter(cache)))
        cache[key] = DirectSolver(scenario, n, options=opts)
    return cache[key]


def _solve_item(item: Mapping[str, Any], init: Any) -> Any:
    """Solve one (case, method); nlp goes through a reusable DirectSolver."""
    from uavap.solvers import solve
    from uavap.solvers.base import finish

    scenario = Scenario.from_dict(item["scenario"])
    method, options = item["method"], dict(item["options"])
    if method != "nlp":
        return solve(scenario, method, options)
    solver = _direct_solver(scenario, options)
    started = time.perf_counter()
    result = solver.solve(scenario, init=init if init is not None else options.get("init"))
    return finish(result, time.perf_counter() - started)


def _row_of(item: Mapping[str, Any], result: Any, wall: float) -> dict[str, Any]:
    traj = result.trajectory
    gap = result.gap
    stats = jsonable(result.stats)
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
    from uavap.model.trajectory import Trajectory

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


def _parent_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover - pid reused by another user's process
        return False
    return True


def _watch_parent(pid: int, period: float) -> None:
    while True:
        time.sleep(period)
        if not _parent_alive(pid):
            os._exit(1)


def _worker_init(parent: int | None = None, period: float = 1.0) -> None:
    """Pool worker set-up: Ctrl-C goes to the parent only; exit when the parent is gone.

    A parent killed with SIGKILL cannot shut its pool down, and a pool worker waiting for
    work would wait for ever; a daemon thread checks every ``period`` seconds that
    ``parent`` still exists and ends the worker otherwise.
    """
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if parent is not None:
        threading.Thread(target=_watch_parent, args=(parent, period), daemon=True,
                         name="uavap-parent-watch").start()


# --------------------------------------------------------------------------- the store

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS results (
    id INTEGER PRIMARY KEY,
    case_id TEXT NOT NULL,
    method TEXT NOT NULL,
    config_hash TEXT NOT NULL,
    params TEXT NOT NULL,
    scenario TEXT NOT NULL,
    options TEXT NOT NULL,
    horizon REAL NOT NULL,
    max_speed REAL NOT NULL,
    altitude REAL NOT NULL,
    path_loss_exponent REAL NOT NULL,
    noise_power REAL NOT NULL,
    n_users INTEGER NOT NULL,
    seed INTEGER,
    drop_index INTEGER,
    status TEXT NOT NULL,
    success INTEGER NOT NULL,
    message TEXT NOT NULL,
    throughput REAL,
    upper_bound REAL,
    gap REAL,
    wall_time_s REAL,
    stats TEXT NOT NULL,
    n_points INTEGER,
    trajectory BLOB,
    error TEXT,
    finished_at REAL NOT NULL,
    UNIQUE (case_id, method)
);
"""

_ROW_COLUMNS = (
    "case_id", "method", "config_hash", "params", "scenario", "options", "horizon",
    "max_speed", "altitude", "path_loss_exponent", "noise_power", "n_users", "seed",
    "drop_index", "status", "success", "message", "throughput", "upper_bound", "gap",
    "wall_time_s", "stats", "n_points", "trajectory", "error", "finished_at",
)
#: Columns of an export (``params`` flattened into one column per axis before them).
EXPORT_COLUMNS = (
    "case_id", "method", "horizon", "max_speed", "altitude", "path_loss_exponent",
    "noise_power", "n_users", "seed", "drop_index", "status", "success", "throughput",
    "upper_bound", "gap", "wall_time_s", "iterations", "message", "params",
)


class SweepStore:
    """The SQLite result store: one row per (case, method), WAL mode, fsync on commit.

    Parameters
    ----------
    path : str or PathLike
        The database file (created with its schema when missing).
    readonly : bool
        Open an existing store for reading only.

    Notes
    -----
    Each :meth:`add` is one transaction, so a crash loses at most the results not yet
    committed; ``UNIQUE(case_id, method)`` keeps every pair at most once.
    """

    def __init__(self, path: str | os.PathLike[str], *, readonly: bool = False) -> None:
        self.path = Path(path)
        if readonly:
            if not self.path.exists():
                raise SweepError(f"{self.path}: no such sweep store")
            self.conn = sqlite3.connect(f"file:{self.path}?mode=ro", uri=True, timeout=30)
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.conn = sqlite3.connect(self.path, timeout=30)
        try:
            if not readonly:
                self.conn.execute("PRAGMA journal_mode=WAL")
                self.conn.execute("PRAGMA synchronous=FULL")
                with self.conn:
                    self.conn.executescript(_SCHEMA)
                    self.conn.execute("INSERT OR IGNORE INTO meta VALUES ('format', ?)",
                                      (FORMAT,))
            fmt = self.conn.execute("SELECT value FROM meta WHERE key = 'format'").fetchone()
        except sqlite3.DatabaseError as err:
            self.conn.close()
            raise SweepError(f"{self.path}: not a uavap sweep store ({err})") from None
        if fmt is None or fmt[0] != FORMAT:
            self.conn.close()
            raise SweepError(f"{self.path}: not a uavap sweep store (format {fmt})")

    def close(self) -> None:
        """Close the connection."""
        self.conn.close()

    def __enter__(self) -> SweepStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def set_meta(self, key: str, value: str) -> None:
        """Record a metadata value (e.g. the last sweep spec)."""
        with self.conn:
            self.conn.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, value))

    def keys(self) -> dict[tuple[str, str], tuple[str, bool]]:
        """``(case_id, method) -> (config_hash, success)`` of every stored row."""
        cur = self.conn.execute("SELECT case_id, method, config_hash, success FROM results")
        return {(c, m): (h, bool(s)) for c, m, h, s in cur}

    def add(self, rows: Sequence[Mapping[str, Any]]) -> None:
        """Commit ``rows`` (full row dicts) in one transaction; a re-solved pair is replaced."""
        marks = ", ".join("?" for _ in _ROW_COLUMNS)
        sql = f"INSERT OR REPLACE INTO results ({', '.join(_ROW_COLUMNS)}) VALUES ({marks})"
        with self.conn:
            self.conn.executemany(sql, [tuple(r[c] for c in _ROW_COLUMNS) for r in rows])

    def trajectory(self, case_id: str, method: str) -> tuple[np.ndarray, np.ndarray] | None:
        """The stored plan ``(times, waypoints)`` of a pair, or None."""
        row = self.conn.execute(
            "SELECT trajectory, n_points FROM results WHERE case_id = ? AND method = ?",
            (case_id, method)).fetchone()
        if row is None or row[0] is None:
            return None
        return decode_trajectory(row[0], row[1])

    def records(self, keys: Iterable[tuple[str, str]] | None = None) -> list[dict[str, Any]]:
        """Stored rows as dicts (trajectory and stats decoded lazily: blobs are kept)."""
        cur = self.conn.execute("SELECT * FROM results ORDER BY id")
        names = [d[0] for d in cur.description]
        rows = [dict(zip(names, r, strict=True)) for r in cur]
        if keys is not None:
            wanted = set(keys)
            rows = [r for r in rows if (r["case_id"], r["method"]) in wanted]
        return rows

    def delete(self, keys: Iterable[tuple[str, str]]) -> int:
        """Delete the given pairs; return how many rows went."""
        with self.conn:
            cur = self.conn.executemany(
                "DELETE FROM results WHERE case_id = ? AND method = ?", list(keys))
        return cur.rowcount


# --------------------------------------------------------------------------- planning


@dataclass
class SweepPlan:
    """What a run of the sweep on a store has to do.

    Attributes
    ----------
    cases : list of Case
    expected : dict
        ``(case_id, method) -> config_hash`` of every pair of the sweep.
    done, failed : set
        Pairs stored with the current configuration (``failed``: not a success).
    todo : list
        Pairs to solve, in case order.
    outdated : set
        Pairs stored with other method options; re-solved (replaced) by a run.
    stale : set
        Stored pairs that no longer belong to the sweep (kept unless pruned).
    """

    cases: list[Case]
    expected: dict[tuple[str, str], str]
    done: set[tuple[str, str]]
    failed: set[tuple[str, str]]
    todo: list[tuple[str, str]]
    outdated: set[tuple[str, str]]
    stale: set[tuple[str, str]]


def plan_sweep(spec: SweepSpec, store: SweepStore, *, retry_failed: bool = False) -> SweepPlan:
    """Compare the sweep with the store: what is done, failed, to do, outdated or stale."""
    cases = expand_cases(spec)
    expected = {(c.case_id, m.name): m.config_hash for c in cases for m in spec.methods}
    stored = store.keys()
    done, failed, outdated = set(), set(), set()
    for key, config in expected.items():
        if key in stored:
            stored_config, success = stored[key]
            if stored_config != config:
                outdated.add(key)
            else:
                done.add(key)
                if not success:
                    failed.add(key)
    todo_set = {k for k in expected if k not in done or (retry_failed and k in failed)}
    todo = [k for k in expected if k in todo_set]
    stale = set(stored) - set(expected)
    return SweepPlan(cases, expected, done - todo_set, failed - todo_set, todo, outdated,
                     stale)


def _stored_init(key: tuple[str, str], plan: SweepPlan,
                 store: SweepStore) -> dict[str, Any] | None:
    """The stored plan of a solved, successful pair (a warm start), else None."""
    if key not in plan.done or key in plan.failed:
        return None
    stored = store.trajectory(*key)
    if stored is None:
        return None
    return {"times": stored[0].tolist(), "waypoints": stored[1].tolist()}


def _units(spec: SweepSpec, plan: SweepPlan, store: SweepStore) -> list[dict[str, Any]]:
    """Group the pairs to solve into units (the smallest pieces of work a task holds).

    Without continuation a unit is one case with all its unsolved methods (they share the
    upper bound, computed once per process). With continuation a unit is a piece of a
    horizon chain (cases equal but for the horizon, in increasing horizon, at most
    ``chain_length`` of them), again with all unsolved methods; each continuation item
    names its chain predecessor (``prev``), and carries the predecessor's stored plan
    (``init``) when that one was solved by an earlier run, so a resumed chain starts
    exactly as an uninterrupted run would.
    """
    todo = set(plan.todo)
    continuing = any(m.continuation for m in spec.methods)
    groups: dict[str, list[Case]] = {}
    for case in plan.cases:
        groups.setdefault(case.chain_key if continuing else case.case_id, []).append(case)
    units: list[dict[str, Any]] = []
    for chain in groups.values():
        chain.sort(key=lambda c: c.scenario.horizon)
        size = spec.chain_length or len(chain)
        for start in range(0, len(chain), size):
            piece = chain[start:start + size]
            items = []
            for index, case in enumerate(piece):
                for method in spec.methods:
                    if (case.case_id, method.name) not in todo:
                        continue
                    item = {"case_id": case.case_id, "method": method.name,
                            "config_hash": method.config_hash, "scenario": case.scenario_dict,
                            "options": method.options, "continuation": method.continuation}
                    if method.continuation and index > 0:
                        prev = (piece[index - 1].case_id, method.name)
                        item["prev"] = prev[0]
                        if prev not in todo:
                            item["init"] = _stored_init(prev, plan, store)
                    items.append(item)
            if items:
                units.append({"items": items, "cost": len(items)})
    return units


# --------------------------------------------------------------------------- progress


class Progress:
    """A tqdm bar with rate and ETA on a terminal, periodic plain lines otherwise."""

    def __init__(self, total: int, *, stream: TextIO | None = None, interval: float = 10.0,
                 enabled: bool = True) -> None:
        self.total = total
        self.done = 0
        self.failed = 0
        self.stream = stream if stream is not None else sys.stderr
        self.interval = interval
        self.enabled = enabled
        self.started = time.perf_counter()
        self.last = self.started
        self.bar: Any = None
        if enabled and total and getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="case", file=self.stream, dynamic_ncols=True,
                            smoothing=0.1)

    def update(self, n: int, failed: int = 0) -> None:
        """Count ``n`` more finished pairs (``failed`` of them not a success)."""
        self.done += n
        self.failed += failed
        if self.bar is not None:
            self.bar.update(n)
            if self.failed:
                self.bar.set_postfix(failed=self.failed)
            return
        now = time.perf_counter()
        if self.enabled and (now - self.last >= self.interval or self.done == self.total):
            self.last = now
            self.stream.write(self.line() + "\n")
            self.stream.flush()

    def line(self) -> str:
        """``done/total (pct), failed, rate, ETA`` as one plain line."""
        elapsed = time.perf_counter() - self.started
        rate = self.done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        pct = 100.0 * self.done / self.total if self.total else 100.0
        eta_text = f"{eta:.0f} s" if math.isfinite(eta) else "?"
        return (f"sweep: {self.done}/{self.total} ({pct:.0f} %), {self.failed} failed, "
                f"{rate:.2f} cases/s, elapsed {elapsed:.0f} s, ETA {eta_text}")

    def close(self) -> None:
        """Close the bar."""
        if self.bar is not None:
            self.bar.close()


# --------------------------------------------------------------------------- executors


def default_workers() -> int:
    """The number of cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def configure_dask() -> None:
    """Import distributed and stop nannies from setting ``MALLOC_TRIM_THRESHOLD_``.

    Dask's default ``distributed.nanny.pre-spawn-environ`` sets it to 65536 for every
    worker, which disables glibc's dynamic mmap threshold and slows CasADi by 25-35 %.
    This affects workers spawned by this process (e.g. a ``LocalCluster``); workers of a
    running cluster keep the environment they were started with (see ``docs/sweeps.md``).
    """
    import dask
    import distributed  # noqa: F401  (registers distributed's config defaults)

    dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None})
    # A nanny started earlier in this process leaks the variable into os.environ.
    if os.environ.get("MALLOC_TRIM_THRESHOLD_") == "65536":
        del os.environ["MALLOC_TRIM_THRESHOLD_"]


def _terminate(pool: cf.ProcessPoolExecutor) -> None:
    """Shut ``pool`` down now: cancel what is queued, terminate the workers."""
    processes = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        with contextlib.suppress(Exception):
            process.terminate()
    for process in processes:
        with contextlib.suppress(Exception):
            process.join(5)


def _ready(_: int) -> int:
    """A no-op task: the worker is up."""
    return os.getpid()


def _worker_trim_threshold() -> str | None:
    return os.environ.get("MALLOC_TRIM_THRESHOLD_")


@contextlib.contextmanager
def open_executor(workers: int | None = None, scheduler: str | None = None,
                  log: Callable[[str], None] | None = None) -> Iterator[tuple[Any, int]]:
    """Yield ``(executor, slots)``: a process pool, or a Dask cluster's executor.

    Parameters
    ----------
    workers : int, optional
        Pool size (default: every core). Ignored with ``scheduler``.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``).
    log : callable, optional
        Receives warnings (e.g. workers started with ``MALLOC_TRIM_THRESHOLD_``).
    """
    if scheduler is None:
        import multiprocessing

        n = workers or default_workers()
        method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() \
            else "spawn"
        ctx = multiprocessing.get_context(method)
        if method == "forkserver":
            ctx.set_forkserver_preload(["uavap.sweeps", "uavap.solvers"])
        pool = cf.ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_worker_init,
                                      initargs=(os.getpid(),))
        try:
            # Start the workers now (forkserver start-up and imports), not inside the first
            # batches: start-up is a one-time cost, reported apart from the per-case cost.
            list(pool.map(_ready, range(n)))
            yield pool, n
        except BaseException:
            _terminate(pool)  # Ctrl-C or an error: do not wait for the batches in flight
            raise
        else:
            pool.shutdown(wait=True)
        return
    try:
        configure_dask()
        from distributed import Client
    except ImportError:
        raise SweepError("--scheduler needs dask.distributed: pip install 'uavap[sweep]'") \
            from None
    try:
        client = Client(scheduler, timeout=30)
    except OSError as err:
        raise SweepError(f"cannot connect to the Dask scheduler {scheduler}: {err}") from None
    try:
        info = client.scheduler_info(n_workers=-1)["workers"]
        slots = max(1, sum(int(w.get("nthreads", 1)) for w in info.values()))
        trims = {v for v in client.run(_worker_trim_threshold).values() if v is not None}
        if trims and log is not None:
            log(f"warning: Dask workers run with MALLOC_TRIM_THRESHOLD_={', '.join(trims)}, "
                "which slows CasADi by 25-35 %; start the workers with "
                "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_ set to null "
                "(see docs/sweeps.md)")
        executor = client.get_executor(pure=False)
        yield executor, slots
    finally:
        client.close()


# --------------------------------------------------------------------------- the runner


@dataclass
class SweepReport:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    total : int
        Pairs in the sweep.
    skipped : int
        Pairs already stored with the current configuration.
    solved : int
        Pairs solved and committed by this run.
    failed : int
        Pairs of the sweep stored as not a success (after this run).
    stale, outdated : int
        See :class:`SweepPlan`.
    wall_time_s : float
        Wall time of the run, pool start-up included.
    case_time_s : float
        Sum of the per-case solve times (worker side).
    startup_s : float
        Time until the executor was ready.
    interrupted : bool
    lost : int
        Pairs of tasks that failed as a whole (not stored; a re-run retries them).
    """

    total: int
    skipped: int
    solved: int = 0
    failed: int = 0
    stale: int = 0
    outdated: int = 0
    wall_time_s: float = 0.0
    case_time_s: float = 0.0
    startup_s: float = 0.0
    interrupted: bool = False
    lost: int = 0
    stale_keys: list[tuple[str, str]] = field(default_factory=list, repr=False)


def _full_row(row: Mapping[str, Any], case: Case, options: Mapping[str, Any]) -> dict[str, Any]:
    sc = case.scenario
    return {
        **row,
        "params": canonical_json(case.params),
        "scenario": canonical_json(case.scenario_dict),
        "options": canonical_json(options),
        "horizon": sc.horizon, "max_speed": sc.uav.max_speed, "altitude": sc.uav.altitude,
        "path_loss_exponent": sc.channel.path_loss_exponent,
        "noise_power": sc.channel.noise_power, "n_users": sc.n_users,
        "seed": case.seed, "drop_index": case.drop, "success": int(bool(row["success"])),
        "finished_at": time.time(),
    }


def _next_batch(queue: list[dict[str, Any]], per_case: float | None, target: float,
                in_flight_cap: int) -> list[dict[str, Any]]:
    """Pop units worth about ``target`` seconds (one unit while the cost is unknown)."""
    if per_case is None or per_case <= 0:
        return [queue.pop()]
    remaining = sum(u["cost"] for u in queue) * per_case
    budget = min(target, max(per_case, remaining / max(1, in_flight_cap)))
    batch = [queue.pop()]
    cost = batch[0]["cost"] * per_case
    while queue and cost + queue[-1]["cost"] * per_case <= budget:
        unit = queue.pop()
        batch.append(unit)
        cost += unit["cost"] * per_case
    return batch


def run_sweep(
    spec: SweepSpec,
    store: SweepStore,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    executor: Any = None,
    slots: int | None = None,
    retry_failed: bool = False,
    progress: bool = True,
    stream: TextIO | None = None,
    progress_interval: float = 10.0,
) -> SweepReport:
    """Solve every pair of the sweep missing from the store, committing results as they come.

    Parameters
    ----------
    spec : SweepSpec
    store : SweepStore
        Opened for writing; only this (parent) process writes to it.
    workers : int, optional
        Local pool size (default: every core).
    scheduler : str, optional
        A Dask scheduler address; tasks then run on that cluster.
    executor : concurrent.futures.Executor, optional
        Use this executor instead (``slots`` tasks at a time).
    retry_failed : bool
        Re-solve pairs stored as failures.
    progress : bool
        Show a progress bar (terminal) or periodic lines.
    stream : file, optional
        Where progress and notes go (default stderr).

    Returns
    -------
    SweepReport
    """
    out = stream if stream is not None else sys.stderr
    started = time.perf_counter()
    plan = plan_sweep(spec, store, retry_failed=retry_failed)
    store.set_meta("spec", canonical_json({"name": spec.name, "source": spec.source,
                                           "spec": spec.raw}))
    report = SweepReport(total=len(plan.expected), skipped=len(plan.done),
                         stale=len(plan.stale), outdated=len(plan.outdated),
                         stale_keys=sorted(plan.stale))
    units = _units(spec, plan, store)
    by_id = {c.case_id: c for c in plan.cases}
    options = {m.name: m.options for m in spec.methods}
    n_failed = len(plan.failed)
    if not units:
        report.failed = n_failed
        report.wall_time_s = time.perf_counter() - started
        return report
    # Longest chains first (they bound the makespan); pop() takes from the end.
    queue = sorted(units, key=lambda u: u["cost"])
    bar = Progress(sum(u["cost"] for u in units), stream=out, interval=progress_interval,
                   enabled=progress)
    context = (contextlib.nullcontext((executor, slots or default_workers()))
               if executor is not None else open_executor(workers, scheduler, log=bar_log(out)))
    per_case: float | None = None
    observed = [0.0, 0]
    try:
        with context as (pool, n_slots):
            report.startup_s = time.perf_counter() - started
            cap = 2 * n_slots
            pending: dict[cf.Future, list[dict[str, Any]]] = {}
            try:
                while queue or pending:
                    while queue and len(pending) < cap:
                        batch = _next_batch(queue, per_case, spec.batch_seconds, cap)
                        future = pool.submit(run_batch, batch)
                        pending[future] = batch
                    finished, _ = cf.wait(list(pending), timeout=progress_interval,
                                          return_when=cf.FIRST_COMPLETED)
                    for future in finished:
                        batch = pending.pop(future)
                        try:
                            rows = future.result()
                        except BrokenProcessPool:
                            raise
                        except Exception as err:  # e.g. a Dask worker lost for good
                            lost = sum(u["cost"] for u in batch)
                            report.lost += lost
                            bar.update(0)
                            out.write(f"warning: a task of {lost} results failed "
                                      f"({type(err).__name__}: {err}); re-run to retry them\n")
                            continue
                        store.add([_full_row(r, by_id[r["case_id"]], options[r["method"]])
                                   for r in rows])
                        bad = sum(1 for r in rows if not r["success"])
                        n_failed += bad
                        report.solved += len(rows)
                        observed[0] += sum(r["wall_time_s"] or 0.0 for r in rows)
                        observed[1] += len(rows)
                        per_case = observed[0] / observed[1]
                        bar.update(len(rows), bad)
                    if not finished:
                        bar.update(0)
            except BaseException:
                for future in pending:
                    future.cancel()
                raise
    except KeyboardInterrupt:
        report.interrupted = True
    except BrokenProcessPool as err:
        raise SweepError(f"a worker process died ({err}); committed results are kept, "
                         "re-run to resume") from None
    finally:
        bar.close()
    report.case_time_s = observed[0]
    report.failed = n_failed
    report.wall_time_s = time.perf_counter() - started
    return report


def bar_log(stream: TextIO) -> Callable[[str], None]:
    """A logger writing one line to ``stream``."""
    def log(text: str) -> None:
        stream.write(text + "\n")
        stream.flush()

    return log


# --------------------------------------------------------------------------- status, export


def status_table(spec: SweepSpec, store: SweepStore) -> str:
    """Done / failed / remaining per method, plus outdated and stale pairs, as text."""
    plan = plan_sweep(spec, store)
    n_cases = len(plan.cases)
    lines = [f"sweep {spec.name}: {n_cases} cases x {len(spec.methods)} methods = "
             f"{len(plan.expected)} results ({store.path})",
             f"  {'method':<12}{'done':>8}{'failed':>8}{'remaining':>11}"]
    todo = set(plan.todo)
    for method in spec.methods:
        keys = [k for k in plan.expected if k[1] == method.name]
        done = sum(1 for k in keys if k in plan.done and k not in plan.failed)
        failed = sum(1 for k in keys if k in plan.failed)
        remaining = sum(1 for k in keys if k in todo)
        lines.append(f"  {method.name:<12}{done:>8}{failed:>8}{remaining:>11}")
    total_done = len(plan.done) - len(plan.failed)
    lines.append(f"  {'total':<12}{total_done:>8}{len(plan.failed):>8}{len(plan.todo):>11}")
    lines.extend(_stale_lines(plan.stale, plan.outdated))
    return "\n".join(lines)


def _stale_lines(stale: Iterable[tuple[str, str]], outdated: Iterable[tuple[str, str]],
                 show: int = 5) -> list[str]:
    lines = []
    stale, outdated = sorted(stale), sorted(outdated)
    if outdated:
        lines.append(f"{len(outdated)} stored results were solved with other method options; "
                     "a run re-solves them")
    if stale:
        lines.append(f"{len(stale)} stored results no longer belong to this sweep (kept; "
                     "--prune deletes them):")
        lines.extend(f"  {c} {m}" for c, m in stale[:show])
        if len(stale) > show:
            lines.append(f"  ... and {len(stale) - show} more")
    return lines


def export_rows(spec: SweepSpec | None, store: SweepStore) -> list[dict[str, Any]]:
    """Rows for an export: the sweep's pairs (every stored pair when ``spec`` is None)."""
    keys = None
    if spec is not None:
        plan = plan_sweep(spec, store)
        keys = plan.done
    rows = []
    for record in store.records(keys):
        params = json.loads(record["params"])
        stats = json.loads(record["stats"] or "{}")
        row = {c: record.get(c) for c in EXPORT_COLUMNS if c in record}
        row["success"] = bool(record["success"])
        row["iterations"] = stats.get("iterations")
        row["params"] = record["params"]
        for key, value in params.items():
            if key not in row:
                row[key] = json.dumps(value) if isinstance(value, list) else value
        rows.append(row)
    return rows


def export(spec: SweepSpec | None, store: SweepStore, path: str | os.PathLike[str]) -> int:
    """Write the results as CSV (``.csv``) or Parquet (``.parquet``) atomically.

    Returns
    -------
    int
        The number of rows written.

    Raises
    ------
    SweepError
        On another suffix, or Parquet without pyarrow.
    """
    target = Path(path)
    suffix = target.suffix.lower()
    if suffix not in (".csv", ".parquet"):
        raise SweepError(f"{target}: export to .csv or .parquet, not {suffix or 'no suffix'!r}")
    if suffix == ".parquet":
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise SweepError("Parquet export needs pyarrow: pip install 'uavap[parquet]' "
                             "(or export to .csv)") from None
    rows = export_rows(spec, store)
    columns = list(EXPORT_COLUMNS)
    for row in rows:
        columns.extend(k for k in row if k not in columns)
    if suffix == ".csv":
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        with atomic_path(target) as tmp:
            tmp.write_text(buffer.getvalue(), encoding="utf-8")
    else:
        table = pa.Table.from_pylist([{c: r.get(c) for c in columns} for r in rows])
        with atomic_path(target) as tmp:
            pq.write_table(table, tmp)
    return len(rows)


def default_store_path(sweep_path: str | os.PathLike[str]) -> Path:
    """``dir/SWEEP.toml`` -> ``SWEEP.sqlite`` in the current directory.

    Not next to the sweep file, which may be inside a source tree (the examples).
    """
    return Path(Path(sweep_path).stem + ".sqlite")


# --------------------------------------------------------------------------- summaries


def summary_records(store: SweepStore, x: str) -> list[dict[str, Any]]:
    """``{"method", x, "throughput", "gap", "success"}`` of every stored row with a value.

    ``x`` is a column (``horizon``, ``max_speed``, ``altitude``, ``path_loss_exponent``,
    ``noise_power``, ``n_users``) or a numeric axis in the rows' parameters.
    """
    records = store.records()
    out = []
    for record in records:
        if record["throughput"] is None:
            continue
        if x in PARAM_COLUMNS:
            value = record[x]
        else:
            params = json.loads(record["params"])
            if x not in params:
                raise SweepError(f"--x {x}: not a parameter of the store; use one of "
                                 f"{', '.join(PARAM_COLUMNS[:6])} or a swept axis")
            value = params[x]
        if not _is_number(value):
            raise SweepError(f"--x {x}: not a numeric parameter (got {value!r})")
        out.append({"method": record["method"], x: float(value),
                    "throughput": record["throughput"], "gap": record["gap"],
                    "success": bool(record["success"])})
    if not out:
        raise SweepError(f"{store.path}: no results to plot")
    return out


def summarise(records: Sequence[Mapping[str, Any]], x: str, y: str = "throughput",
              level: float = 0.95) -> dict[str, dict[str, np.ndarray]]:
    """Mean and ``level`` confidence interval of ``y`` per method and value of ``x``.

    The interval is Student's t over the rows (drops and any other axis) sharing the method
    and ``x``; with one row it collapses to the mean.

    Returns
    -------
    dict
        ``method -> {"x", "mean", "low", "high", "n"}`` (arrays sorted by x).
    """
    from scipy import stats as sps

    groups: dict[str, dict[float, list[float]]] = {}
    for r in records:
        if r.get(y) is None:
            continue
        groups.setdefault(r["method"], {}).setdefault(float(r[x]), []).append(float(r[y]))
    out = {}
    for method, by_x in groups.items():
        xs = np.array(sorted(by_x))
        mean, low, high, n = [], [], [], []
        for value in xs:
            v = np.array(by_x[value])
            m = float(v.mean())
            half = 0.0
            if v.size > 1:
                half = float(sps.t.ppf(0.5 + level / 2, v.size - 1) * v.std(ddof=1)
                             / math.sqrt(v.size))
            mean.append(m)
            low.append(m - half)
            high.append(m + half)
            n.append(v.size)
        out[method] = {"x": xs, "mean": np.array(mean), "low": np.array(low),
                       "high": np.array(high), "n": np.array(n)}
    return out


# --------------------------------------------------------------------------- command line


@contextlib.contextmanager
def _store_lock(store_path: Path) -> Iterator[None]:
    """One runner per store: an exclusive ``flock`` on ``STORE.lock`` (POSIX)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    store_path.parent.mkdir(parents=True, exist_ok=True)
    with open(store_path.with_name(store_path.name + ".lock"), "a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise SweepError(f"{store_path}: another uavap sweep is running on this store") \
                from None
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def cli_sweep(
    sweep_path: str | os.PathLike[str],
    *,
    store_path: str | os.PathLike[str] | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    status: bool = False,
    export_path: str | None = None,
    retry_failed: bool = False,
    prune: bool = False,
    progress: bool = True,
    out: TextIO | None = None,
    err: TextIO | None = None,
) -> int:
    """``uavap sweep``: run or resume a sweep, or report on it (``status``, ``export_path``).

    Returns
    -------
    int
        0 when every pair of the sweep is stored as a success, 1 when some failed or the run
        was interrupted. Bad input raises (:class:`SweepError`, ``ValidationError``).
    """
    out = out if out is not None else sys.stdout
    err = err if err is not None else sys.stderr
    spec = load_sweep(sweep_path)
    path = Path(store_path) if store_path is not None else default_store_path(sweep_path)
    if workers is not None and workers < 1:
        raise SweepError(f"--workers must be >= 1, got {workers}")
    if status or export_path:
        if not path.exists():
            if export_path:
                raise SweepError(f"{path}: no such sweep store (run the sweep first)")
            with SweepStore(":memory:") as empty:
                empty.path = path
                print(status_table(spec, empty), file=out)
            return 0
        with SweepStore(path, readonly=True) as store:
            if status:
                print(status_table(spec, store), file=out)
            if export_path:
                n = export(spec, store, export_path)
                print(f"exported {n} results to {export_path}", file=out)
        return 0
    with _store_lock(path), SweepStore(path) as store:
        if prune:
            stale = plan_sweep(spec, store).stale
            print(f"pruned {store.delete(stale)} stale results", file=out)
        report = run_sweep(spec, store, workers=workers, scheduler=scheduler,
                           retry_failed=retry_failed, progress=progress, stream=err)
    rate = report.solved / report.wall_time_s if report.wall_time_s > 0 else 0.0
    print(f"sweep {spec.name}: {report.total} results: {report.solved} solved now, "
          f"{report.skipped} already stored, {report.failed} failed (store {path})", file=out)
    if report.solved:
        print(f"wall time {report.wall_time_s:.1f} s ({rate:.1f} results/s)", file=out)
    for line in _stale_lines(report.stale_keys, ()):
        print(line, file=out)
    if report.lost:
        print(f"{report.lost} results were lost with failed tasks; re-run to retry them",
              file=out)
    if report.interrupted:
        print("interrupted: committed results are kept; re-run to resume", file=err)
        return 1
    return 1 if report.failed or report.lost else 0


def cli_sweep_plot(store_path: str | os.PathLike[str], x: str = "horizon",
                   out_path: str | os.PathLike[str] | None = None,
                   out: TextIO | None = None) -> Path:
    """``uavap sweep-plot``: throughput and gap against ``x``, mean and 95 % interval."""
    from uavap import plotting

    with SweepStore(store_path, readonly=True) as store:
        records = summary_records(store, x)
    has_gap = any(r["gap"] is not None for r in records)
    fig, axes = plotting.new_figure(1, 2 if has_gap else 1,
                                    figsize=(10.0 if has_gap else 5.5, 4.0))
    axes = np.atleast_1d(axes)
    plotting.plot_sweep(records, x, y="throughput", ax=axes[0])
    if has_gap:
        plotting.plot_sweep(records, x, y="gap", ax=axes[1])
    target = Path(out_path) if out_path is not None else Path(store_path).with_name(
        f"{Path(store_path).stem}-{x}.png")
    plotting.save_figure(fig, target)
    plotting.close(fig)
    print(f"figure {target}", file=out if out is not None else sys.stdout)
    return target


__all__ = [
    "AXES",
    "Case",
    "MethodSpec",
    "Progress",
    "SweepError",
    "SweepPlan",
    "SweepReport",
    "SweepSpec",
    "SweepStore",
    "UsersAxis",
    "case_id_of",
    "cli_sweep",
    "cli_sweep_plot",
    "configure_dask",
    "decode_trajectory",
    "default_store_path",
    "encode_trajectory",
    "expand_cases",
    "export",
    "load_sweep",
    "open_executor",
    "parse_sweep",
    "plan_sweep",
    "run_batch",
    "run_sweep",
    "status_table",
    "summarise",
    "summary_records",
]
