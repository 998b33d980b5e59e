"""The sweep file: parsing and validation into a :class:`SweepSpec` and its methods.

A *sweep file* (TOML or JSON, documented in ``docs/sweeps.md``) names a base scenario, the
axes to vary, how to combine them (``product`` or ``zip``), the methods to run and their
options. :func:`load_sweep` reads one, :func:`parse_sweep` validates the plain data (errors
name the field) and expands the cases once (:func:`~uavap.sweeps.cases.build_cases`), so
every combination is checked as a scenario before anything runs.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from uavap import __version__
from uavap.errors import FileFormatError, ValidationError
from uavap.io.scenarios import load_scenario, read_structured
from uavap.model.limits import MAX_USERS, check_memory
from uavap.model.objective import objective_from_dict
from uavap.model.scenario import Scenario
from uavap.solvers import get_method, options_type
from uavap.solvers import methods as known_methods
from uavap.solvers.base import parse_options
from uavap.sweeps._checks import field_error, is_number
from uavap.sweeps.cases import (
    AXES,
    POINT_AXES,
    SCALAR_AXES,
    Case,
    UsersAxis,
    build_cases,
    stable_hash,
)
from uavap.util import suggestion

TOP_KEYS = ("name", "description", "base", "axes", "combine", "methods", "options", "run")
RUN_KEYS = ("continuation", "chain_length", "batch_seconds")
USERS_KEYS = ("count", "drops", "area", "seed", "weight", "power")
#: Most cases a sweep may have (each is a scenario held in memory and a row per method).
MAX_CASES = 100_000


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

    Build it with :func:`parse_sweep` or :func:`load_sweep`, which expand the cases once.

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
    raw : dict
        The sweep file's plain data (recorded in the store).
    cases : tuple of Case
        Every case of the sweep (keyword only): :func:`~uavap.sweeps.cases.build_cases` of
        ``base``, ``axes``, ``users`` and ``combine``.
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
    cases: tuple[Case, ...] = field(kw_only=True, compare=False, repr=False)

    def method(self, name: str) -> MethodSpec:
        """The :class:`MethodSpec` called ``name``."""
        for spec in self.methods:
            if spec.name == name:
                return spec
        raise KeyError(name)


def _unknown(key: str, allowed: Sequence[str], where: str, source: str) -> ValidationError:
    tip = suggestion(key, allowed, listing="known")
    kind = "axis" if where == "axes" else "field"
    return field_error(f"{where}.{key}" if where else str(key), f"is not a known {kind}{tip}", key,
                       source)


def _int_field(value: Any, name: str, low: int, source: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise field_error(name, f"must be an integer >= {low}", value, source)
    return int(value)


def _nonempty_list(value: Any, name: str, source: str) -> list[Any]:
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence):
        raise field_error(name, "must be a list of values", value, source)
    if len(value) == 0:
        raise field_error(name, "must be a non-empty list", [], source)
    return list(value)


def _parse_axis(name: str, raw: Any, base: Scenario, source: str) -> tuple[Any, ...]:
    where = f"axes.{name}"
    values = _nonempty_list(raw, where, source)
    out: list[Any] = []
    for i, value in enumerate(values):
        label = f"{where}[{i}]"
        if name in SCALAR_AXES:
            if not is_number(value):
                raise field_error(label, "must be a finite number", value, source)
            rule = SCALAR_AXES[name][1]
            ok = value >= 2 if rule == ">= 2" else value > 0
            if not ok:
                raise field_error(label, f"must be {rule}", value, source)
            out.append(float(value))
        elif name in POINT_AXES:
            if (isinstance(value, (str, bytes)) or not isinstance(value, Sequence)
                    or len(value) != 2 or not all(is_number(v) for v in value)):
                raise field_error(label, "must be a point [x, y] of finite numbers", value, source)
            out.append((float(value[0]), float(value[1])))
        elif name == "objective":
            try:
                objective = objective_from_dict(value, label)
            except ValidationError as err:
                raise err.with_source(source) if source else err from None
            out.append(tuple(sorted(objective.to_dict().items())))
        else:  # weights
            if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or not value:
                raise field_error(label, "must be a non-empty list of per-user weights", value,
                                  source)
            if not all(is_number(v) and v >= 0 for v in value):
                raise field_error(label, "must hold finite numbers >= 0", value, source)
            if not any(v > 0 for v in value):
                raise field_error(label, "must not be all zero", value, source)
            out.append(tuple(float(v) for v in value))
    return tuple(out)


def _parse_users(raw: Any, base: Scenario, source: str) -> UsersAxis:
    where = "axes.users"
    if not isinstance(raw, Mapping):
        raise field_error(where, "must be a table {count = [...], drops = N, area = [[x0, y0], "
                          "[x1, y1]], seed = S}", raw, source)
    for key in raw:
        if key not in USERS_KEYS:
            raise _unknown(key, USERS_KEYS, where, source)
    if "count" not in raw:
        raise field_error(f"{where}.count", "is required (the number of users, or a list of them)",
                          None, source)
    counts_raw = raw["count"]
    counts_list = counts_raw if isinstance(counts_raw, list) else [counts_raw]
    if not counts_list:
        raise field_error(f"{where}.count", "must be a non-empty list", [], source)
    counts = tuple(_int_field(c, f"{where}.count", 1, source) for c in counts_list)
    for c in counts:
        if c > MAX_USERS:
            raise field_error(f"{where}.count", f"must be <= {MAX_USERS:,} (users per scenario)",
                              c, source)
    drops = _int_field(raw.get("drops", 1), f"{where}.drops", 1, source)
    if drops > MAX_CASES:
        raise field_error(f"{where}.drops", f"must be <= {MAX_CASES:,} (cases per sweep)", drops,
                          source)
    seed = _int_field(raw.get("seed", 0), f"{where}.seed", 0, source)
    if "area" in raw:
        area = raw["area"]
        if (not isinstance(area, Sequence) or len(area) != 2
                or not all(isinstance(p, Sequence) and len(p) == 2
                           and all(is_number(v) for v in p) for p in area)):
            raise field_error(f"{where}.area", "must be [[x_min, y_min], [x_max, y_max]]", area,
                              source)
        lo = (float(area[0][0]), float(area[0][1]))
        hi = (float(area[1][0]), float(area[1][1]))
        if hi[0] < lo[0] or hi[1] < lo[1]:
            raise field_error(f"{where}.area", "must have x_max >= x_min and y_max >= y_min", area,
                              source)
    else:
        pts = np.array([base.uav.start, base.uav.end])
        lo = (float(pts[:, 0].min()), float(pts[:, 1].min()))
        hi = (float(pts[:, 0].max()), float(pts[:, 1].max()))
    weight = raw.get("weight", 1.0)
    if not is_number(weight) or weight <= 0:
        raise field_error(f"{where}.weight", "must be a number > 0", weight, source)
    power = raw.get("power", 1.0)
    if not is_number(power) or power <= 0:
        raise field_error(f"{where}.power", "must be a number > 0", power, source)
    return UsersAxis(counts, drops, (lo, hi), seed, float(weight), float(power))


def _parse_methods(data: Mapping[str, Any], continuation: bool, chain_length: int,
                   source: str) -> tuple[MethodSpec, ...]:
    raw = data.get("methods", ["flyhover"])
    names = [raw] if isinstance(raw, str) else _nonempty_list(raw, "methods", source)
    options = data.get("options", {})
    if not isinstance(options, Mapping):
        raise field_error("options", "must be a table of method tables ([options.nlp] ...)",
                          options, source)
    known = known_methods()
    out = []
    for i, name in enumerate(names):
        if not isinstance(name, str) or name not in known:
            tip = suggestion(name, known, listing="known")
            raise field_error(f"methods[{i}]", f"is not a known method{tip}", name, source)
        if name in names[:i]:
            raise field_error(f"methods[{i}]", "appears twice", name, source)
    for key in options:
        if key not in names:
            raise field_error(f"options.{key}",
                              f"is not one of the sweep's methods ({', '.join(names)})", key,
                              source)
    for name in names:
        opts = options.get(name, {})
        if not isinstance(opts, Mapping):
            raise field_error(f"options.{name}", "must be a table", opts, source)
        opts = dict(opts)
        try:
            parse_options(options_type(name), opts, name)
        except ValidationError as err:
            field_name = err.field if err.field.startswith("options.") else f"options.{err.field}"
            field_name = field_name.replace("options.", f"options.{name}.", 1)
            raise field_error(field_name, err.rule, err.value, source) from None
        except TypeError as err:
            raise field_error(f"options.{name}", f"is invalid ({err})", opts, source) from None
        # Warm starts along the horizon need a prepared solver that takes an initial guess.
        entry = get_method(name)
        cont = continuation and entry.prepare is not None and "init" in {
            f.name for f in dataclasses.fields(entry.options_type)}
        # The version is part of the configuration: results of an older uavap are stale.
        config = {"method": name, "options": opts, "uavap": __version__}
        if cont:
            config["continuation"] = {"chain_length": chain_length}
        out.append(MethodSpec(name, opts, cont, stable_hash(config)))
    return tuple(out)


def _check_sweep_size(axes: Mapping[str, tuple[Any, ...]], users: UsersAxis | None,
                      combine: str, base: Scenario, source: str) -> None:
    """Refuse a sweep of more than :data:`MAX_CASES` cases, or one memory cannot hold.

    Counted from the axis lengths before any case is built (each case holds its scenario:
    ~2 KiB plus ~300 bytes per user).
    """
    lengths = [len(v) for v in axes.values()]
    if users is not None:
        lengths.append(len(users.counts))
    combos = math.prod(lengths) if combine == "product" else max(lengths, default=1)
    drops = users.drops if users is not None else 1
    n_cases = combos * drops
    if n_cases > MAX_CASES:
        raise field_error("axes", f"make {n_cases:,} cases; a sweep may have at most "
                          f"{MAX_CASES:,} (use fewer values or drops, or several sweeps)",
                          {k: len(v) for k, v in axes.items()}, source)
    per_case = max(users.counts) if users is not None else base.n_users
    try:
        check_memory(n_cases * (2048.0 + 300.0 * per_case), "axes", n_cases,
                     f"the {n_cases:,} cases of the sweep", "use fewer cases or users")
    except ValidationError as err:
        raise err.with_source(source) if source else err from None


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
        raise field_error("sweep", "must be a table", data, source)
    for key in data:
        if key not in TOP_KEYS:
            raise _unknown(key, TOP_KEYS, "", source)
    name = data.get("name", Path(source).stem if source else "sweep")
    if not isinstance(name, str):
        raise field_error("name", "must be a string", name, source)
    if "base" not in data:
        raise field_error("base", "is required (a scenario table or the path of a scenario file)",
                          None, source)
    base_raw = data["base"]
    if isinstance(base_raw, str):
        path = Path(base_raw)
        if not path.is_absolute() and root is not None:
            path = root / path
        try:
            base = load_scenario(path)
        except FileNotFoundError:
            raise field_error("base", "names a scenario file that does not exist", str(path),
                              source) from None
        except (ValidationError, FileFormatError) as err:
            raise field_error("base", f"is not a valid scenario file ({err})", str(path),
                              source) from None
    elif isinstance(base_raw, Mapping):
        try:
            base = Scenario.from_dict(base_raw)
        except ValidationError as err:
            raise field_error(f"base.{err.field}", err.rule, err.value, source) from None
    else:
        raise field_error("base", "must be a scenario table or a path", base_raw, source)

    axes_raw = data.get("axes", {})
    if not isinstance(axes_raw, Mapping):
        raise field_error("axes", "must be a table of axis = [values]", axes_raw, source)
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
            raise field_error(f"axes.weights[{i}]", f"must have one weight per user ({counts[0]}"
                              + (" for every users.count" if users else "") + ")", list(weights),
                              source)

    combine = data.get("combine", "product")
    if combine not in ("product", "zip"):
        raise field_error("combine", "must be 'product' or 'zip'", combine, source)
    lengths = {k: len(v) for k, v in axes.items()}
    if users is not None:
        lengths["users.count"] = len(users.counts)
    if combine == "zip":
        long = {k: n for k, n in lengths.items() if n > 1}
        if len(set(long.values())) > 1:
            detail = ", ".join(f"{k}: {n}" for k, n in long.items())
            raise field_error("combine",
                              f"'zip' needs axes of equal length (or length 1); got {detail}",
                              combine, source)

    run = data.get("run", {})
    if not isinstance(run, Mapping):
        raise field_error("run", "must be a table", run, source)
    for key in run:
        if key not in RUN_KEYS:
            raise _unknown(key, RUN_KEYS, "run", source)
    continuation = run.get("continuation", True)
    if not isinstance(continuation, bool):
        raise field_error("run.continuation", "must be true or false", continuation, source)
    chain_length = _int_field(run.get("chain_length", 0), "run.chain_length", 0, source)
    batch_seconds = run.get("batch_seconds", 1.0)
    if not is_number(batch_seconds) or batch_seconds < 0:
        raise field_error("run.batch_seconds", "must be a number >= 0", batch_seconds, source)
    methods = _parse_methods(data, continuation, chain_length, source)
    _check_sweep_size(axes, users, combine, base, source)
    # Expanding validates every combination (e.g. a horizon too short for a speed).
    cases = build_cases(base, axes, users, combine, source)
    return SweepSpec(name=name, base=base, axes=axes, users=users, combine=combine,
                     methods=methods, chain_length=chain_length,
                     batch_seconds=float(batch_seconds), source=source, raw=dict(data),
                     cases=cases)


def load_sweep(path: str | os.PathLike[str]) -> SweepSpec:
    """Read and validate a sweep file (TOML or JSON); ``base`` paths are relative to it."""
    file = Path(path)
    data = read_structured(file)
    return parse_sweep(data, source=str(file), root=file.parent)


