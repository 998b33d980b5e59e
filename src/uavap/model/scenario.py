"""Scenario: the ground users, the channel, the UAV and the horizon.

All classes are frozen dataclasses validated on construction; every error is a
:class:`uavap.errors.ValidationError` that names the field, the rule and the value.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from functools import cached_property
from typing import Any

import numpy as np

from uavap.errors import MISSING, ValidationError
from uavap.model.airspace import has_airspace
from uavap.model.constraints import IMPLIED_CONSTRAINTS, Constraint, constraint_from_dict
from uavap.model.energy import Propulsion, propulsion_from_dict
from uavap.model.energy_problems import EnergyBudget  # noqa: F401  (registers the energy kinds)
from uavap.model.fields import Point
from uavap.model.fields import number as _number
from uavap.model.fields import point as _point
from uavap.model.geodesic import shortest_admissible_length
from uavap.model.limits import check_scale
from uavap.model.objective import Objective, WeightedSumRate, objective_from_dict
from uavap.model.physical import (
    NORMALISED,
    PHYSICAL_CHANNEL_KEYS,
    PHYSICAL_USER_KEYS,
    SI,
    check_channel_table,
    db_to_linear,
    dbm_to_watts,
    noise_watts,
    physical_scenario_dict,
    prepare_scenario_data,
)
from uavap.util import suggestion


def _check_keys(data: Mapping[str, Any], allowed: Iterable[str], where: str,
                prefer: Sequence[str] = ()) -> None:
    """Reject unknown keys with a did-you-mean hint (from ``prefer`` first when one is close)."""
    if not isinstance(data, Mapping):
        raise ValidationError(where or "scenario", "must be a table/object", data)
    allowed = list(allowed)
    for key in data:
        if key not in allowed:
            hint = suggestion(key, prefer) if prefer else ""
            if not hint.startswith("; did you mean"):
                hint = suggestion(key, allowed, listing="allowed")
            raise ValidationError(
                f"{where}.{key}" if where else str(key), "is not a known field" + hint, data[key]
            )


def _require(data: Mapping[str, Any], key: str, where: str) -> Any:
    if key not in data:
        name = f"{where}.{key}" if where else key
        raise ValidationError(name, "is required but missing", MISSING)
    return data[key]


@dataclass(frozen=True)
class User:
    """A static ground user.

    Parameters
    ----------
    position : tuple of float
        Ground coordinates (x, y).
    weight : float
        Weight w_k >= 0 in the weighted sum-rate.
    power : float
        Transmit power P_k > 0 (in watts in physical units; derived from ``power_dbm`` when
        that is given).
    demand : float or None
        Data D_k > 0 to collect from this user (bits in the scenario's units: bit/Hz, i.e.
        bits per Hz of bandwidth, in physical units), for the objectives that need it
        (``capped_sum``, ``min_time``).
    power_dbm : float or None
        Transmit power in dBm (physical units only); sets ``power``.
    """

    position: Point
    weight: float = 1.0
    power: float = 1.0
    demand: float | None = None
    power_dbm: float | None = None

    def __post_init__(self) -> None:
        self._validate("user")

    def _validate(self, name: str) -> None:
        object.__setattr__(self, "position", _point(self.position, f"{name}.position"))
        weight = _number(self.weight, f"{name}.weight")
        if weight < 0:
            raise ValidationError(f"{name}.weight", "must be >= 0", weight)
        if self.power_dbm is not None:
            dbm = _number(self.power_dbm, f"{name}.power_dbm")
            object.__setattr__(self, "power_dbm", dbm)
            object.__setattr__(self, "power", dbm_to_watts(dbm))
        power = _number(self.power, f"{name}.power")
        if power <= 0:
            raise ValidationError(f"{name}.power", "must be > 0", power)
        object.__setattr__(self, "weight", weight)
        object.__setattr__(self, "power", power)
        if self.demand is not None:
            demand = _number(self.demand, f"{name}.demand")
            if demand <= 0:
                raise ValidationError(f"{name}.demand", "must be > 0", demand)
            object.__setattr__(self, "demand", demand)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], name: str = "user") -> User:
        """Build from ``{"position": [x, y], "weight": w, "power": p, "demand": d}``."""
        physical = isinstance(data, Mapping) and any(k in data for k in PHYSICAL_USER_KEYS)
        _check_keys(data, [*(f.name for f in fields(cls)), "power_w"], name,
                    prefer=() if physical else ("position", "weight", "power", "demand"))
        _require(data, "position", name)
        if "power_w" in data:  # physical units: the power in watts is the model's power
            if "power" in data or "power_dbm" in data:
                raise ValidationError(f"{name}.power_w", "mixes two ways of giving the power: "
                                      "give one of power, power_dbm, power_w", data["power_w"])
            data = {("power" if k == "power_w" else k): v for k, v in data.items()}
        try:
            return cls(**data)
        except ValidationError as err:
            raise ValidationError(err.field.replace("user", name, 1), err.rule, err.value) from None

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form, the same structure as in a scenario file."""
        out: dict[str, Any] = {"position": list(self.position), "weight": self.weight}
        if self.power_dbm is None:
            out["power"] = self.power
        else:
            out["power_dbm"] = self.power_dbm
        if self.demand is not None:
            out["demand"] = self.demand
        return out


@dataclass(frozen=True)
class Channel:
    """Path-loss channel shared by all users.

    Normalised (the paper's dimensionless numbers) unless any of the physical fields is
    given; then it is in physical units (:attr:`units` ``"si"``), ``noise_power`` is derived
    in watts and the SNR gain of user k is ``P_k beta0 / sigma^2`` (``uavap.model.physical``).

    Parameters
    ----------
    noise_power : float
        Noise power sigma^2 > 0 (watts in physical units, derived from the dBm fields).
    path_loss_exponent : float
        alpha >= 2 (the paper's model).
    bandwidth_hz : float or None
        Bandwidth B > 0 in Hz (physical units); with it, throughput is reported in bits.
    noise_dbm : float or None
        Noise power in dBm over the band (physical units).
    noise_dbm_per_hz : float or None
        Noise power spectral density in dBm/Hz (physical units, with ``bandwidth_hz``).
    reference_gain_db : float or None
        beta0: the channel power gain at the reference distance 1 m, in dB (physical units).
    """

    noise_power: float = 1.0
    path_loss_exponent: float = 2.0
    bandwidth_hz: float | None = None
    noise_dbm: float | None = None
    noise_dbm_per_hz: float | None = None
    reference_gain_db: float | None = None

    def __post_init__(self) -> None:
        for key in ("bandwidth_hz", "noise_dbm", "noise_dbm_per_hz", "reference_gain_db"):
            if getattr(self, key) is not None:
                object.__setattr__(self, key, _number(getattr(self, key), f"channel.{key}"))
        if self.bandwidth_hz is not None and self.bandwidth_hz <= 0:
            raise ValidationError("channel.bandwidth_hz", "must be > 0", self.bandwidth_hz)
        if self.units == SI:
            self._derive_noise()
        noise = _number(self.noise_power, "channel.noise_power")
        if noise <= 0:
            raise ValidationError("channel.noise_power", "must be > 0", noise)
        alpha = _number(self.path_loss_exponent, "channel.path_loss_exponent")
        if alpha < 2:
            raise ValidationError("channel.path_loss_exponent", "must be >= 2", alpha)
        object.__setattr__(self, "noise_power", noise)
        object.__setattr__(self, "path_loss_exponent", alpha)

    def _derive_noise(self) -> None:
        if self.noise_dbm is not None and self.noise_dbm_per_hz is not None:
            raise ValidationError("channel.noise_dbm_per_hz",
                                  "mixes two ways of giving the noise (channel.noise_dbm is "
                                  "given too): give one", self.noise_dbm_per_hz)
        if self.noise_dbm is None and self.noise_dbm_per_hz is None:
            raise ValidationError("channel.noise_dbm", "(or noise_dbm_per_hz with bandwidth_hz)"
                                  " is required in physical units", MISSING)
        if self.noise_dbm_per_hz is not None and self.bandwidth_hz is None:
            raise ValidationError("channel.bandwidth_hz", "is required with noise_dbm_per_hz",
                                  MISSING)
        if self.reference_gain_db is None:
            raise ValidationError("channel.reference_gain_db",
                                  "(beta0, the channel power gain at 1 m in dB, e.g. -60) is "
                                  "required in physical units", MISSING)
        object.__setattr__(self, "noise_power", noise_watts(
            self.noise_dbm, self.noise_dbm_per_hz, self.bandwidth_hz))

    @property
    def units(self) -> str:
        """``"si"`` when any physical field is given, else ``"normalised"``."""
        physical = (self.bandwidth_hz, self.noise_dbm, self.noise_dbm_per_hz,
                    self.reference_gain_db)
        return SI if any(v is not None for v in physical) else NORMALISED

    @property
    def reference_gain(self) -> float:
        """beta0 as a linear power ratio (1 in normalised units)."""
        return 1.0 if self.reference_gain_db is None else db_to_linear(self.reference_gain_db)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Channel:
        """Build from the ``[channel]`` table of a scenario file."""
        physical = isinstance(data, Mapping) and any(k in data for k in PHYSICAL_CHANNEL_KEYS)
        _check_keys(data, [f.name for f in fields(cls)], "channel",
                    prefer=() if physical else ("noise_power", "path_loss_exponent"))
        check_channel_table(data)
        return cls(**data)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form: the fields of the file's convention only."""
        if self.units == NORMALISED:
            return {"noise_power": self.noise_power,
                    "path_loss_exponent": self.path_loss_exponent}
        out: dict[str, Any] = {"path_loss_exponent": self.path_loss_exponent}
        for key in ("bandwidth_hz", "noise_dbm", "noise_dbm_per_hz", "reference_gain_db"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        return out


@dataclass(frozen=True)
class Uav:
    """The UAV: start and end points, constant altitude, maximum speed.

    Parameters
    ----------
    start, end : tuple of float
        Ground positions at t = 0 and t = T.
    altitude : float
        Constant altitude h > 0.
    max_speed : float
        Maximum speed V > 0.
    propulsion : Propulsion or mapping or None
        The propulsion power model (``[uav.propulsion]``, :mod:`uavap.model.energy`), or
        None (energy is not modelled). A mapping is parsed as that table. Needs a scenario
        in physical units.
    """

    start: Point
    end: Point
    altitude: float = 1.0
    max_speed: float = 1.0
    propulsion: Propulsion | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", _point(self.start, "uav.start"))
        object.__setattr__(self, "end", _point(self.end, "uav.end"))
        altitude = _number(self.altitude, "uav.altitude")
        if altitude <= 0:
            raise ValidationError("uav.altitude", "must be > 0", altitude)
        speed = _number(self.max_speed, "uav.max_speed")
        if speed <= 0:
            raise ValidationError("uav.max_speed", "must be > 0", speed)
        object.__setattr__(self, "altitude", altitude)
        object.__setattr__(self, "max_speed", speed)
        if self.propulsion is not None:
            object.__setattr__(self, "propulsion", propulsion_from_dict(self.propulsion))

    @property
    def travel_distance(self) -> float:
        """Straight-line distance from start to end."""
        return math.dist(self.start, self.end)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Uav:
        """Build from the ``[uav]`` table of a scenario file."""
        _check_keys(data, [f.name for f in fields(cls)], "uav")
        _require(data, "start", "uav")
        _require(data, "end", "uav")
        return cls(**data)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form."""
        out: dict[str, Any] = {
            "start": list(self.start),
            "end": list(self.end),
            "altitude": self.altitude,
            "max_speed": self.max_speed,
        }
        if self.propulsion is not None:
            out["propulsion"] = self.propulsion.to_dict()
        return out


@dataclass(frozen=True)
class Scenario:
    """A complete problem instance.

    Parameters
    ----------
    users : tuple of User
        At least one user; weights not all zero.
    channel : Channel
        Noise and path-loss exponent.
    uav : Uav
        Start, end, altitude and maximum speed.
    horizon : float
        Flight time T > 0 with ``max_speed * horizon >= |end - start|``.
    name : str
        Free-form label.
    objective : Objective
        What is maximised; default the paper's weighted sum (:class:`WeightedSumRate`).
    constraints : tuple of Constraint
        Constraints beyond the implied ones (fixed end points and the speed limit, see
        :attr:`all_constraints`), as listed in the file's ``[[constraints]]`` tables.

    Notes
    -----
    One UAV today; :attr:`uavs` is the tuple a fleet will fill (docs/develop.md).
    """

    users: tuple[User, ...]
    channel: Channel = field(default_factory=Channel)
    uav: Uav = field(default_factory=lambda: Uav((0.0, 0.0), (0.0, 0.0)))
    horizon: float = 1.0
    name: str = ""
    objective: Objective = field(default_factory=WeightedSumRate)
    constraints: tuple[Constraint, ...] = ()

    def __post_init__(self) -> None:
        users = self.users
        if isinstance(users, (User, Mapping)) or not isinstance(users, Iterable):
            raise ValidationError("users", "must be a list of users", users)
        users = tuple(users)
        if not users:
            raise ValidationError("users", "must contain at least one user", [])
        for index, user in enumerate(users):
            if not isinstance(user, User):
                raise ValidationError(f"users[{index}]", "must be a User", user)
        if all(user.weight == 0 for user in users):
            raise ValidationError("users[*].weight", "must not all be zero", 0.0)
        if not isinstance(self.channel, Channel):
            raise ValidationError("channel", "must be a Channel", self.channel)
        if self.channel.units == NORMALISED:
            for index, user in enumerate(users):
                if user.power_dbm is not None:
                    raise ValidationError(
                        f"users[{index}].power_dbm", "needs a channel in physical units "
                        "(channel.noise_dbm and channel.reference_gain_db)", user.power_dbm)
        if not isinstance(self.uav, Uav):
            raise ValidationError("uav", "must be a Uav", self.uav)
        if self.uav.propulsion is not None and self.channel.units != SI:
            raise ValidationError(
                "uav.propulsion", "needs a scenario in physical units (energy is in joules: "
                "positions and altitude in metres, horizon in seconds, max_speed in m/s; give "
                "channel.noise_dbm and channel.reference_gain_db, see docs/units.md), but the "
                "scenario is normalised", self.uav.propulsion.model)
        if self.uav.propulsion is not None:
            with np.errstate(over="ignore", invalid="ignore"):
                top = float(self.uav.propulsion.power(self.uav.max_speed))
            if not math.isfinite(top):
                raise ValidationError("uav.propulsion", "gives an infinite power at "
                                      "uav.max_speed: check the parameters and the speed",
                                      self.uav.propulsion.model)
        horizon = _number(self.horizon, "horizon")
        if horizon <= 0:
            raise ValidationError("horizon", "must be > 0", horizon)
        shortest = self.uav.travel_distance / self.uav.max_speed
        # A relative slack of 1e-12 keeps T = |end-start|/V itself feasible despite rounding.
        if horizon < shortest * (1 - 1e-12):
            raise ValidationError(
                "horizon",
                f"must be >= |end - start| / max_speed = {shortest:.6g} (the shortest feasible "
                "horizon)",
                horizon,
            )
        object.__setattr__(self, "users", users)
        object.__setattr__(self, "horizon", horizon)
        if not isinstance(self.name, str):
            raise ValidationError("name", "must be a string", self.name)
        if not isinstance(self.objective, Objective):
            raise ValidationError("objective", "must be an Objective", self.objective)
        constraints = self.constraints
        if isinstance(constraints, Constraint) or not isinstance(constraints, Iterable):
            raise ValidationError("constraints", "must be a list of constraints", constraints)
        constraints = tuple(constraints)
        for index, item in enumerate(constraints):
            if not isinstance(item, Constraint) or item.implied:
                raise ValidationError(f"constraints[{index}]",
                                      "must be a Constraint that is not implied", item)
        object.__setattr__(self, "constraints", constraints)
        check_scale(self)  # numbers the solvers' products keep finite (uavap.model.limits)
        self.objective.validate(self)
        for item in constraints:
            item.validate(self)
        if has_airspace(self):
            self._check_airspace_horizon()

    def _check_airspace_horizon(self) -> None:
        """Some plan must exist: the shortest admissible path start -> end fits in V T."""
        length = shortest_admissible_length(self)
        if not math.isfinite(length):
            raise ValidationError("constraints", "leave no admissible path from uav.start to "
                                  "uav.end (the zones and the area separate them)",
                                  [list(self.uav.start), list(self.uav.end)])
        if length > self.uav.max_speed * self.horizon * (1 + 1e-12):
            raise ValidationError(
                "horizon",
                f"must be >= {length / self.uav.max_speed:.6g} (the shortest admissible path "
                f"from start to end around the no-fly zones is {length:.6g} long, "
                f"max_speed {self.uav.max_speed:.6g}): the shortest feasible horizon",
                self.horizon)

    # Cached numpy views used by every evaluator; the dataclass is frozen so they never go stale.
    @cached_property
    def user_positions(self) -> np.ndarray:
        """User positions, shape (K, 2)."""
        out = np.array([u.position for u in self.users], dtype=float)
        out.flags.writeable = False
        return out

    @cached_property
    def weights(self) -> np.ndarray:
        """User weights, shape (K,)."""
        out = np.array([u.weight for u in self.users], dtype=float)
        out.flags.writeable = False
        return out

    @cached_property
    def demands(self) -> np.ndarray:
        """User demands D_k, shape (K,); NaN where a user has none."""
        out = np.array([np.nan if u.demand is None else u.demand for u in self.users])
        out.flags.writeable = False
        return out

    @cached_property
    def snr_gains(self) -> np.ndarray:
        """P_k beta0 / sigma^2 (beta0 = 1 in normalised units: P_k / sigma^2), shape (K,)."""
        powers = np.array([u.power for u in self.users], dtype=float)
        if self.channel.units == SI:
            powers = powers * self.channel.reference_gain
        out = powers / self.channel.noise_power
        out.flags.writeable = False
        return out

    @property
    def units(self) -> str:
        """``"si"`` (metres, seconds, dBm, see :mod:`uavap.model.physical`) or ``"normalised"``."""
        return self.channel.units

    @property
    def all_constraints(self) -> tuple[Constraint, ...]:
        """The implied constraints (fixed end points, speed limit) and :attr:`constraints`."""
        return (*IMPLIED_CONSTRAINTS, *self.constraints)

    @property
    def propulsion(self) -> Propulsion | None:
        """The UAV's propulsion power model (``[uav.propulsion]``), or None."""
        return self.uav.propulsion

    @property
    def uavs(self) -> tuple[Uav, ...]:
        """The UAVs of the scenario (one today; a fleet will hold several)."""
        return (self.uav,)

    @property
    def n_users(self) -> int:
        """Number of users K."""
        return len(self.users)

    @property
    def start(self) -> np.ndarray:
        """Start point as an array."""
        return np.asarray(self.uav.start, dtype=float)

    @property
    def end(self) -> np.ndarray:
        """End point as an array."""
        return np.asarray(self.uav.end, dtype=float)

    @property
    def min_horizon(self) -> float:
        """Shortest feasible horizon (the shortest admissible path over max_speed).

        ``|end - start| / max_speed`` without no-fly zones or an area.
        """
        if has_airspace(self):
            return shortest_admissible_length(self) / self.uav.max_speed
        return self.uav.travel_distance / self.uav.max_speed

    def _repr_html_(self) -> str:
        """Jupyter: the key numbers with units and the rate map (:mod:`uavap.display`)."""
        from uavap.display import scenario_html  # upward: figures load only when shown

        return scenario_html(self)

    def with_horizon(self, horizon: float) -> Scenario:
        """Return a copy with another horizon (validated)."""
        return replace(self, horizon=horizon)

    def with_objective(self, objective: Objective | Mapping[str, Any] | str) -> Scenario:
        """Return a copy with another objective (an Objective, a kind or an [objective] table)."""
        if not isinstance(objective, Objective):
            objective = objective_from_dict(objective)
        return replace(self, objective=objective)

    def with_weights(self, weights: Sequence[float]) -> Scenario:
        """Return a copy with new user weights (validated)."""
        weights = list(weights)
        if len(weights) != self.n_users:
            raise ValidationError("weights", f"must have {self.n_users} entries", len(weights))
        users = []
        for index, (user, weight) in enumerate(zip(self.users, weights, strict=True)):
            try:
                users.append(replace(user, weight=weight))
            except ValidationError as err:
                raise ValidationError(f"users[{index}].weight", err.rule, err.value) from None
        users = tuple(users)
        return replace(self, users=users)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Scenario:
        """Build from the plain-data structure of a scenario file.

        Parameters
        ----------
        data : mapping
            Keys ``units`` (optional: ``"si"`` or ``"normalised"``), ``name`` (optional),
            ``horizon``, ``uav``, ``channel`` (optional),
            ``users`` (a list of tables), ``objective`` (optional table) and
            ``constraints`` (optional list of tables), exactly as documented in
            ``docs/scenario-format.md``.

        Raises
        ------
        ValidationError
            On a missing, unknown or invalid field.
        """
        _check_keys(data, ["units", "name", "horizon", "uav", "channel", "users", "objective",
                           "constraints"], "")
        data = prepare_scenario_data(data)
        horizon = _require(data, "horizon", "")
        uav = Uav.from_dict(_require(data, "uav", ""))
        channel = Channel.from_dict(data.get("channel", {}))
        raw_users = _require(data, "users", "")
        if isinstance(raw_users, (str, bytes, Mapping)) or not isinstance(raw_users, Sequence):
            raise ValidationError("users", "must be a list of user tables", raw_users)
        users = tuple(User.from_dict(u, f"users[{i}]") for i, u in enumerate(raw_users))
        name = data.get("name", "")
        if not isinstance(name, str):
            raise ValidationError("name", "must be a string", name)
        objective = objective_from_dict(data.get("objective", {}), "objective")
        raw = data.get("constraints", [])
        if isinstance(raw, (str, bytes, Mapping)) or not isinstance(raw, Sequence):
            raise ValidationError("constraints", "must be a list of [[constraints]] tables", raw)
        constraints = tuple(constraint_from_dict(c, f"constraints[{i}]")
                            for i, c in enumerate(raw))
        return cls(users=users, channel=channel, uav=uav, horizon=horizon, name=name,
                   objective=objective, constraints=constraints)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form; ``Scenario.from_dict(s.to_dict()) == s``.

        The paper's problem has no ``objective`` or ``constraints`` key, so its form (and
        every hash of it, such as a sweep's case ids) is the one of a file without them.
        """
        out: dict[str, Any] = {
            "name": self.name,
            "horizon": self.horizon,
            "uav": self.uav.to_dict(),
            "channel": self.channel.to_dict(),
            "users": [u.to_dict() for u in self.users],
        }
        if self.objective != WeightedSumRate():
            out["objective"] = self.objective.to_dict()
        if self.constraints:
            out["constraints"] = [c.to_dict() for c in self.constraints]
        return physical_scenario_dict(out) if self.units == SI else out
