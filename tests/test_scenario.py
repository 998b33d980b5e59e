"""Scenario validation: every rule names the field, the rule and the value."""

from __future__ import annotations

import copy
import math
import time

import numpy as np
import pytest

from uavap.errors import ValidationError
from uavap.model.channel import sum_rate
from uavap.model.evaluation import check_feasibility, throughput
from uavap.model.scenario import Channel, Scenario, Uav, User
from uavap.solvers.baselines import straight_trajectory


def mutate(data: dict, path: tuple, value) -> dict:
    """Deep copy of ``data`` with ``data[path[0]][path[1]]... = value``."""
    out = copy.deepcopy(data)
    target = out
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    return out


def assert_names(err: ValidationError, field: str, rule: str, value_repr: str | None) -> None:
    text = str(err)
    assert err.field == field
    assert text.startswith(field + " ")
    assert rule in err.rule and rule in text
    if value_repr is not None:
        assert text.endswith(f"got {value_repr}")


NAN, INF = float("nan"), float("inf")

# (path in the scenario dict, bad value, field named, rule fragment, value repr in message)
BAD_VALUES = [
    # non-finite numbers
    (("horizon",), NAN, "horizon", "must be finite", "nan"),
    (("horizon",), INF, "horizon", "must be finite", "inf"),
    (("uav", "altitude"), NAN, "uav.altitude", "must be finite", "nan"),
    (("uav", "max_speed"), INF, "uav.max_speed", "must be finite", "inf"),
    (("uav", "max_speed"), -INF, "uav.max_speed", "must be finite", "-inf"),
    (("channel", "noise_power"), NAN, "channel.noise_power", "must be finite", "nan"),
    (("channel", "path_loss_exponent"), INF, "channel.path_loss_exponent", "must be finite",
     "inf"),
    (("users", 1, "weight"), NAN, "users[1].weight", "must be finite", "nan"),
    (("users", 2, "power"), INF, "users[2].power", "must be finite", "inf"),
    (("users", 0, "position"), [NAN, 1.0], "users[0].position[0]", "must be finite", "nan"),
    (("uav", "start"), [0.0, INF], "uav.start[1]", "must be finite", "inf"),
    # strings and bools where numbers belong
    (("horizon",), "24", "horizon", "must be a number", "'24'"),
    (("horizon",), True, "horizon", "must be a number", "True"),
    (("uav", "altitude"), "high", "uav.altitude", "must be a number", "'high'"),
    (("uav", "max_speed"), False, "uav.max_speed", "must be a number", "False"),
    (("channel", "noise_power"), "1", "channel.noise_power", "must be a number", "'1'"),
    (("channel", "path_loss_exponent"), True, "channel.path_loss_exponent", "must be a number",
     "True"),
    (("users", 3, "weight"), "1.0", "users[3].weight", "must be a number", "'1.0'"),
    (("users", 4, "power"), True, "users[4].power", "must be a number", "True"),
    (("users", 0, "position"), ["a", 1.0], "users[0].position[0]", "must be a number", "'a'"),
    (("uav", "end"), [8.0, None], "uav.end[1]", "must be a number", "None"),
    # ranges
    (("users", 1, "weight"), -0.5, "users[1].weight", "must be >= 0", "-0.5"),
    (("users", 2, "power"), 0.0, "users[2].power", "must be > 0", "0.0"),
    (("users", 2, "power"), -1.0, "users[2].power", "must be > 0", "-1.0"),
    (("channel", "noise_power"), 0.0, "channel.noise_power", "must be > 0", "0.0"),
    (("channel", "noise_power"), -2.0, "channel.noise_power", "must be > 0", "-2.0"),
    (("channel", "path_loss_exponent"), 1.999, "channel.path_loss_exponent", "must be >= 2",
     "1.999"),
    (("uav", "altitude"), 0.0, "uav.altitude", "must be > 0", "0.0"),
    (("uav", "altitude"), -1.0, "uav.altitude", "must be > 0", "-1.0"),
    (("uav", "max_speed"), 0.0, "uav.max_speed", "must be > 0", "0.0"),
    (("uav", "max_speed"), -3.0, "uav.max_speed", "must be > 0", "-3.0"),
    (("horizon",), 0.0, "horizon", "must be > 0", "0.0"),
    (("horizon",), -1.0, "horizon", "must be > 0", "-1.0"),
    # malformed points
    (("uav", "start"), [0.0], "uav.start", "must have exactly 2 coordinates", "[0.0]"),
    (("uav", "end"), [1.0, 2.0, 3.0], "uav.end", "must have exactly 2 coordinates",
     "[1.0, 2.0, 3.0]"),
    (("uav", "start"), "0,0", "uav.start", "must be a pair of numbers", "'0,0'"),
    (("users", 2, "position"), 5.0, "users[2].position", "must be a pair of numbers", "5.0"),
    (("users", 2, "position"), {"x": 1, "y": 2}, "users[2].position", "must be a pair",
     None),
    # structure
    (("users",), [], "users", "must contain at least one user", "[]"),
    (("users",), {"position": [0, 0]}, "users", "must be a list", None),
    (("users",), "alice", "users", "must be a list", "'alice'"),
]


@pytest.mark.parametrize(("path", "value", "field", "rule", "shown"), BAD_VALUES)
def test_from_dict_rejects_bad_values(default_dict, path, value, field, rule, shown):
    with pytest.raises(ValidationError) as info:
        Scenario.from_dict(mutate(default_dict, path, value))
    assert_names(info.value, field, rule, shown)


def test_error_value_attribute_is_the_offending_value(default_dict):
    with pytest.raises(ValidationError) as info:
        Scenario.from_dict(mutate(default_dict, ("users", 1, "weight"), -0.5))
    assert info.value.value == -0.5
    assert info.value.rule == "must be >= 0"
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize(
    ("kwargs", "field", "rule", "shown"),
    [
        ({"weight": -1e-300}, "user.weight", "must be >= 0", "-1e-300"),
        ({"weight": NAN}, "user.weight", "must be finite", "nan"),
        ({"power": 0}, "user.power", "must be > 0", "0.0"),
        ({"power": "1"}, "user.power", "must be a number", "'1'"),
        ({"weight": True}, "user.weight", "must be a number", "True"),
        ({"position": (1.0,)}, "user.position", "must have exactly 2 coordinates", "(1.0,)"),
        ({"position": None}, "user.position", "must be a pair of numbers", "None"),
        ({"position": (1.0, INF)}, "user.position[1]", "must be finite", "inf"),
    ],
)
def test_user_constructor_rules(kwargs, field, rule, shown):
    args = {"position": (0.0, 0.0), **kwargs}
    with pytest.raises(ValidationError) as info:
        User(**args)
    assert_names(info.value, field, rule, shown)


def test_numpy_numbers_are_accepted_and_converted():
    user = User(np.array([1, 2]), weight=np.float32(0.5), power=np.int64(2))
    assert user.position == (1.0, 2.0)
    assert type(user.weight) is float and user.weight == 0.5
    assert type(user.power) is float and user.power == 2.0


def test_zero_weight_is_allowed_but_not_all_zero(default_dict):
    data = mutate(default_dict, ("users", 0, "weight"), 0.0)
    assert Scenario.from_dict(data).weights[0] == 0.0
    for i in range(len(data["users"])):
        data["users"][i]["weight"] = 0.0
    with pytest.raises(ValidationError) as info:
        Scenario.from_dict(data)
    assert_names(info.value, "users[*].weight", "must not all be zero", "0.0")


def test_no_users_direct():
    with pytest.raises(ValidationError) as info:
        Scenario(users=())
    assert_names(info.value, "users", "must contain at least one user", "[]")


def test_users_must_be_user_objects():
    with pytest.raises(ValidationError) as info:
        Scenario(users=(User((0, 0)), {"position": [1, 1]}))
    assert_names(info.value, "users[1]", "must be a User", None)
    with pytest.raises(ValidationError) as info:
        Scenario(users=User((0, 0)))
    assert_names(info.value, "users", "must be a list of users", None)


def test_channel_and_uav_must_be_their_types():
    with pytest.raises(ValidationError, match="channel must be a Channel"):
        Scenario(users=(User((0, 0)),), channel={"noise_power": 1.0})
    with pytest.raises(ValidationError, match="uav must be a Uav"):
        Scenario(users=(User((0, 0)),), uav=None)


def test_infeasible_horizon_states_shortest_horizon(default_dict):
    # |end - start| = 8 sqrt(2) = 11.3137..., V = 1.
    with pytest.raises(ValidationError) as info:
        Scenario.from_dict(mutate(default_dict, ("horizon",), 5.0))
    err = info.value
    assert err.field == "horizon"
    assert "11.3137" in str(err)
    assert "shortest feasible horizon" in str(err)
    assert str(err).endswith("got 5.0")
    # The same with a faster UAV: shortest horizon scales as 1 / V.
    data = mutate(default_dict, ("uav", "max_speed"), 2.0)
    with pytest.raises(ValidationError, match=r"5\.65685"):
        Scenario.from_dict(mutate(data, ("horizon",), 5.0))


def test_horizon_boundary():
    uav = Uav((0.0, 0.0), (3.0, 4.0), max_speed=2.0)  # shortest horizon 2.5
    users = (User((1.0, 1.0)),)
    assert Scenario(users, uav=uav, horizon=2.5).min_horizon == pytest.approx(2.5, rel=1e-15)
    with pytest.raises(ValidationError, match=r"= 2\.5 "):
        Scenario(users, uav=uav, horizon=2.5 * (1 - 1e-9))
    # start == end: any positive horizon is feasible.
    Scenario(users, uav=Uav((1.0, 1.0), (1.0, 1.0)), horizon=1e-6)


def test_unknown_keys_get_a_did_you_mean_hint(default_dict):
    cases = [
        ((), "horizn", "horizn", "'horizon'"),
        (("uav",), "max_sped", "uav.max_sped", "'max_speed'"),
        (("channel",), "noise", "channel.noise", "'noise_power'"),
        (("users", 2), "wieght", "users[2].wieght", "'weight'"),
    ]
    for where, key, field, hint in cases:
        data = copy.deepcopy(default_dict)
        target = data
        for part in where:
            target = target[part]
        target[key] = 1.0
        with pytest.raises(ValidationError) as info:
            Scenario.from_dict(data)
        assert info.value.field == field
        assert "is not a known field" in str(info.value)
        assert f"did you mean {hint}?" in str(info.value)


def test_unknown_key_without_close_match_lists_allowed(default_dict):
    data = mutate(default_dict, ("uav", "zzzzzz"), 1)
    with pytest.raises(ValidationError) as info:
        Scenario.from_dict(data)
    assert "allowed: start, end, altitude, max_speed" in str(info.value)


@pytest.mark.parametrize(
    ("where", "key", "field"),
    [
        ((), "horizon", "horizon"),
        ((), "uav", "uav"),
        ((), "users", "users"),
        (("uav",), "start", "uav.start"),
        (("uav",), "end", "uav.end"),
        (("users", 1), "position", "users[1].position"),
    ],
)
def test_missing_required_keys(default_dict, where, key, field):
    data = copy.deepcopy(default_dict)
    target = data
    for part in where:
        target = target[part]
    del target[key]
    with pytest.raises(ValidationError) as info:
        Scenario.from_dict(data)
    assert info.value.field == field
    assert str(info.value).startswith(field + " ")
    assert "required" in str(info.value)


def test_optional_keys_take_defaults(default_dict):
    data = copy.deepcopy(default_dict)
    del data["channel"], data["name"]
    for user in data["users"]:
        del user["weight"], user["power"]
    del data["uav"]["altitude"], data["uav"]["max_speed"]
    s = Scenario.from_dict(data)
    assert s.channel == Channel()
    assert s.name == ""
    assert s.uav.altitude == 1.0 and s.uav.max_speed == 1.0
    assert all(u.weight == 1.0 and u.power == 1.0 for u in s.users)


def test_name_must_be_a_string(default_dict):
    with pytest.raises(ValidationError) as info:
        Scenario.from_dict(mutate(default_dict, ("name",), 3))
    assert_names(info.value, "name", "must be a string", "3")


def test_top_level_must_be_a_mapping():
    with pytest.raises(ValidationError, match="must be a table"):
        Scenario.from_dict([1, 2])  # type: ignore[arg-type]


def test_default_scenario_values(default_scenario):
    s = default_scenario
    assert s.n_users == 5
    assert s.horizon == 24.0
    assert s.uav.start == (0.0, 0.0) and s.uav.end == (8.0, 8.0)
    assert s.min_horizon == pytest.approx(8 * math.sqrt(2), rel=1e-15)
    assert s.user_positions.shape == (5, 2)
    np.testing.assert_array_equal(s.user_positions[3], [6.5, 2.0])
    np.testing.assert_array_equal(s.weights, np.ones(5))
    np.testing.assert_array_equal(s.snr_gains, np.ones(5))


def test_round_trip(default_scenario, one_user):
    for s in (default_scenario, one_user):
        again = Scenario.from_dict(s.to_dict())
        assert again == s
        assert again.to_dict() == s.to_dict()


def test_cached_arrays_are_read_only(default_scenario):
    for arr in (default_scenario.user_positions, default_scenario.weights,
                default_scenario.snr_gains):
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 99.0


def test_snr_gains_divide_by_noise(one_user):
    assert one_user.snr_gains[0] == pytest.approx(3.0 / 0.5)


def test_with_horizon_and_with_weights(default_scenario):
    s = default_scenario.with_horizon(30.0)
    assert s.horizon == 30.0 and s.users == default_scenario.users
    with pytest.raises(ValidationError, match="horizon"):
        default_scenario.with_horizon(1.0)
    w = default_scenario.with_weights([1, 2, 3, 4, 5])
    np.testing.assert_array_equal(w.weights, [1, 2, 3, 4, 5])
    with pytest.raises(ValidationError) as info:
        default_scenario.with_weights([1, -1, 1, 1, 1])
    assert_names(info.value, "users[1].weight", "must be >= 0", "-1.0")
    with pytest.raises(ValidationError) as info:
        default_scenario.with_weights([1, 2])
    assert info.value.field == "weights" and "must have 5 entries" in str(info.value)
    with pytest.raises(ValidationError, match="must not all be zero"):
        default_scenario.with_weights([0] * 5)


def test_frozen(default_scenario):
    with pytest.raises(AttributeError):
        default_scenario.horizon = 3.0  # type: ignore[misc]


def test_ten_thousand_users_construct_and_evaluate():
    rng = np.random.default_rng(7)
    positions = rng.uniform(-50, 50, size=(10_000, 2))
    weights = rng.uniform(0, 1, size=10_000)
    started = time.perf_counter()
    users = tuple(
        User((float(x), float(y)), float(w)) for (x, y), w in zip(positions, weights, strict=True)
    )
    s = Scenario(users, uav=Uav((-40.0, -40.0), (40.0, 40.0)), horizon=120.0)
    points = rng.uniform(-50, 50, size=(200, 2))
    values = sum_rate(s, points)
    plan = straight_trajectory(s, 4)
    total = throughput(s, plan)
    elapsed = time.perf_counter() - started
    assert elapsed < 15.0
    # Spot check against the scalar formula at one point.
    p = points[17]
    z = 1.0 + np.sum((p - positions) ** 2, axis=1)
    assert values[17] == pytest.approx(np.sum(weights * np.log2(1 + 1 / z)), rel=1e-12)
    assert check_feasibility(s, plan).feasible
    # Throughput of the straight plan against a composite Simpson rule on 2001 points.
    t = np.linspace(0.0, 120.0, 2001)
    c = sum_rate(s, plan.sample(t))
    simpson = (t[1] - t[0]) / 3 * (c[0] + c[-1] + 4 * c[1:-1:2].sum() + 2 * c[2:-1:2].sum())
    assert total == pytest.approx(simpson, rel=1e-8)
