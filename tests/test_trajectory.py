"""Piecewise-linear trajectories: validation, kinematics, sampling, resampling."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uavap.errors import ValidationError
from uavap.model.trajectory import Trajectory


def square() -> Trajectory:
    # (0,0) -> (3,4) in 5 s (speed 1), hover 2 s, -> (3,0) in 1 s (speed 4).
    return Trajectory([0.0, 5.0, 7.0, 8.0], [[0, 0], [3, 4], [3, 4], [3, 0]])


@pytest.mark.parametrize(
    ("times", "points", "field", "rule"),
    [
        ([0.0, 1.0, 1.0], [[0, 0], [1, 0], [2, 0]], "times[2]", "must be > times[1] = 1.0"),
        ([0.0, 2.0, 1.0], [[0, 0], [1, 0], [2, 0]], "times[2]", "must be > times[1] = 2.0"),
        ([0.5, 1.0], [[0, 0], [1, 0]], "times[0]", "must be 0"),
        ([-1.0, 1.0], [[0, 0], [1, 0]], "times[0]", "must be 0"),
        ([0.0, 1.0], [[0, 0], [1, 0], [2, 0]], "waypoints", "must have shape (2, 2)"),
        ([0.0, 1.0], [[0, 0, 0], [1, 0, 0]], "waypoints", "must have shape (2, 2)"),
        ([0.0], [[0, 0]], "times", "at least 2 entries"),
        ([[0.0, 1.0]], [[0, 0], [1, 0]], "times", "must be a 1-D array"),
        ([0.0, np.nan], [[0, 0], [1, 0]], "times", "must be finite"),
        ([0.0, np.inf], [[0, 0], [1, 0]], "times", "must be finite"),
        ([0.0, 1.0, 2.0], [[0, 0], [np.nan, 0], [1, 1]], "waypoints[1]", "must be finite"),
        ([0.0, 1.0], [[0, 0], [1, np.inf]], "waypoints[1]", "must be finite"),
    ],
)
def test_validation(times, points, field, rule):
    with pytest.raises(ValidationError) as info:
        Trajectory(times, points)
    assert info.value.field == field
    assert rule in str(info.value)
    assert str(info.value).startswith(field + " ")
    assert ", got " in str(info.value)
    assert "np.float64" not in str(info.value)  # plain numbers in messages


def test_arrays_are_frozen_copies():
    times = np.array([0.0, 1.0])
    pts = np.array([[0.0, 0.0], [1.0, 0.0]])
    tr = Trajectory(times, pts)
    times[1] = 5.0
    pts[1, 0] = 9.0
    assert tr.horizon == 1.0 and tr.waypoints[1, 0] == 1.0
    with pytest.raises(ValueError, match="read-only"):
        tr.times[0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        tr.waypoints[0, 0] = 1.0


def test_kinematics():
    tr = square()
    assert tr.horizon == 8.0
    assert tr.n_segments == 3
    np.testing.assert_array_equal(tr.durations, [5.0, 2.0, 1.0])
    np.testing.assert_array_equal(tr.steps, [[3, 4], [0, 0], [0, -4]])
    np.testing.assert_array_equal(tr.step_lengths, [5.0, 0.0, 4.0])
    np.testing.assert_array_equal(tr.speeds, [1.0, 0.0, 4.0])
    np.testing.assert_allclose(tr.headings, [math.atan2(4, 3), 0.0, -math.pi / 2], rtol=1e-15)
    assert tr.length == 9.0


def test_sample_interpolates_linearly_and_clips():
    tr = square()
    np.testing.assert_allclose(tr.sample(2.5), [1.5, 2.0], rtol=1e-15)
    np.testing.assert_allclose(tr.sample(6.0), [3.0, 4.0], rtol=1e-15)
    np.testing.assert_allclose(tr.sample(7.25), [3.0, 3.0], rtol=1e-15)
    np.testing.assert_allclose(tr.sample([-1.0, 0.0, 8.0, 100.0]), [[0, 0], [0, 0], [3, 0], [3, 0]])
    assert tr.sample(np.zeros((2, 3))).shape == (2, 3, 2)
    np.testing.assert_array_equal(tr.sample(tr.times), tr.waypoints)


def test_uniform_and_hover():
    tr = Trajectory.uniform([[0, 0], [1, 0], [1, 1], [0, 1]], 6.0)
    np.testing.assert_array_equal(tr.times, [0.0, 2.0, 4.0, 6.0])
    h = Trajectory.hover([2.0, -1.0], 3.0)
    np.testing.assert_array_equal(h.times, [0.0, 3.0])
    np.testing.assert_array_equal(h.waypoints, [[2.0, -1.0], [2.0, -1.0]])
    assert h.length == 0.0 and h.speeds[0] == 0.0


def test_equality_and_dict():
    a, b = square(), square()
    assert a == b
    assert a != Trajectory([0.0, 5.0, 7.0, 8.0], [[0, 0], [3, 4], [3, 4], [3, 1]])
    assert a != "square"
    d = a.to_dict()
    assert d == {
        "times": [0.0, 5.0, 7.0, 8.0],
        "waypoints": [[0.0, 0.0], [3.0, 4.0], [3.0, 4.0], [3.0, 0.0]],
    }
    assert Trajectory(d["times"], d["waypoints"]) == a
    with pytest.raises(TypeError):
        hash(a)


def test_resample_rejects_bad_n():
    with pytest.raises(ValidationError, match="n_intervals must be >= 1"):
        square().resample(0)


def test_resample_exact_on_path():
    tr = square().resample(16)  # dt = 0.5
    assert tr.n_segments == 16 and tr.horizon == 8.0
    np.testing.assert_allclose(tr.durations, 0.5, rtol=1e-15)
    # Every new waypoint lies on the old path at its time.
    np.testing.assert_allclose(tr.waypoints, square().sample(tr.times), rtol=0, atol=0)
    # Max speed on the old plan is 4: chords never exceed it.
    assert tr.speeds.max() <= 4.0 * (1 + 1e-12)


times_strategy = st.lists(st.floats(0.01, 5.0), min_size=1, max_size=8)


@st.composite
def plans(draw):
    """Random plans: positive durations and arbitrary waypoints."""
    durations = draw(times_strategy)
    n = len(durations)
    coords = st.floats(-10.0, 10.0)
    points = draw(st.lists(st.tuples(coords, coords), min_size=n + 1, max_size=n + 1))
    times = np.concatenate([[0.0], np.cumsum(durations)])
    return Trajectory(times, np.array(points))


@settings(deadline=None, max_examples=50)
@given(tr=plans(), n=st.integers(1, 60))
def test_resample_never_speeds_up(tr, n):
    new = tr.resample(n)
    assert new.horizon == tr.horizon
    np.testing.assert_allclose(new.waypoints[[0, -1]], tr.waypoints[[0, -1]], rtol=0, atol=1e-12)
    # The max speed of the resampled plan never exceeds the original's max speed.
    assert new.speeds.max() <= tr.speeds.max() * (1 + 1e-9) + 1e-12
    # Path length can only shrink (chords of the old path).
    assert new.length <= tr.length * (1 + 1e-12) + 1e-12
