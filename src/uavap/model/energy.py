"""Propulsion energy: the rotary-wing power model of Zeng, Xu and Zhang (IEEE TWC 2019).

The propulsion power of a rotary-wing UAV in straight level flight at speed v is their
eq. (12):

    P(v) = P0 (1 + 3 v^2 / U_tip^2)
           + Pi (sqrt(1 + v^4 / (4 v0^4)) - v^2 / (2 v0^2))^(1/2)
           + (1/2) d0 rho s A v^3,

    P0 = (delta / 8) rho s A Omega^3 R^3,        Pi = (1 + k) W^(3/2) / sqrt(2 rho A),

the blade profile power, the induced power and the parasite power. The defaults are their
Table I (W = 20 N, rho = 1.225 kg/m^3, R = 0.4 m, A = 0.503 m^2, Omega = 300 rad/s,
U_tip = 120 m/s, s = 0.05, d0 = 0.6, k = 0.1, v0 = 4.03 m/s, delta = 0.012), every one
overridable in the scenario's ``[uav.propulsion]`` table.

Energy needs physical units (metres, seconds, m/s): a scenario with a propulsion model must
be in physical units (``Scenario`` refuses a normalised one).

Exact energy of a plan
----------------------
A :class:`~uavap.model.trajectory.Trajectory` flies each segment straight at constant speed
``v_i = |p_{i+1} - p_i| / dt_i``, so its energy is exactly ``sum_i P(v_i) dt_i``
(:func:`trajectory_energy`); acceleration is not modelled (the paper's assumption).

Smooth form for gradient methods
--------------------------------
In terms of the squared speed u = v^2 (a polynomial in the waypoints: no square root of a
possibly zero speed), the profile term is linear and the induced term is
``Pi / sqrt(sqrt(1 + a^2) + a)`` with ``a = u / (2 v0^2)`` (the same number, written
without cancellation), analytic for u >= 0 with finite derivatives at hover (d/du = -Pi /
(4 v0^2) at u = 0). The parasite term ``c u^(3/2)`` (c = d0 rho s A / 2) has an unbounded
second derivative at u = 0; :meth:`RotaryWing.smooth_power` replaces it by
``c u sqrt(u + eps^2)``, whose derivatives are finite everywhere (second derivative at
most ~ 2 c / eps in u) and which is never below the exact term:

    0 <= c u sqrt(u + eps^2) - c u^(3/2) = c u eps^2 / (sqrt(u + eps^2) + sqrt(u))
      <= c eps^2 v / 2.

So the smooth energy of a plan is an upper bound of its exact energy, by at most
``c eps^2 V T / 2`` (:meth:`RotaryWing.smoothing_error_bound`; 1.4e-3 J per 100 s at the
Table I values, eps = 0.01 m/s, V = 30 m/s): a budget met by the smooth energy is met
exactly.

The cheapest admissible flight
------------------------------
Over a horizon T with start and end a distance D apart, every plan has average speed at
least D / T, and P can be flown for any time share at any speed in [0, V] (paths may bend
or loop). By Jensen's inequality on the lower convex envelope P_env of P on [0, V], every
plan's energy is at least ``T * P_env(max(D / T, v_mp))`` (v_mp the speed of minimum power
within [0, V], where P_env is smallest), and that is attained by flying at most two speeds
(the envelope's vertices) along a path of length ``T * max(D / T, v_mp)``:
:func:`cheapest_flight`. Hovering is *not* the cheapest way to wait: a rotary-wing UAV
spends less power cruising at v_mp than hovering.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any, ClassVar

import numpy as np

from uavap.errors import ValidationError
from uavap.model.fields import positive as _positive
from uavap.model.trajectory import Trajectory
from uavap.util import suggestion

#: Default smoothing speed eps of the parasite term in gradient methods (m/s).
DEFAULT_SMOOTHING = 0.01
#: Grid of the speed searches and of the convex envelope (points on [0, V]).
_GRID = 20_001
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
_NUMPY_SQRT = type("NumpySqrt", (), {"sqrt": staticmethod(np.sqrt)})()


def _golden_min(f: Any, lo: float, hi: float, iterations: int = 80) -> float:
    """The minimiser of a unimodal ``f`` on ``[lo, hi]`` (golden-section search)."""
    a, b = lo, hi
    c = b - _GOLDEN * (b - a)
    d = a + _GOLDEN * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(iterations):
        if fc <= fd:
            b, d, fd = d, c, fc
            c = b - _GOLDEN * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + _GOLDEN * (b - a)
            fd = f(d)
    return 0.5 * (a + b)


def _grid_min(f: Any, lo: float, hi: float) -> float:
    """Minimise ``f`` on ``[lo, hi]``: a dense grid, then golden section around its best."""
    v = np.linspace(lo, hi, 4001)
    values = f(v)
    i = int(np.argmin(values))
    a, b = v[max(i - 1, 0)], v[min(i + 1, v.size - 1)]
    best = _golden_min(lambda x: float(f(np.asarray(x))), float(a), float(b))
    return best if float(f(np.asarray(best))) <= float(values[i]) else float(v[i])


class Propulsion:
    """Base class of the propulsion power models (subclasses are frozen dataclasses).

    A model gives the power ``P(v)`` in watts at a constant ground speed ``v`` in m/s
    (:meth:`power`) and a smooth form in the squared speed for gradient methods
    (:meth:`smooth_power`).
    """

    model: ClassVar[str] = ""
    #: The speed range searched for the characteristic speeds (m/s).
    search_speed: ClassVar[float] = 100.0

    def power(self, speed: Any) -> Any:
        """P(v) in W (vectorised)."""
        raise NotImplementedError

    def smooth_power(self, squared_speed: Any, ops: Any, eps: float = DEFAULT_SMOOTHING) -> Any:
        """A smooth P in terms of u = v^2 (numpy or CasADi through ``ops.sqrt``), >= P."""
        raise NotImplementedError

    def smoothing_error_bound(self, speed: float, eps: float = DEFAULT_SMOOTHING) -> float:
        """An upper bound of ``smooth_power(v^2) - power(v)`` (>= 0) at speeds <= ``speed``."""
        raise NotImplementedError

    def power_slope(self, speed: Any, eps: float = 0.0) -> np.ndarray:
        """dP/dv in W s/m at the speeds ``speed`` (vectorised), of P smoothed by ``eps``.

        ``eps = 0`` gives the exact P (``smooth_power`` with ``eps = 0`` is P itself), a
        positive ``eps`` the gradient methods' smooth form. By a complex step in the squared
        speed u (``dP/dv = 2 v dP/du``; exact to rounding, no difference quotient).
        """
        v = np.abs(np.asarray(speed, dtype=float))
        h = 1e-30 * np.maximum(1.0, v * v)
        value = self.smooth_power(v * v + 1j * h, _NUMPY_SQRT, eps)
        return 2.0 * v * np.imag(value) / h

    def envelope_slope(self, speed: Any, floor_speed: float, eps: float = 0.0) -> np.ndarray:
        """dP_env/dv: 0 below ``floor_speed`` (v_mp), :meth:`power_slope` above."""
        v = np.abs(np.asarray(speed, dtype=float))
        return np.where(v < float(floor_speed), 0.0, self.power_slope(v, eps))

    def envelope_power(self, squared_speed: Any, ops: Any, where: Any, floor_speed: float,
                       eps: float = DEFAULT_SMOOTHING) -> Any:
        """The smooth power made convex in the step: constant below ``floor_speed``.

        ``where(u < u_f, P_s(u_f), P_s(u))`` with ``P_s`` = :meth:`smooth_power` and
        ``u_f = floor_speed^2``, ``floor_speed`` the min-power speed within the speed limit
        (``min_power_speed(V)``). Above v_mp the rotary-wing P is convex, so this is the
        lower convex envelope of P on [0, V] (with the smoothing of :meth:`smooth_power`),
        continuously differentiable at v_mp (P'(v_mp) = 0). A segment slower than v_mp then
        costs the min power: it is flown as a detour at v_mp
        (:func:`realise_slow_segments`), which costs exactly that.
        """
        u_f = float(floor_speed) ** 2
        floor = float(self.smooth_power(np.asarray(u_f), _NUMPY_SQRT, eps))
        return where(squared_speed < u_f, floor, self.smooth_power(squared_speed, ops, eps))

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form, the ``[uav.propulsion]`` table."""
        out: dict[str, Any] = {"model": self.model}
        out.update({f.name: getattr(self, f.name) for f in fields(self)})  # type: ignore
        return out

    # ------------------------------------------------------------------ characteristic speeds

    def min_power_speed(self, max_speed: float | None = None) -> float:
        """The speed of minimum power (the endurance speed), within [0, max_speed] if given."""
        hi = self.search_speed if max_speed is None else float(max_speed)
        return _grid_min(self.power, 0.0, hi)

    def energy_per_metre(self, speed: Any) -> Any:
        """P(v) / v in J/m (infinite at v = 0)."""
        v = np.asarray(speed, dtype=float)
        with np.errstate(divide="ignore"):
            return np.where(v > 0, self.power(v) / np.where(v > 0, v, 1.0), np.inf)

    def max_range_speed(self, max_speed: float | None = None) -> float:
        """The speed of maximum range (minimum energy per metre), within (0, max_speed]."""
        hi = self.search_speed if max_speed is None else float(max_speed)
        return _grid_min(self.energy_per_metre, hi * 1e-6, hi)


@dataclass(frozen=True)
class RotaryWing(Propulsion):
    """The rotary-wing model of Zeng, Xu and Zhang 2019, eq. (12), Table I defaults.

    Parameters
    ----------
    weight : float
        W, the aircraft weight in N.
    air_density : float
        rho in kg/m^3.
    rotor_radius : float
        R in m.
    rotor_area : float
        A, the rotor disc area in m^2.
    blade_angular_velocity : float
        Omega in rad/s.
    tip_speed : float
        U_tip, the rotor blade tip speed in m/s.
    rotor_solidity : float
        s.
    fuselage_drag_ratio : float
        d0.
    induced_power_correction : float
        k, the incremental correction factor to the induced power.
    induced_velocity : float
        v0, the mean rotor induced velocity in hover, in m/s.
    profile_drag_coefficient : float
        delta.
    """

    weight: float = 20.0
    air_density: float = 1.225
    rotor_radius: float = 0.4
    rotor_area: float = 0.503
    blade_angular_velocity: float = 300.0
    tip_speed: float = 120.0
    rotor_solidity: float = 0.05
    fuselage_drag_ratio: float = 0.6
    induced_power_correction: float = 0.1
    induced_velocity: float = 4.03
    profile_drag_coefficient: float = 0.012

    model: ClassVar[str] = "rotary_wing"
    #: The paper's symbols, for reports.
    symbols: ClassVar[dict[str, str]] = {
        "weight": "W", "air_density": "rho", "rotor_radius": "R", "rotor_area": "A",
        "blade_angular_velocity": "Omega", "tip_speed": "U_tip", "rotor_solidity": "s",
        "fuselage_drag_ratio": "d0", "induced_power_correction": "k",
        "induced_velocity": "v0", "profile_drag_coefficient": "delta"}

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, _positive(getattr(self, f.name),
                                                       f"uav.propulsion.{f.name}"))
        try:
            powers = (self.blade_profile_power, self.induced_power, self.parasite_coefficient)
        except (OverflowError, ZeroDivisionError):
            powers = (math.inf,)
        if not all(math.isfinite(p) and p > 0 for p in powers):
            raise ValidationError("uav.propulsion", "gives a power that is not a finite "
                                  "positive number (P0, Pi or the parasite coefficient "
                                  "overflows or underflows): check the parameters",
                                  self.model)

    @property
    def blade_profile_power(self) -> float:
        """P0 = (delta / 8) rho s A Omega^3 R^3 in W (79.86 W at Table I)."""
        return (self.profile_drag_coefficient / 8.0 * self.air_density * self.rotor_solidity
                * self.rotor_area * self.blade_angular_velocity**3 * self.rotor_radius**3)

    @property
    def induced_power(self) -> float:
        """Pi = (1 + k) W^(3/2) / sqrt(2 rho A) in W (88.63 W at Table I)."""
        return ((1.0 + self.induced_power_correction) * self.weight**1.5
                / math.sqrt(2.0 * self.air_density * self.rotor_area))

    @property
    def parasite_coefficient(self) -> float:
        """C = d0 rho s A / 2 in kg/m (the parasite power is c v^3)."""
        return 0.5 * self.fuselage_drag_ratio * self.air_density * self.rotor_solidity \
            * self.rotor_area

    @property
    def hover_power(self) -> float:
        """P(0) = P0 + Pi in W."""
        return self.blade_profile_power + self.induced_power

    def power(self, speed: Any) -> Any:
        """P(v) of eq. (12) in W (vectorised; the induced term without cancellation)."""
        v = np.abs(np.asarray(speed, dtype=float))
        u = v * v
        a = u / (2.0 * self.induced_velocity**2)
        profile = self.blade_profile_power * (1.0 + 3.0 * u / self.tip_speed**2)
        induced = self.induced_power / np.sqrt(np.sqrt(1.0 + a * a) + a)
        parasite = self.parasite_coefficient * u * v
        out = profile + induced + parasite
        return float(out) if np.ndim(out) == 0 else out

    def smooth_power(self, squared_speed: Any, ops: Any, eps: float = DEFAULT_SMOOTHING) -> Any:
        """P in terms of u = v^2 with the parasite term ``c u sqrt(u + eps^2)`` (>= exact).

        Works on numpy arrays (``ops = NUMPY_OPS``) and CasADi expressions alike; every
        derivative is finite at u = 0 (see the module docstring).
        """
        u = squared_speed
        a = u / (2.0 * self.induced_velocity**2)
        profile = self.blade_profile_power * (1.0 + 3.0 * u / self.tip_speed**2)
        induced = self.induced_power / ops.sqrt(ops.sqrt(1.0 + a * a) + a)
        parasite = self.parasite_coefficient * u * ops.sqrt(u + eps * eps)
        return profile + induced + parasite

    def smoothing_error_bound(self, speed: float, eps: float = DEFAULT_SMOOTHING) -> float:
        """``c eps^2 v / 2``: the smooth power exceeds P by at most this at speeds <= v."""
        return self.parasite_coefficient * eps * eps * float(speed) / 2.0

    def describe(self) -> str:
        """One line for humans."""
        return (f"rotary wing (Zeng, Xu, Zhang 2019): P0 = {self.blade_profile_power:.4g} W, "
                f"Pi = {self.induced_power:.4g} W, hover {self.hover_power:.4g} W")


_MODELS: dict[str, type[Propulsion]] = {RotaryWing.model: RotaryWing}


def propulsion_models() -> list[str]:
    """Names of the propulsion models a ``[uav.propulsion]`` table may give."""
    return sorted(_MODELS)


def propulsion_from_dict(data: Any, where: str = "uav.propulsion") -> Propulsion:
    """Build a propulsion model from the ``[uav.propulsion]`` table (``model`` + parameters)."""
    if isinstance(data, Propulsion):
        return data
    if not isinstance(data, Mapping):
        raise ValidationError(where, "must be a table with a 'model'", data)
    model = data.get("model", RotaryWing.model)
    if model not in _MODELS:
        raise ValidationError(f"{where}.model", "is not a known propulsion model"
                              + suggestion(str(model), propulsion_models()), model)
    cls = _MODELS[model]
    names = [f.name for f in fields(cls)]  # type: ignore[arg-type]
    for key in data:
        if key != "model" and key not in names:
            raise ValidationError(f"{where}.{key}", f"is not a parameter of propulsion model "
                                  f"{model!r}" + suggestion(key, names, listing="allowed"),
                                  data[key])
    try:
        return cls(**{k: v for k, v in data.items() if k != "model"})
    except ValidationError as err:
        raise ValidationError(err.field.replace("uav.propulsion", where, 1), err.rule,
                              err.value) from None


def power_model_summary(propulsion: Propulsion, max_speed: float | None = None) -> dict[str, Any]:
    """The characteristic numbers of a power model (``uavap power-model``).

    Keys: ``model``, ``parameters`` (the table), ``P0_w`` and ``Pi_w`` (rotary wing),
    ``hover_power_w`` (P(0)), ``min_power_speed_m_s`` and ``min_power_w`` (the endurance
    speed and its power), ``max_range_speed_m_s`` and ``max_range_energy_j_per_m`` (minimum
    energy per metre), and with ``max_speed``: ``max_speed_m_s``, ``power_at_max_speed_w``,
    and the admissible speeds of minimum power and maximum range within [0, max_speed].
    The speeds are found on [0, 100 m/s] by a grid of 4001 speeds refined by golden-section
    search.
    """
    v_mp = propulsion.min_power_speed()
    v_mr = propulsion.max_range_speed()
    out: dict[str, Any] = {"model": propulsion.model, "parameters": propulsion.to_dict()}
    if isinstance(propulsion, RotaryWing):
        out["P0_w"] = propulsion.blade_profile_power
        out["Pi_w"] = propulsion.induced_power
    out.update({
        "hover_power_w": float(propulsion.power(0.0)),
        "min_power_speed_m_s": v_mp,
        "min_power_w": float(propulsion.power(v_mp)),
        "max_range_speed_m_s": v_mr,
        "max_range_energy_j_per_m": float(propulsion.energy_per_metre(v_mr)),
    })
    if max_speed is not None:
        out["max_speed_m_s"] = float(max_speed)
        out["power_at_max_speed_w"] = float(propulsion.power(float(max_speed)))
        out["admissible_min_power_speed_m_s"] = min(v_mp, float(max_speed))
        out["admissible_max_range_speed_m_s"] = min(v_mr, float(max_speed))
    return out


# --------------------------------------------------------------------------- energy of plans


def segment_powers(propulsion: Propulsion, trajectory: Trajectory) -> np.ndarray:
    """The constant power on every segment, P(|step| / dt) in W, shape (n,)."""
    return np.asarray(propulsion.power(trajectory.speeds), dtype=float).reshape(-1)


def segment_energies(propulsion: Propulsion, trajectory: Trajectory) -> np.ndarray:
    """The exact energy of every segment, P(v_i) dt_i in J, shape (n,)."""
    return segment_powers(propulsion, trajectory) * trajectory.durations


def trajectory_energy(propulsion: Propulsion, trajectory: Trajectory) -> float:
    """The exact propulsion energy of a piecewise-linear plan, ``sum_i P(v_i) dt_i`` in J."""
    return float(segment_energies(propulsion, trajectory).sum())


def cumulative_energy(propulsion: Propulsion, trajectory: Trajectory) -> np.ndarray:
    """Energy spent by each waypoint's time, shape (n+1,), starting at 0 (exact)."""
    return np.concatenate([[0.0], np.cumsum(segment_energies(propulsion, trajectory))])


def realise_slow_segments(trajectory: Trajectory, speed: float) -> Trajectory:
    """Fly every segment slower than ``speed`` as a two-leg detour at exactly ``speed``.

    A segment of length L < speed * dt (a hover, L = 0, included) gets an apex on its
    perpendicular bisector (each on the other side of the previous one; along +x for a
    first hover) so that its two legs
    total ``speed * dt``: same end points and times, constant speed ``speed``. For a
    rotary wing with ``speed = v_mp`` this is cheaper than flying the segment slowly
    (P(v) > P(v_mp) for v < v_mp: hovering costs 168 W at Table I, circling 126 W), and
    each detour strays at most ``speed * dt / 2`` from the segment. Acceleration is not
    modelled (as in Zeng, Xu, Zhang 2019), so the sharp turns cost nothing here.
    """
    times, points = trajectory.times, trajectory.waypoints
    lengths = trajectory.step_lengths
    durations = trajectory.durations
    slow = lengths < speed * durations * (1 - 1e-9)
    if not slow.any():
        return trajectory
    new_t = [times[0]]
    new_p = [points[0]]
    last = np.array([-1.0, 0.0])
    for i in range(trajectory.n_segments):
        a, b = points[i], points[i + 1]
        if slow[i]:
            d = lengths[i]
            normal = (np.array([-(b - a)[1], (b - a)[0]]) / d if d > 0
                      else np.array([1.0, 0.0]))
            # Each apex on the other side of the previous one: on a loiter the detours
            # then average out around the grid's path (the side by the segments' own
            # normals drifts when they turn back and forth).
            if normal @ last > 0:
                normal = -normal
            last = normal
            rise = math.sqrt(max((speed * durations[i] / 2.0) ** 2 - (d / 2.0) ** 2, 0.0))
            new_t.append(times[i] + durations[i] / 2.0)
            new_p.append(0.5 * (a + b) + rise * normal)
        new_t.append(times[i + 1])
        new_p.append(b)
    return Trajectory(np.array(new_t), np.array(new_p))


# --------------------------------------------------------------------------- cheapest flight


@dataclass(frozen=True)
class CheapestFlight:
    """The least energy any admissible plan of a horizon can spend, and how to fly it.

    Attributes
    ----------
    energy : float
        ``T * P_env(s)`` in J, ``s = max(D / T, v_mp)``: attained by the plan of
        :meth:`trajectory` (exactly, up to the rounding of the plan).
    lower_bound : float
        ``energy`` minus the envelope's grid error (at most ``h^2 / 8 max |P''|`` per
        second): no admissible plan spends less.
    mean_speed : float
        s, the average speed of the cheapest plan.
    speeds : tuple of float
        The one or two speeds flown (the envelope's vertices around s).
    time_shares : tuple of float
        The share of the horizon flown at each speed (summing to 1).
    path_length : float
        ``s T``: the cheapest plan flies this far (a straight line when it is D, else a
        two-leg path bent to that length).
    """

    energy: float
    lower_bound: float
    mean_speed: float
    speeds: tuple[float, ...]
    time_shares: tuple[float, ...]
    path_length: float
    distance: float
    horizon: float

    def trajectory(self, start: Any, end: Any) -> Trajectory:
        """The cheapest plan from ``start`` to ``end``: the faster speed first."""
        pairs = sorted(zip(self.speeds, self.time_shares, strict=True), reverse=True)
        durations = [share * self.horizon for _, share in pairs]
        speeds = [v for v, _ in pairs]
        return fly_path(bent_path(start, end, self.path_length), speeds, durations)


def _lower_hull(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Indices of the vertices of the lower convex hull of points sorted by x."""
    hull: list[int] = []
    for i in range(x.size):
        while len(hull) >= 2:
            a, b = hull[-2], hull[-1]
            cross = (x[b] - x[a]) * (y[i] - y[a]) - (y[b] - y[a]) * (x[i] - x[a])
            if cross <= 0:
                hull.pop()
            else:
                break
        hull.append(i)
    return np.array(hull)


def cheapest_flight(propulsion: Propulsion, distance: float, horizon: float,
                    max_speed: float) -> CheapestFlight:
    """The minimum energy of a flight of ``horizon`` seconds between points ``distance`` apart.

    See the module docstring: ``T * P_env(max(D / T, v_mp))`` with ``P_env`` the lower
    convex envelope of P on [0, V] (computed on a grid of 20,001 speeds; its vertices are
    flown exactly, so ``energy`` is attained; ``lower_bound`` subtracts the grid error).
    """
    distance, horizon, max_speed = float(distance), float(horizon), float(max_speed)
    v = np.linspace(0.0, max_speed, _GRID)
    p = np.asarray(propulsion.power(v), dtype=float)
    hull = _lower_hull(v, p)
    hv, hp = v[hull], p[hull]
    need = min(distance / horizon, max_speed)
    step = v[1] - v[0]
    second = np.abs(np.diff(p, 2)).max() / step**2 if v.size > 2 else 0.0
    grid_error = step**2 / 8.0 * float(second)
    # No plan beats T (hull(max(need, grid argmin)) - grid error): the true envelope is
    # within grid_error below the samples' hull and nondecreasing beyond its minimum.
    floor = float(np.interp(max(need, float(hv[int(np.argmin(hp))])), hv, hp)) - grid_error
    target = max(need, propulsion.min_power_speed(max_speed))
    exact = float(propulsion.power(target))
    j = min(max(int(np.searchsorted(hv, target, side="right")), 1), hv.size - 1)
    a, b = j - 1, j
    theta = float((hv[b] - target) / (hv[b] - hv[a]))  # share at the slower speed hv[a]
    shared = float(theta * hp[a] + (1.0 - theta) * hp[b])
    if exact <= shared or not 0.0 < theta < 1.0:
        speeds, shares, power = (float(target),), (1.0,), exact
    else:  # a non-convex stretch of P: time-share its envelope's two vertices
        speeds = (float(hv[a]), float(hv[b]))
        shares = (theta, 1.0 - theta)
        power = shared
    mean = sum(s * w for s, w in zip(speeds, shares, strict=True))
    energy = power * horizon
    return CheapestFlight(energy=energy, lower_bound=max(0.0, min(energy, floor * horizon)),
                          mean_speed=mean, speeds=speeds, time_shares=shares,
                          path_length=max(distance, mean * horizon), distance=distance,
                          horizon=horizon)


def bent_path(start: Any, end: Any, length: float) -> np.ndarray:
    """A path from ``start`` to ``end`` of the given length: straight, or two equal legs.

    The apex lies on the perpendicular bisector (to the left of start -> end; along +x when
    start and end coincide, an out-and-back). Shape (2 or 3, 2).
    """
    a, b = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    d = float(np.hypot(*(b - a)))
    if length <= d * (1 + 1e-12):
        return np.vstack([a, b])
    normal = np.array([-(b - a)[1], (b - a)[0]]) / d if d > 0 else np.array([1.0, 0.0])
    rise = math.sqrt(max((length / 2.0) ** 2 - (d / 2.0) ** 2, 0.0))
    return np.vstack([a, 0.5 * (a + b) + rise * normal, b])


def fly_path(path: np.ndarray, speeds: Any, durations: Any) -> Trajectory:
    """A trajectory along the polyline ``path`` flown at ``speeds[j]`` for ``durations[j]``.

    The speeds must cover the path's length exactly (``sum v_j t_j`` = length); the
    waypoints are the polyline's corners and the times where the speed changes.
    """
    path = np.asarray(path, dtype=float)
    seg = np.hypot(*np.diff(path, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    speeds = np.asarray(speeds, dtype=float)
    durations = np.asarray(durations, dtype=float)
    keep = durations > 0
    speeds, durations = speeds[keep], durations[keep]
    t_change = np.concatenate([[0.0], np.cumsum(durations)])
    s_change = np.concatenate([[0.0], np.cumsum(speeds * durations)])
    s_change *= arc[-1] / s_change[-1] if s_change[-1] > 0 else 1.0

    def time_of(s: float) -> float:
        return float(np.interp(s, s_change, t_change)) if s_change[-1] > 0 else 0.0

    times = set(t_change.tolist())
    for s in arc[1:-1]:
        times.add(time_of(float(s)))
    t = np.array(sorted(times))
    t[0], t[-1] = 0.0, float(t_change[-1])
    t = t[np.concatenate([[True], np.diff(t) > 1e-12 * max(1.0, t[-1])])]
    s_at = np.interp(t, t_change, s_change)
    points = np.column_stack([np.interp(s_at, arc, path[:, j]) for j in range(2)])
    points[0], points[-1] = path[0], path[-1]
    return Trajectory(t, points)


__all__ = [
    "DEFAULT_SMOOTHING",
    "CheapestFlight",
    "Propulsion",
    "RotaryWing",
    "bent_path",
    "cheapest_flight",
    "cumulative_energy",
    "fly_path",
    "power_model_summary",
    "propulsion_from_dict",
    "propulsion_models",
    "realise_slow_segments",
    "segment_energies",
    "segment_powers",
    "trajectory_energy",
]
