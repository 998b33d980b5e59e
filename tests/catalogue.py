"""Reference values of the tests: every solver number a test pins, in one place.

A :class:`ReferenceCase` is a scenario, a method and its options, and the throughput
``uavap.solve`` must return for them, with where that number comes from and how closely it
must be met (relative tolerance). ``tests/test_catalogue.py`` solves every case; the solver
tests take their numbers from here (:func:`case`) instead of typing them, and share the
solved results (:func:`solve_case` solves each case once per test session).

Two kinds of source:

closed form
    Computed here from the scenario with :mod:`math` only, independent of uavap's rate
    code and evaluator: hovering at x for T gives ``T C(x)``; a constant-speed straight leg
    with alpha = 2 integrates ``log2(1 + gamma / (h^2 + d^2 + y^2))`` in y exactly
    (:func:`leg_bits`). Tolerance 1e-12: the evaluator's quadrature error is far below.
measured
    What the code produced when the case was added (uavap 0.1.0), at the stated N or
    lattice step; a regression pin. Tolerances: 1e-9 for the deterministic baselines and
    the DP, 1e-8 for IPOPT optima (converged to tol 1e-9), 1e-7 for SCA (stops on a 1e-9
    relative improvement).

To re-measure after an intended change of a method: ``python tests/catalogue.py`` prints
every case's value next to the stored one.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import pytest

from uavap import Channel, Result, Scenario, Uav, User, solve
from uavap.io import default_scenario

CLOSED_FORM_TOL = 1e-12
BASELINE_TOL = 1e-9
DP_TOL = 1e-9
NLP_TOL = 1e-8
SCA_TOL = 1e-7


@dataclass(frozen=True)
class ReferenceCase:
    """One reference: ``solve(scenario_factory(), method, options).throughput == value``.

    Attributes
    ----------
    name : str
        Unique id (also the pytest id in ``test_catalogue.py``).
    scenario_factory : callable
        Builds the scenario (scenarios are immutable; factories are cached).
    method : str
        The ``uavap.solve`` method.
    options : mapping
        Its options (read-only).
    value : float
        The reference throughput in bit/Hz.
    source : str
        Where ``value`` comes from: a closed form, or "measured, uavap <version>, <grid>".
    rel_tol : float
        Allowed relative deviation of the solver's throughput from ``value``.
    stats : mapping
        Further pinned numbers of ``result.stats`` (same tolerance), e.g. the DP's own
        ``lattice_value``.
    """

    name: str
    scenario_factory: Callable[[], Scenario]
    method: str
    options: Mapping[str, Any]
    value: float
    source: str
    rel_tol: float
    stats: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "options", MappingProxyType(dict(self.options)))
        object.__setattr__(self, "stats", MappingProxyType(dict(self.stats)))

    def scenario(self) -> Scenario:
        """The case's scenario."""
        return self.scenario_factory()

    def approx(self) -> Any:
        """``pytest.approx`` of the value at the case's tolerance."""
        return pytest.approx(self.value, rel=self.rel_tol, abs=0.0)

    @property
    def lower(self) -> float:
        """The least throughput the case allows (for tests that only need a lower bound)."""
        return self.value * (1.0 - self.rel_tol)


# ------------------------------------------------------------------------ closed forms


def _gamma(scenario: Scenario, user: User) -> float:
    return user.power / scenario.channel.noise_power


def hover_rate(scenario: Scenario, point: tuple[float, float]) -> float:
    """C(x) = sum_k w_k log2(1 + gamma_k (h^2 + |x - u_k|^2)^(-alpha/2)), with math only."""
    h2 = scenario.uav.altitude**2
    b = scenario.channel.path_loss_exponent / 2.0
    total = 0.0
    for user in scenario.users:
        z = h2 + (point[0] - user.position[0]) ** 2 + (point[1] - user.position[1]) ** 2
        total += user.weight * math.log2(1.0 + _gamma(scenario, user) * z**-b)
    return total


def _antiderivative(y: float, a: float, b: float) -> float:
    """A primitive of ln((y^2 + a^2) / (y^2 + b^2)) in y."""
    return (y * math.log((y * y + a * a) / (y * y + b * b))
            + 2.0 * a * math.atan(y / a) - 2.0 * b * math.atan(y / b))


def leg_bits(scenario: Scenario, p: tuple[float, float], q: tuple[float, float],
             duration: float) -> float:
    """Weighted bits of the flight p -> q at constant speed in ``duration`` (alpha = 2).

    With y the arc length from the foot of user k's perpendicular on the line (distance
    d_k), the rate is w_k log2(1 + gamma_k / (h^2 + d_k^2 + y^2)), whose integral over y is
    :func:`_antiderivative` with a^2 = h^2 + d_k^2 + gamma_k, b^2 = h^2 + d_k^2, divided
    by ln 2 and by the speed. A zero-length leg is a hover: ``duration * C(p)``.
    """
    if scenario.channel.path_loss_exponent != 2.0:
        raise ValueError("the leg closed form needs alpha = 2")
    dx, dy = q[0] - p[0], q[1] - p[1]
    length = math.hypot(dx, dy)
    if length == 0.0:
        return duration * hover_rate(scenario, p)
    ex, ey = dx / length, dy / length
    h2 = scenario.uav.altitude**2
    total = 0.0
    for user in scenario.users:
        rx, ry = user.position[0] - p[0], user.position[1] - p[1]
        foot = rx * ex + ry * ey
        d2 = max(0.0, rx * rx + ry * ry - foot * foot)
        a = math.sqrt(h2 + d2 + _gamma(scenario, user))
        b = math.sqrt(h2 + d2)
        bits = _antiderivative(length - foot, a, b) - _antiderivative(-foot, a, b)
        total += user.weight * bits / math.log(2.0)
    return total * duration / length


# --------------------------------------------------------------------------- scenarios


@functools.cache
def default_t(horizon: float = 24.0) -> Scenario:
    """The packaged default scenario (the paper's setting) with horizon T."""
    return default_scenario().with_horizon(horizon)


@functools.cache
def hover_one_user() -> Scenario:
    """One user at (3, 4) (w = 2, P = 3, sigma^2 = 0.5, alpha = 3, h = 2); start = end above it."""
    above = (3.0, 4.0)
    return Scenario(
        users=(User(above, weight=2.0, power=3.0),),
        channel=Channel(noise_power=0.5, path_loss_exponent=3.0),
        uav=Uav(above, above, altitude=2.0, max_speed=1.0),
        horizon=10.0,
        name="hover-one-user",
    )


@functools.cache
def hover_default_users() -> Scenario:
    """The default scenario's five users, start = end = (4, 4), T = 10."""
    base = default_scenario()
    return Scenario(users=base.users, channel=base.channel,
                    uav=Uav((4.0, 4.0), (4.0, 4.0), altitude=base.uav.altitude,
                            max_speed=base.uav.max_speed),
                    horizon=10.0, name="hover-default-users")


@functools.cache
def one_user() -> Scenario:
    """As conftest's ``one_user``: user (3, 4), w = 2, P = 3, sigma^2 = 0.5, T = 20.

    Start (0, 0), end (6, 0), h = V = 1, alpha = 2.
    """
    return Scenario(
        users=(User((3.0, 4.0), weight=2.0, power=3.0),),
        channel=Channel(noise_power=0.5, path_loss_exponent=2.0),
        uav=Uav((0.0, 0.0), (6.0, 0.0), altitude=1.0, max_speed=1.0),
        horizon=20.0,
        name="one-user",
    )


def _hover_one_user_value() -> float:
    s = hover_one_user()
    (user,) = s.users
    h, alpha = s.uav.altitude, s.channel.path_loss_exponent
    return s.horizon * user.weight * math.log2(1.0 + _gamma(s, user) * h**-alpha)


def _one_user_flyhover_value() -> float:
    # To the user at V (5 s), hover there 10 s, to the end at V (5 s).
    s = one_user()
    above = s.users[0].position
    start, end = tuple(s.uav.start), tuple(s.uav.end)
    fly_in = math.dist(start, above) / s.uav.max_speed
    fly_out = math.dist(above, end) / s.uav.max_speed
    return (leg_bits(s, start, above, fly_in)
            + (s.horizon - fly_in - fly_out) * hover_rate(s, above)
            + leg_bits(s, above, end, fly_out))


def _straight_value(s: Scenario) -> float:
    return leg_bits(s, tuple(s.uav.start), tuple(s.uav.end), s.horizon)


# --------------------------------------------------------------------------- the cases

_HOVER_SOURCE = ("closed form: T w log2(1 + (P / sigma^2) h^-alpha), hovering above the only "
                 "user (start = end = its position)")
_MEASURED = "measured, uavap 0.1.0"
_DP = {"grid_step": 0.1, "progress": False}

CATALOGUE: tuple[ReferenceCase, ...] = (
    # --- closed forms
    *(
        ReferenceCase(f"hover-one-user-{method}", hover_one_user, method, options,
                      _hover_one_user_value(), _HOVER_SOURCE, CLOSED_FORM_TOL)
        for method, options in (
            ("straight", {}),
            ("flyhover", {}),
            ("nlp", {"n_intervals": 20}),
            ("sca", {"n_intervals": 20}),
            ("dp", {"grid_step": 0.5, "progress": False}),
            ("auto", {"n_intervals": 20}),
        )
    ),
    ReferenceCase("hover-default-users-straight", hover_default_users, "straight", {},
                  hover_default_users().horizon * hover_rate(hover_default_users(), (4.0, 4.0)),
                  "closed form: T C(x), hovering at x = start = end = (4, 4)", CLOSED_FORM_TOL),
    ReferenceCase("one-user-flyhover", one_user, "flyhover", {}, _one_user_flyhover_value(),
                  "closed form (alpha = 2): two straight legs at V (leg_bits) and T - 10 s "
                  "hovering above the user", CLOSED_FORM_TOL),
    ReferenceCase("one-user-straight", one_user, "straight", {}, _straight_value(one_user()),
                  "closed form (alpha = 2): one straight leg at |end - start| / T (leg_bits)",
                  CLOSED_FORM_TOL),
    ReferenceCase("default-T24-straight", default_t, "straight", {}, _straight_value(default_t()),
                  "closed form (alpha = 2): one straight leg at |end - start| / T (leg_bits), "
                  "summed over the five users", CLOSED_FORM_TOL),
    # --- measured on the default scenario
    ReferenceCase("default-T24-flyhover", default_t, "flyhover", {}, 31.748956020945375,
                  f"{_MEASURED}: the exact 3-segment plan through x*", BASELINE_TOL),
    ReferenceCase("default-T24-nlp-N240", default_t, "nlp", {"n_intervals": 240},
                  32.00946072913596, f"{_MEASURED}, N = 240 (from flyhover)", NLP_TOL),
    ReferenceCase("default-T24-nlp-N2000", default_t, "nlp", {"n_intervals": 2000},
                  32.00948291237657,
                  f"{_MEASURED}, N = 2000 (multilevel); the best known plan, within ~1e-6 of "
                  "the continuous optimum", NLP_TOL),
    ReferenceCase("default-T24-sca-N120", default_t, "sca", {"n_intervals": 120},
                  32.00929864127066,
                  f"{_MEASURED}, N = 120 (nlp on the same grid: 32.0092986389)", SCA_TOL),
    ReferenceCase("default-T24-dp-paper-0.1", default_t, "dp", {**_DP, "stencil": "paper"},
                  28.328446580987517,
                  f"{_MEASURED}, lattice step 0.1, paper stencil: the exact lattice optimum "
                  "(its trapezoid lattice value in stats) scored by the evaluator", DP_TOL,
                  stats={"lattice_value": 28.32874668569362}),
    ReferenceCase("default-T24-dp-disk10-0.1", default_t, "dp", {**_DP, "stencil": "disk:10"},
                  31.67086055066845, f"{_MEASURED}, lattice step 0.1, disk:10 stencil",
                  DP_TOL, stats={"lattice_value": 31.667832650825925}),
    # auto at N = 10 T (issue 5's best known values, now to full precision)
    *(
        ReferenceCase(f"default-T{horizon:g}-auto-N{10 * horizon:g}",
                      functools.partial(default_t, float(horizon)), "auto",
                      {"n_intervals": 10 * horizon}, value,
                      f"{_MEASURED}, N = 10 T (issue 5: >= {floor3:.3f})", NLP_TOL)
        for horizon, value, floor3 in (
            (12, 8.62003853877411, 8.620),
            (14, 13.03897996030401, 13.038),
            (16, 16.833076114068817, 16.833),
            (20, 24.421268421602374, 24.421),
            (24, 32.00946072913596, 32.009),
        )
    ),
)

CASES: dict[str, ReferenceCase] = {c.name: c for c in CATALOGUE}
assert len(CASES) == len(CATALOGUE), "duplicate case names"

#: The best known throughput of the default scenario at T = 24 (bounds and DP tests).
BEST_KNOWN_T24 = "default-T24-nlp-N2000"


def case(name: str) -> ReferenceCase:
    """The case called ``name``."""
    try:
        return CASES[name]
    except KeyError:
        raise KeyError(f"no reference case {name!r}; known: {', '.join(CASES)}") from None


@functools.cache
def solve_case(name: str) -> Result:
    """``uavap.solve`` of the case, once per test session (results are immutable)."""
    c = case(name)
    return solve(c.scenario(), c.method, dict(c.options))


if __name__ == "__main__":  # re-measure: print every case's value next to the stored one
    for c in CATALOGUE:
        result = solve(c.scenario(), c.method, dict(c.options))
        deviation = (result.throughput - c.value) / c.value
        lattice = result.stats.get("lattice_value", "")
        print(f"{c.name:32s} {result.throughput!r:22} stored {c.value!r:22} "
              f"rel {deviation:+.1e}  {result.status} {lattice}")
