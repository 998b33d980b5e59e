"""The scenario's metres on the Earth: a local East-North-Up frame at a geodetic origin.

A scenario in physical units has its ground coordinates in metres; for the geodetic
exports (GeoJSON, KML, QGroundControl plans) x is east and y is north of an origin
(latitude, longitude in degrees WGS84, and the ellipsoidal height of the ground there),
and the UAV flies at ``altitude`` metres up in that frame. The conversions are pymap3d's
(``enu2geodetic`` / ``geodetic2enu`` on the WGS84 ellipsoid), imported when first used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uavap.errors import ValidationError


@dataclass(frozen=True)
class Origin:
    """The geodetic point at the scenario's (0, 0).

    Attributes
    ----------
    latitude, longitude : float
        Degrees (WGS84); latitude in [-90, 90], longitude in [-180, 180].
    height : float
        Ellipsoidal height of the ground at the origin in metres (the home altitude).
    """

    latitude: float
    longitude: float
    height: float = 0.0

    def __post_init__(self) -> None:
        for name in ("latitude", "longitude", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
                    value):
                raise ValidationError(f"origin.{name}", "must be a finite number", value)
        if not -90.0 <= self.latitude <= 90.0:
            raise ValidationError("origin.latitude", "must be in [-90, 90] degrees", self.latitude)
        if not -180.0 <= self.longitude <= 180.0:
            raise ValidationError("origin.longitude", "must be in [-180, 180] degrees",
                                  self.longitude)

    @classmethod
    def parse(cls, text: str) -> Origin:
        """``"LAT,LON"`` or ``"LAT,LON,HEIGHT"`` (degrees, degrees, metres)."""
        parts = [p.strip() for p in str(text).split(",")]
        if len(parts) not in (2, 3):
            raise ValidationError("origin", "must be LAT,LON or LAT,LON,HEIGHT", text)
        try:
            values = [float(p) for p in parts]
        except ValueError:
            raise ValidationError("origin", "must be numbers LAT,LON[,HEIGHT]", text) from None
        return cls(*values)

    def to_geodetic(self, east: np.ndarray, north: np.ndarray, up: float | np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Latitudes, longitudes (degrees) and ellipsoidal heights of local ENU points."""
        import pymap3d

        east = np.asarray(east, dtype=float)
        up = np.broadcast_to(np.asarray(up, dtype=float), east.shape)
        lat, lon, h = pymap3d.enu2geodetic(east, np.asarray(north, dtype=float), up,
                                           self.latitude, self.longitude, self.height)
        return np.asarray(lat, dtype=float), np.asarray(lon, dtype=float), np.asarray(h)

    def to_local(self, latitude: np.ndarray, longitude: np.ndarray,
                 height: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """East, north, up (metres) of geodetic points (degrees, ellipsoidal height)."""
        import pymap3d

        lat = np.asarray(latitude, dtype=float)
        height = np.broadcast_to(np.asarray(height, dtype=float), lat.shape)
        east, north, up = pymap3d.geodetic2enu(lat, np.asarray(longitude, dtype=float), height,
                                               self.latitude, self.longitude, self.height)
        return np.asarray(east, dtype=float), np.asarray(north, dtype=float), np.asarray(up)

    def to_local_at(self, latitude: np.ndarray, longitude: np.ndarray, up: float,
                    iterations: int = 3) -> tuple[np.ndarray, np.ndarray]:
        """East and north (metres) of geodetic points whose local up is ``up``.

        The inverse of :meth:`to_geodetic` at that ``up`` (the flight altitude), exact to
        rounding. The ellipsoidal height of such a point is not in the file (a plan holds
        the altitude above home); a few fixed-point steps find it (the tangent plane drops
        below the ellipsoid by about d^2 / 2R, 0.16 m at 1.4 km).
        """
        lat = np.asarray(latitude, dtype=float)
        height = np.full(lat.shape, self.height + float(up))
        for _ in range(iterations):
            east, north, current = self.to_local(lat, longitude, height)
            height = height + (float(up) - current)
        east, north, _ = self.to_local(lat, longitude, height)
        return east, north

    def as_list(self) -> list[float]:
        """``[latitude, longitude, height]``."""
        return [self.latitude, self.longitude, self.height]


#: The origin used when none is given (on the equator at the prime meridian).
DEFAULT_ORIGIN = Origin(0.0, 0.0, 0.0)

__all__ = ["DEFAULT_ORIGIN", "Origin"]
