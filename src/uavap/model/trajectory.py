"""Piecewise-linear trajectories with constant speed on each segment."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavap.errors import ValidationError


def _frozen(array: np.ndarray) -> np.ndarray:
    out = np.array(array, dtype=float, copy=True)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A flight plan: waypoints visited at given times, straight at constant speed between.

    Parameters
    ----------
    times : array_like, shape (n+1,)
        Strictly increasing, starting at 0; ``times[-1]`` is the horizon T. Uniform or not.
    waypoints : array_like, shape (n+1, 2)
        Ground positions at those times.
    """

    times: np.ndarray
    waypoints: np.ndarray

    def __post_init__(self) -> None:
        times = np.asarray(self.times, dtype=float)
        points = np.asarray(self.waypoints, dtype=float)
        if times.ndim != 1 or times.size < 2:
            raise ValidationError(
                "times", "must be a 1-D array with at least 2 entries", times.shape
            )
        if points.shape != (times.size, 2):
            raise ValidationError(
                "waypoints", f"must have shape ({times.size}, 2) to match times", points.shape
            )
        if not np.all(np.isfinite(times)):
            raise ValidationError("times", "must be finite", float(times[~np.isfinite(times)][0]))
        if not np.all(np.isfinite(points)):
            bad = int(np.argwhere(~np.isfinite(points))[0, 0])
            raise ValidationError(f"waypoints[{bad}]", "must be finite", points[bad].tolist())
        if times[0] != 0.0:
            raise ValidationError("times[0]", "must be 0", float(times[0]))
        steps = np.diff(times)
        if np.any(steps <= 0):
            bad = int(np.argmax(steps <= 0))
            raise ValidationError(
                f"times[{bad + 1}]",
                f"must be > times[{bad}] = {float(times[bad])!r}",
                float(times[bad + 1]),
            )
        object.__setattr__(self, "times", _frozen(times))
        object.__setattr__(self, "waypoints", _frozen(points))

    @classmethod
    def uniform(cls, waypoints: np.ndarray, horizon: float) -> Trajectory:
        """Waypoints visited at the uniform times ``linspace(0, horizon, n+1)``."""
        points = np.asarray(waypoints, dtype=float)
        return cls(np.linspace(0.0, float(horizon), points.shape[0]), points)

    @classmethod
    def hover(cls, point: np.ndarray, horizon: float) -> Trajectory:
        """Stay at ``point`` for the whole horizon."""
        p = np.asarray(point, dtype=float)
        return cls(np.array([0.0, float(horizon)]), np.vstack([p, p]))

    @property
    def horizon(self) -> float:
        """Final time T."""
        return float(self.times[-1])

    @property
    def n_segments(self) -> int:
        """Number of linear segments n."""
        return self.times.size - 1

    @property
    def durations(self) -> np.ndarray:
        """Segment durations, shape (n,)."""
        return np.diff(self.times)

    @property
    def steps(self) -> np.ndarray:
        """Segment displacement vectors, shape (n, 2)."""
        return np.diff(self.waypoints, axis=0)

    @property
    def step_lengths(self) -> np.ndarray:
        """Segment lengths, shape (n,)."""
        return np.hypot(*self.steps.T)

    @property
    def speeds(self) -> np.ndarray:
        """Constant speed on each segment, shape (n,)."""
        return self.step_lengths / self.durations

    @property
    def headings(self) -> np.ndarray:
        """Heading of each segment in radians (atan2; 0 for a hover segment), shape (n,)."""
        d = self.steps
        return np.arctan2(d[:, 1], d[:, 0])

    @property
    def length(self) -> float:
        """Path length."""
        return float(self.step_lengths.sum())

    def sample(self, t: np.ndarray | float) -> np.ndarray:
        """Position at time(s) ``t`` (clipped to [0, T]); shape (..., 2)."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.horizon)
        x = np.interp(t, self.times, self.waypoints[:, 0])
        y = np.interp(t, self.times, self.waypoints[:, 1])
        return np.stack([x, y], axis=-1)

    def resample(self, n_intervals: int) -> Trajectory:
        """The same path sampled on ``n_intervals`` uniform intervals.

        Each new segment is a chord of the old path, so it is never longer than the
        distance flown in that time: a feasible plan stays feasible.
        """
        if int(n_intervals) < 1:
            raise ValidationError("n_intervals", "must be >= 1", n_intervals)
        times = np.linspace(0.0, self.horizon, int(n_intervals) + 1)
        return Trajectory(times, self.sample(times))

    def to_dict(self) -> dict[str, list]:
        """Plain-data form: ``{"times": [...], "waypoints": [[x, y], ...]}``."""
        return {"times": self.times.tolist(), "waypoints": self.waypoints.tolist()}

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Trajectory):
            return NotImplemented
        return bool(
            np.array_equal(self.times, other.times)
            and np.array_equal(self.waypoints, other.waypoints)
        )

    __hash__ = None  # type: ignore[assignment]
