"""Shared fixtures and hypothesis strategies for the foundation tests."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings
from hypothesis import strategies as st

from uavap.model.scenario import Channel, Scenario, Uav, User

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_TOML = ROOT / "examples" / "scenarios" / "default.toml"


def load_default() -> Scenario:
    """The paper's setting from examples/scenarios/default.toml."""
    with DEFAULT_TOML.open("rb") as f:
        return Scenario.from_dict(tomllib.load(f))


@pytest.fixture(scope="session")
def default_scenario() -> Scenario:
    return load_default()


@pytest.fixture(scope="session")
def default_dict() -> dict:
    with DEFAULT_TOML.open("rb") as f:
        return tomllib.load(f)


@pytest.fixture(scope="session")
def one_user() -> Scenario:
    """One user at (3, 4), start (0, 0), end (6, 0), T = 20."""
    return Scenario(
        users=(User((3.0, 4.0), weight=2.0, power=3.0),),
        channel=Channel(noise_power=0.5, path_loss_exponent=2.0),
        uav=Uav((0.0, 0.0), (6.0, 0.0), altitude=1.0, max_speed=1.0),
        horizon=20.0,
        name="one-user",
    )


def make_scenario(
    positions,
    weights=None,
    powers=None,
    *,
    start=(0.0, 0.0),
    end=(0.0, 0.0),
    altitude: float = 1.0,
    max_speed: float = 1.0,
    horizon: float = 10.0,
    noise: float = 1.0,
    alpha: float = 2.0,
) -> Scenario:
    """Build a scenario from arrays (helper for tests)."""
    positions = np.asarray(positions, dtype=float).reshape(-1, 2)
    k = positions.shape[0]
    weights = np.ones(k) if weights is None else np.asarray(weights, dtype=float)
    powers = np.ones(k) if powers is None else np.asarray(powers, dtype=float)
    users = tuple(
        User((float(p[0]), float(p[1])), float(w), float(q))
        for p, w, q in zip(positions, weights, powers, strict=True)
    )
    return Scenario(
        users,
        channel=Channel(noise, alpha),
        uav=Uav(tuple(start), tuple(end), altitude, max_speed),
        horizon=horizon,
    )


coordinate = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
point = st.tuples(coordinate, coordinate)


@st.composite
def scenarios(draw, max_users: int = 6, min_slack: float = 1.0, max_slack: float = 3.0):
    """Random small scenarios: 1..max_users users, alpha in [2, 4], T = slack * min_horizon.

    ``min_slack = 1`` allows T exactly the shortest feasible horizon.
    """
    k = draw(st.integers(1, max_users))
    positions = draw(st.lists(point, min_size=k, max_size=k))
    # No subnormal weights: C and its derivatives would be subnormal too, with no relative
    # precision left for the tests' relative tolerances (seen: weight 2.2e-313).
    weights = draw(st.lists(st.floats(0.0, 3.0, allow_subnormal=False), min_size=k,
                            max_size=k))
    if not any(w > 0 for w in weights):
        weights[0] = 1.0
    powers = draw(st.lists(st.floats(0.1, 10.0), min_size=k, max_size=k))
    start = draw(point)
    end = draw(point)
    altitude = draw(st.floats(0.3, 3.0))
    speed = draw(st.floats(0.2, 3.0))
    alpha = draw(st.floats(2.0, 4.0))
    noise = draw(st.floats(0.1, 3.0))
    distance = float(np.hypot(end[0] - start[0], end[1] - start[1]))
    if distance < 1e-6:
        horizon = draw(st.floats(0.5, 30.0))
    else:
        slack = draw(st.one_of(st.just(1.0), st.floats(min_slack, max_slack)))
        horizon = slack * distance / speed
    return make_scenario(
        positions, weights, powers, start=start, end=end, altitude=altitude,
        max_speed=speed, horizon=horizon, noise=noise, alpha=alpha,
    )


# CI runs the same examples every time (no flaky red runs); locally hypothesis explores.
settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
