"""Cases: the axes a sweep may vary, random user drops, case ids and the expansion.

A *case* is one scenario of a sweep. Its id is a hash of the canonical JSON of the scenario
(without its name), the users seed and the drop index, so it depends only on what is
solved. :func:`build_cases` applies every combination of axis values to the base scenario;
:func:`expand_cases` returns the cases of a parsed :class:`~uavap.sweeps.spec.SweepSpec`.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from uavap.errors import ValidationError
from uavap.model.scenario import Scenario
from uavap.sweeps._checks import field_error
from uavap.util import jsonable, with_progress

if TYPE_CHECKING:  # (spec.py imports this module)
    from uavap.sweeps.spec import SweepSpec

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
#: Every axis name a sweep file may use (``objective``: kinds or ``[objective]`` tables).
AXES = (*SCALAR_AXES, *POINT_AXES, "weights", "objective", "users")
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


# --------------------------------------------------------------------------- canonical JSON


def canonical_json(value: Any) -> str:
    """JSON with sorted keys, no spaces and ``repr`` floats: equal data, equal text."""
    return json.dumps(jsonable(value), sort_keys=True, separators=(",", ":"), allow_nan=False)


def stable_hash(value: Any, length: int = 16) -> str:
    """The first ``length`` hex digits of the SHA-256 of :func:`canonical_json`."""
    return hashlib.sha256(canonical_json(value).encode("utf-8")).hexdigest()[:length]


# --------------------------------------------------------------------------- user drops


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


def _combinations(axes: Mapping[str, tuple[Any, ...]], users: UsersAxis | None,
                  combine: str) -> Iterator[dict[str, Any]]:
    """Every combination of axis values (``n_users`` included), as ``{axis: value}``."""
    values = dict(axes)
    if users is not None:
        values["n_users"] = users.counts
    names = list(values)
    if combine == "product":
        rows: Iterable[tuple[Any, ...]] = itertools.product(*(values[n] for n in names))
    else:
        size = max((len(v) for v in values.values()), default=1)
        rows = zip(*((v * size if len(v) == 1 else v) for v in (values[n] for n in names)),
                   strict=True)
    for row in rows:
        yield dict(zip(names, row, strict=True))


def _apply(data: dict[str, Any], combo: Mapping[str, Any]) -> dict[str, Any]:
    """Set the axis values of ``combo`` in the scenario structure ``data``; return params."""
    params: dict[str, Any] = {}
    for axis, value in combo.items():
        params[axis] = list(value) if isinstance(value, tuple) else value
        if axis in SCALAR_AXES and axis != "power":
            path = SCALAR_AXES[axis][0]
            target = data
            for key in path[:-1]:
                target = target.setdefault(key, {})
            target[path[-1]] = value
        elif axis == "power":
            # In physical units (a base with units = "si") the swept power is in watts.
            key = "power_w" if data.get("units") == "si" else "power"
            for user in data["users"]:
                user.pop("power_dbm", None)
                user[key] = value
        elif axis in POINT_AXES:
            data["uav"][POINT_AXES[axis][1]] = list(value)
        elif axis == "weights":
            for user, weight in zip(data["users"], value, strict=True):
                user["weight"] = weight
        elif axis == "objective":
            table = dict(value)
            params[axis] = table["kind"] if len(table) == 1 else table
            if table == {"kind": "weighted_sum"}:
                data.pop("objective", None)  # the paper's problem keeps its case ids
            else:
                data["objective"] = table
    return params


def build_cases(base: Scenario, axes: Mapping[str, tuple[Any, ...]], users: UsersAxis | None,
                combine: str, source: str = "") -> tuple[Case, ...]:
    """Every case of a sweep, in a fixed order (duplicates merged).

    Parameters
    ----------
    base : Scenario
        The scenario every case modifies.
    axes : mapping
        Axis name -> tuple of validated values, in file order (``users`` excluded).
    users : UsersAxis or None
        Random user drops (they replace the base scenario's users).
    combine : {"product", "zip"}
    source : str
        The sweep file's name, for error messages.

    Returns
    -------
    tuple of Case

    Raises
    ------
    ValidationError
        When a combination is not a valid scenario; the message names the axis values.
    """
    base_data = base.to_dict()
    drops = range(users.drops) if users is not None else [None]
    seed = users.seed if users is not None else None
    cases: dict[str, Case] = {}
    pairs = [(combo, drop) for combo in _combinations(axes, users, combine)
             for drop in drops]
    for combo, drop in with_progress(pairs, "sweep: building cases", unit="case"):
        data = json.loads(json.dumps(base_data))
        if users is not None:
            pts = users.positions(combo["n_users"], drop)  # type: ignore[arg-type]
            power_key = "power_w" if base.units == "si" else "power"  # watts in SI
            data["users"] = [
                {"position": [float(x), float(y)], "weight": users.weight,
                 power_key: users.power} for x, y in pts
            ]
        params = _apply(data, combo)
        if users is not None:
            params["drop_index"] = drop
            params["seed"] = seed
        try:
            scenario = Scenario.from_dict(data)
        except ValidationError as err:
            axis = _FIELD_TO_AXIS.get(err.field)
            where = ", ".join(f"{k} = {v}" for k, v in params.items() if k != "seed")
            if axis in combo:
                name = f"axes.{axis}[{axes[axis].index(combo[axis])}]"
            else:
                name = f"base.{err.field}"
            raise field_error(name, f"{err.rule} (in the case {where})", err.value,
                              source) from None
        cid = case_id_of(scenario, seed, drop)
        cases.setdefault(cid, Case(cid, scenario, params, seed, drop))
    return tuple(cases.values())


def expand_cases(spec: SweepSpec) -> list[Case]:
    """Every case of the sweep, in a fixed order (duplicates merged).

    The cases are built once, when the spec is parsed (:func:`~uavap.sweeps.parse_sweep`,
    which reports a combination that is not a valid scenario); this returns a new list of
    them.
    """
    return list(spec.cases)
