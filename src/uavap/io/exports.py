"""Plans for other software: CSV tables, GeoJSON and KML paths, QGroundControl missions.

``uavap export RESULT.json --format csv|geojson|kml|qgc-plan [--origin LAT,LON] [--out FILE]``
calls :func:`export_result`. Every file is written atomically.

csv
    One row per waypoint: ``t, x, y, altitude, speed, heading_deg``, each user's rate and
    cumulative data, and the cumulative weighted throughput (units in the column names:
    ``t_s, x_m, ...`` in physical units; bits and bit/s where the scenario has a bandwidth).
geojson, kml
    The path as a time-stamped line in geodetic coordinates (x east and y north of the
    origin, :class:`uavap.io.geodesy.Origin`): a GeoJSON ``LineString`` feature whose
    ``times`` (seconds from take-off) and ``coordTimes`` (ISO 8601) follow its coordinates,
    and a KML document with the line and a ``gx:Track`` (``when`` / ``gx:coord``); the users
    as points.
qgc-plan
    A QGroundControl ``.plan`` (JSON, file version 1, mission version 2; the format PX4 and
    ArduPilot ground stations load): ``MAV_CMD_NAV_TAKEOFF`` (22) at the start,
    ``MAV_CMD_DO_CHANGE_SPEED`` (178, ground speed) before every leg whose speed changes,
    ``MAV_CMD_NAV_WAYPOINT`` (16) where the path turns or changes speed,
    ``MAV_CMD_NAV_LOITER_TIME`` (19) with the hover time at each hover point, and
    ``MAV_CMD_NAV_LAND`` (21) at the end; altitudes relative to home (``MAV_FRAME_GLOBAL_
    RELATIVE_ALT``). The path is simplified (:func:`uavap.model.flight.simplify_for_loss`)
    to the coarsest plan whose throughput, flown as the mission says, is within ``max_loss``
    of the result's; :class:`ExportReport` states the loss.

The geodetic formats need a scenario in metres (``units = "si"``); the csv works for both.
:func:`trajectory_from_geojson`, :func:`trajectory_from_kml` and
:func:`trajectory_from_plan` read the paths back (the plan as flown: straight legs at the
commanded speeds, loiters for their times).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np

from uavap.errors import MISSING, FileFormatError, ValidationError
from uavap.io.atomic import atomic_write_text
from uavap.io.geodesy import DEFAULT_ORIGIN, Origin
from uavap.model import units
from uavap.model.channel import rates
from uavap.model.evaluation import throughput
from uavap.model.flight import (
    STILL_FRACTION,
    Simplification,
    compass_headings,
    cumulative_bits,
    simplify_for_loss,
)
from uavap.model.scenario import Scenario
from uavap.model.trajectory import Trajectory
from uavap.result import Result

EXPORT_FORMATS = ("csv", "geojson", "kml", "qgc-plan")
#: The suffix of each format's file.
SUFFIXES = {"csv": ".csv", "geojson": ".geojson", "kml": ".kml", "qgc-plan": ".plan"}
#: Time stamps count from this instant unless another start time is given.
DEFAULT_START = datetime(1970, 1, 1, tzinfo=UTC)
#: The default largest throughput loss of a simplified mission (0.1 %).
DEFAULT_MAX_LOSS = 1e-3

KML_NS = "http://www.opengis.net/kml/2.2"
GX_NS = "http://www.google.com/kml/ext/2.2"

# MAVLink commands and frames used in the plan (MAV_CMD, MAV_FRAME, MAV_AUTOPILOT, MAV_TYPE).
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LOITER_TIME = 19
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
SPEED_TYPE_GROUNDSPEED = 1
#: QGroundControl's AltitudeMode for MAV_FRAME_GLOBAL_RELATIVE_ALT.
QGC_ALTITUDE_RELATIVE = 1
FIRMWARE_TYPES = {"px4": 12, "ardupilot": 3, "generic": 0}
MAV_TYPE_QUADROTOR = 2
#: Hovers shorter than this (seconds) are not written as loiters.
MIN_LOITER_S = 1e-3


@dataclass(frozen=True)
class ExportReport:
    """What :func:`export_result` wrote.

    Attributes
    ----------
    path : Path
    format : str
    n_points : int
        Waypoints (rows, coordinates or mission waypoints) written.
    simplification : Simplification or None
        For ``qgc-plan``: the simplified path; ``loss`` is the throughput loss of the mission
        as flown (read back from the plan) relative to the result.
    origin : Origin or None
        For the geodetic formats.
    """

    path: Path
    format: str
    n_points: int
    simplification: Simplification | None = None
    origin: Origin | None = None

    def summary(self) -> str:
        """One line for humans."""
        text = f"{self.format} {self.path} ({self.n_points} points"
        if self.origin is not None:
            text += f", origin {self.origin.latitude:.7g}, {self.origin.longitude:.7g}"
        text += ")"
        if self.simplification is not None:
            text += f"; {self.simplification.summary()}"
        return text


# --------------------------------------------------------------------------- helpers


def _require_metres(result: Result, fmt: str) -> None:
    if not units.is_si(result.scenario):
        raise ValidationError(
            "format", f"{fmt} needs a scenario in metres (units = 'si', docs/units.md); this "
            "result is in normalised units (lengths in units of the altitude)", MISSING)


def _stamp(start: datetime, seconds: float) -> str:
    """``start + seconds`` as ISO 8601 in UTC with nanoseconds and a ``Z``."""
    total = start.microsecond / 1e6 + float(seconds)
    whole = math.floor(total)
    nanos = round((total - whole) * 1e9)
    if nanos == 1_000_000_000:
        whole, nanos = whole + 1, 0
    moment = start.replace(microsecond=0) + timedelta(seconds=whole)
    return moment.astimezone(UTC).strftime("%Y-%m-%dT%H:%M:%S") + f".{nanos:09d}Z"


def _seconds_since(start: datetime, text: str) -> float:
    """Seconds from ``start`` to an ISO 8601 stamp (any number of fraction digits)."""
    text = text.strip().replace("Z", "+00:00")
    head, _, rest = text.partition(".")
    fraction, zone = rest, ""
    for mark in ("+", "-"):
        if mark in rest:
            fraction, zone = rest.split(mark, 1)[0], mark + rest.split(mark, 1)[1]
    moment = datetime.fromisoformat(head + zone)
    if moment.tzinfo is None:
        moment = moment.replace(tzinfo=UTC)
    return (moment - start).total_seconds() + (float("0." + fraction) if fraction else 0.0)


def _increasing(times: np.ndarray, points: np.ndarray) -> Trajectory:
    """A trajectory from read-back samples, dropping any not later than the one before."""
    keep = np.ones(times.size, dtype=bool)
    last = -math.inf
    for i, t in enumerate(times):
        keep[i] = t > last
        last = max(last, t)
    return Trajectory(times[keep] - times[0], points[keep])


def _geodetic_path(result: Result, origin: Origin) -> tuple[np.ndarray, np.ndarray, float]:
    """Latitudes and longitudes of the waypoints at flight altitude, and that altitude."""
    traj = result.trajectory
    h = result.scenario.uav.altitude
    lat, lon, _ = origin.to_geodetic(traj.waypoints[:, 0], traj.waypoints[:, 1], h)
    return lat, lon, h


# --------------------------------------------------------------------------- csv


def csv_text(result: Result) -> str:
    """The plan as a CSV table, one row per waypoint (see the module docstring)."""
    sc, traj = result.scenario, result.trajectory
    si = units.is_si(sc)
    bandwidth = sc.channel.bandwidth_hz
    suffix = {"t": "_s", "len": "_m", "speed": "_m_s"} if si else {"t": "", "len": "", "speed": ""}
    rate_unit, data_unit, factor = (("bit_s", "bit", bandwidth) if bandwidth is not None
                                    else ("bit_s_hz", "bit_hz", 1.0))
    k = sc.n_users
    header = [f"t{suffix['t']}", f"x{suffix['len']}", f"y{suffix['len']}",
              f"altitude{suffix['len']}", f"speed{suffix['speed']}", "heading_deg",
              *(f"rate_{i + 1}_{rate_unit}" for i in range(k)),
              *(f"data_{i + 1}_{data_unit}" for i in range(k)),
              f"cumulative_{data_unit}"]
    user_rates = rates(sc, traj.waypoints) * factor
    cumulative = cumulative_bits(sc, traj) * factor
    total = cumulative @ sc.weights
    speeds = traj.speeds.tolist()
    headings = compass_headings(sc, traj)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    for i in range(traj.times.size):
        last = i == traj.n_segments
        heading = None if last else headings[i]
        writer.writerow([repr(float(traj.times[i])), repr(float(traj.waypoints[i, 0])),
                         repr(float(traj.waypoints[i, 1])), repr(sc.uav.altitude),
                         "" if last else repr(speeds[i]),
                         "" if heading is None else repr(heading),
                         *(repr(float(v)) for v in user_rates[i]),
                         *(repr(float(v)) for v in cumulative[i]), repr(float(total[i]))])
    return buffer.getvalue()


# --------------------------------------------------------------------------- geojson


def geojson_dict(result: Result, origin: Origin = DEFAULT_ORIGIN, *,
                 start_time: datetime = DEFAULT_START) -> dict[str, Any]:
    """The path as a GeoJSON FeatureCollection (RFC 7946): a LineString and the users."""
    _require_metres(result, "geojson")
    sc, traj = result.scenario, result.trajectory
    lat, lon, h = _geodetic_path(result, origin)
    height = origin.height + h
    path = {
        "type": "Feature",
        "geometry": {"type": "LineString",
                     "coordinates": [[float(x), float(y), height]
                                     for x, y in zip(lon, lat, strict=True)]},
        "properties": {
            "kind": "flight path", "name": sc.name, "method": result.method,
            "status": result.status, "altitude_m": h, "origin": origin.as_list(),
            "start_time": _stamp(start_time, 0.0),
            "times": traj.times.tolist(),
            "coordTimes": [_stamp(start_time, t) for t in traj.times],
            "speeds_m_s": traj.speeds.tolist(),
            "throughput_bit_hz": result.throughput,
            "throughput_bits": result.throughput_bits,
            "throughput": units.format_throughput(sc, result.throughput),
        },
    }
    ulat, ulon, _ = origin.to_geodetic(sc.user_positions[:, 0], sc.user_positions[:, 1], 0.0)
    bits = result.per_user_throughput_bits
    users = [{
        "type": "Feature",
        "geometry": {"type": "Point", "coordinates": [float(ulon[k]), float(ulat[k]),
                                                      origin.height]},
        "properties": {"kind": "user", "index": k + 1, "weight": user.weight,
                       "power_w": user.power, "bit_hz": float(result.per_user_bits[k]),
                       "bits": None if bits is None else float(bits[k])},
    } for k, user in enumerate(sc.users)]
    return {"type": "FeatureCollection", "features": [path, *users]}


def trajectory_from_geojson(data: Mapping[str, Any], origin: Origin | None = None
                            ) -> Trajectory:
    """The flight path of a GeoJSON written by :func:`geojson_dict`, in local metres."""
    try:
        feature = next(f for f in data["features"]
                       if f["geometry"]["type"] == "LineString")
        coords = np.asarray(feature["geometry"]["coordinates"], dtype=float)
        props = feature["properties"]
        times = np.asarray(props["times"], dtype=float)
        if origin is None:
            origin = Origin(*props["origin"])
    except (KeyError, StopIteration, TypeError, ValueError) as err:
        raise FileFormatError(f"not a uavap GeoJSON flight path ({err!r})") from None
    altitude = float(props.get("altitude_m", coords[0, 2] - origin.height))
    east, north = origin.to_local_at(coords[:, 1], coords[:, 0], altitude)
    return _increasing(times, np.column_stack([east, north]))


# --------------------------------------------------------------------------- kml


def _coord(lon: float, lat: float, alt: float, sep: str = ",") -> str:
    """Fixed-point degrees (12 decimals, ~0.1 um; no exponent, which some viewers refuse)."""
    return sep.join((f"{float(lon):.12f}", f"{float(lat):.12f}", repr(float(alt))))


def kml_text(result: Result, origin: Origin = DEFAULT_ORIGIN, *,
             start_time: datetime = DEFAULT_START) -> str:
    """The path as KML 2.2: a LineString, a time-stamped ``gx:Track`` and the users."""
    _require_metres(result, "kml")
    sc, traj = result.scenario, result.trajectory
    lat, lon, h = _geodetic_path(result, origin)
    ET.register_namespace("", KML_NS)
    ET.register_namespace("gx", GX_NS)

    def sub(parent: ET.Element, tag: str, text: str | None = None, ns: str = KML_NS
            ) -> ET.Element:
        element = ET.SubElement(parent, f"{{{ns}}}{tag}")
        if text is not None:
            element.text = text
        return element

    root = ET.Element(f"{{{KML_NS}}}kml")
    doc = sub(root, "Document")
    sub(doc, "name", f"{sc.name or 'uavap'}: {result.method}, "
                     f"{units.format_throughput(sc, result.throughput)}")
    sub(doc, "description", f"uavap plan ({result.status}); altitude {h:g} m above ground; "
                            f"origin {origin.latitude!r}, {origin.longitude!r}")
    line = sub(doc, "Placemark")
    sub(line, "name", "flight path")
    span = sub(line, "TimeSpan")
    sub(span, "begin", _stamp(start_time, 0.0))
    sub(span, "end", _stamp(start_time, traj.horizon))
    geometry = sub(line, "LineString")
    sub(geometry, "altitudeMode", "relativeToGround")
    sub(geometry, "coordinates", " ".join(_coord(x, y, h) for x, y in zip(lon, lat, strict=True)))
    track_mark = sub(doc, "Placemark")
    sub(track_mark, "name", "timed track")
    track = sub(track_mark, "Track", ns=GX_NS)
    sub(track, "altitudeMode", "relativeToGround")
    for t in traj.times:
        sub(track, "when", _stamp(start_time, t))
    for x, y in zip(lon, lat, strict=True):
        sub(track, "coord", _coord(x, y, h, " "), ns=GX_NS)
    ulat, ulon, _ = origin.to_geodetic(sc.user_positions[:, 0], sc.user_positions[:, 1], 0.0)
    for k in range(sc.n_users):
        mark = sub(doc, "Placemark")
        sub(mark, "name", f"user {k + 1}")
        point = sub(mark, "Point")
        sub(point, "coordinates", _coord(ulon[k], ulat[k], 0.0))
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, "unicode") + "\n"


def trajectory_from_kml(text: str, origin: Origin, altitude: float,
                        start_time: datetime = DEFAULT_START) -> Trajectory:
    """The ``gx:Track`` of a KML written by :func:`kml_text`, in local metres.

    ``altitude`` is the flight altitude above ground (the track's relativeToGround height).
    """
    root = ET.fromstring(text)
    track = root.find(f".//{{{GX_NS}}}Track")
    if track is None:
        raise FileFormatError("no gx:Track in the KML")
    times = np.array([_seconds_since(start_time, w.text or "")
                      for w in track.findall(f"{{{KML_NS}}}when")])
    coords = np.array([[float(v) for v in (c.text or "").split()]
                       for c in track.findall(f"{{{GX_NS}}}coord")])
    east, north = origin.to_local_at(coords[:, 1], coords[:, 0], altitude)
    return _increasing(times, np.column_stack([east, north]))


# --------------------------------------------------------------------------- qgc plan


def _item(command: int, params: list[Any], jump_id: int, *, altitude: float | None = None,
          frame: int = MAV_FRAME_GLOBAL_RELATIVE_ALT) -> dict[str, Any]:
    """A SimpleItem; items with a position carry QGroundControl's altitude fields."""
    item: dict[str, Any] = {"autoContinue": True, "command": command, "doJumpId": jump_id,
                            "frame": frame, "params": params, "type": "SimpleItem"}
    if altitude is not None:
        item = {"AMSLAltAboveTerrain": None, "Altitude": altitude,
                "AltitudeMode": QGC_ALTITUDE_RELATIVE, **item}
    return item


def _mission_legs(scenario: Scenario, plan: Trajectory, hovers: tuple[bool, ...] = ()
                  ) -> list[tuple[str, np.ndarray, float]]:
    """The simplified plan as ``("fly", point, speed)`` and ``("loiter", point, seconds)``.

    A leg is a loiter where the original plan hovers all along it (``hovers``), or where it
    is no longer than ``STILL_FRACTION`` altitudes.
    """
    eps = STILL_FRACTION * scenario.uav.altitude
    legs: list[tuple[str, np.ndarray, float]] = []
    for i in range(plan.n_segments):
        a, b = plan.waypoints[i], plan.waypoints[i + 1]
        duration = float(plan.durations[i])
        if (hovers and hovers[i]) or math.dist(a, b) <= eps:
            if legs and legs[-1][0] == "loiter":
                legs[-1] = ("loiter", legs[-1][1], legs[-1][2] + duration)
            else:
                legs.append(("loiter", a, duration))
        else:
            legs.append(("fly", b, math.dist(a, b) / duration))
    return legs


def qgc_plan_dict(result: Result, origin: Origin, plan: Trajectory, *,
                  firmware: str = "px4", hovers: tuple[bool, ...] = ()) -> dict[str, Any]:
    """The QGroundControl plan of the (simplified) trajectory ``plan`` of ``result``.

    ``hovers`` flags the legs of ``plan`` that hover (:class:`Simplification`); they become
    loiters at their first point.
    """
    _require_metres(result, "qgc-plan")
    if firmware not in FIRMWARE_TYPES:
        raise ValidationError("firmware", f"must be one of {', '.join(FIRMWARE_TYPES)}",
                              firmware)
    sc = result.scenario
    h = sc.uav.altitude

    def geo(point: np.ndarray) -> tuple[float, float]:
        lat, lon, _ = origin.to_geodetic(np.array([point[0]]), np.array([point[1]]), h)
        return float(lat[0]), float(lon[0])

    items: list[dict[str, Any]] = []

    def add(command: int, params: list[Any], **kwargs: Any) -> None:
        items.append(_item(command, params, len(items) + 1, **kwargs))

    lat, lon = geo(plan.waypoints[0])
    add(MAV_CMD_NAV_TAKEOFF, [0, 0, 0, None, lat, lon, h], altitude=h)
    speed: float | None = None
    legs = _mission_legs(sc, plan, hovers)
    for kind, point, value in legs:
        lat, lon = geo(point)
        if kind == "loiter":
            if value < MIN_LOITER_S:  # a rounding-size hover (e.g. at the end): nothing to do
                continue
            # A loiter right after arriving replaces the arrival waypoint: it flies there,
            # then holds for the hover time (the hover point of Props. 1-2).
            if items[-1]["command"] == MAV_CMD_NAV_WAYPOINT:
                items.pop()
            add(MAV_CMD_NAV_LOITER_TIME, [value, 0, 0, None, lat, lon, h], altitude=h)
            continue
        if speed is None or abs(value - speed) > 1e-9 * sc.uav.max_speed:
            add(MAV_CMD_DO_CHANGE_SPEED, [SPEED_TYPE_GROUNDSPEED, value, -1, 0, 0, 0, 0],
                frame=MAV_FRAME_MISSION)
            speed = value
        add(MAV_CMD_NAV_WAYPOINT, [0, 0, 0, None, lat, lon, h], altitude=h)
    lat, lon = geo(plan.waypoints[-1])
    add(MAV_CMD_NAV_LAND, [0, 0, 0, None, lat, lon, 0], altitude=0)
    home_lat, home_lon = geo(plan.waypoints[0])
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": sc.uav.max_speed,
            "firmwareType": FIRMWARE_TYPES[firmware],
            "globalPlanAltitudeMode": QGC_ALTITUDE_RELATIVE,
            "hoverSpeed": sc.uav.max_speed,
            "items": items,
            "plannedHomePosition": [home_lat, home_lon, origin.height],
            "vehicleType": MAV_TYPE_QUADROTOR,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def trajectory_from_plan(plan: Mapping[str, Any], origin: Origin, altitude: float
                         ) -> Trajectory:
    """The mission of a QGroundControl plan as flown: straight legs at the commanded speeds.

    Starts at the take-off point at t = 0 (at altitude); ``MAV_CMD_DO_CHANGE_SPEED`` sets the
    ground speed of the following legs; ``MAV_CMD_NAV_WAYPOINT`` flies to its point;
    ``MAV_CMD_NAV_LOITER_TIME`` flies to its point and holds for ``param1`` seconds; the
    landing ends the flight. ``altitude`` is the flight altitude (relative to home).
    """
    try:
        items = list(plan["mission"]["items"])
        speed = float(plan["mission"]["hoverSpeed"])
    except (KeyError, TypeError, ValueError) as err:
        raise FileFormatError(f"not a QGroundControl plan ({err!r})") from None
    times: list[float] = []
    points: list[np.ndarray] = []

    def local(params: list[Any]) -> np.ndarray:
        east, north = origin.to_local_at(np.array([params[4]]), np.array([params[5]]),
                                         altitude)
        return np.array([east[0], north[0]])

    def fly_to(target: np.ndarray) -> None:
        distance = math.dist(points[-1], target)
        if distance > 0:
            times.append(times[-1] + distance / speed)
            points.append(target)

    for item in items:
        command, params = int(item["command"]), item["params"]
        if command == MAV_CMD_NAV_TAKEOFF:
            times, points = [0.0], [local(params)]
        elif command == MAV_CMD_DO_CHANGE_SPEED:
            if float(params[1]) > 0:
                speed = float(params[1])
        elif command == MAV_CMD_NAV_WAYPOINT:
            fly_to(local(params))
        elif command == MAV_CMD_NAV_LOITER_TIME:
            fly_to(local(params))
            if float(params[0]) > 0:
                times.append(times[-1] + float(params[0]))
                points.append(points[-1])
        elif command == MAV_CMD_NAV_LAND:
            fly_to(local(params))
            break
    if not points:
        raise FileFormatError("the plan has no take-off item")
    return Trajectory(np.array(times), np.array(points))


def plan_for(result: Result, origin: Origin, max_loss: float = DEFAULT_MAX_LOSS, *,
             firmware: str = "px4") -> tuple[dict[str, Any], Simplification]:
    """The QGroundControl plan of ``result`` simplified to lose at most ``max_loss``.

    The returned :class:`Simplification` measures the mission as flown (read back with
    :func:`trajectory_from_plan`) against the result's throughput. Should that exceed
    ``max_loss`` (it does not in practice: the read-back differs by rounding), the bound is
    tightened until it holds.
    """
    _require_metres(result, "qgc-plan")
    sc = result.scenario
    bound = max_loss
    for _ in range(8):
        simple = simplify_for_loss(sc, result.trajectory, bound)
        plan = qgc_plan_dict(result, origin, simple.trajectory, firmware=firmware,
                             hovers=simple.hovers)
        flown = trajectory_from_plan(plan, origin, sc.uav.altitude)
        after = throughput(sc, flown)
        before = result.throughput
        loss = (before - after) / abs(before) if before else 0.0
        if loss <= max_loss:
            break
        bound *= 0.5
    report = Simplification(flown, simple.tolerance, result.trajectory.times.size,
                            sum(1 for i in plan["mission"]["items"]
                                if i["command"] in (MAV_CMD_NAV_WAYPOINT,
                                                    MAV_CMD_NAV_LOITER_TIME)),
                            before, after, loss, max_loss, simple.hovers)
    return plan, report


# --------------------------------------------------------------------------- front door


def default_export_path(result_path: str | os.PathLike[str], fmt: str) -> Path:
    """``RESULT.csv`` / ``.geojson`` / ``.kml`` / ``.plan`` next to the result file."""
    return Path(result_path).with_suffix(SUFFIXES[fmt])


def export_result(result: Result, fmt: str, path: str | os.PathLike[str], *,
                  origin: Origin | None = None, max_loss: float = DEFAULT_MAX_LOSS,
                  start_time: datetime = DEFAULT_START, firmware: str = "px4") -> ExportReport:
    """Write ``result`` in format ``fmt`` (one of :data:`EXPORT_FORMATS`) atomically.

    Parameters
    ----------
    result : Result
    fmt : str
        ``"csv"``, ``"geojson"``, ``"kml"`` or ``"qgc-plan"``.
    path : path
        The file to write.
    origin : Origin, optional
        Where the scenario's (0, 0) is (geodetic formats). Default (0, 0) for GeoJSON and
        KML; a QGroundControl plan needs it given (a real take-off point).
    max_loss : float
        For ``qgc-plan``: the largest fraction of throughput the simplification may lose.
    start_time : datetime
        The instant of t = 0 for the time stamps (GeoJSON, KML).
    firmware : {"px4", "ardupilot", "generic"}
        For ``qgc-plan``: the plan's ``firmwareType``.
    """
    if fmt not in EXPORT_FORMATS:
        raise ValidationError("format", f"must be one of {', '.join(EXPORT_FORMATS)}", fmt)
    target = Path(path)
    if fmt == "csv":
        atomic_write_text(target, csv_text(result))
        return ExportReport(target, fmt, result.trajectory.times.size)
    if fmt == "qgc-plan":
        if origin is None:
            raise ValidationError("origin", "is required for a flight plan (the take-off point "
                                  "of the scenario's (0, 0)): --origin LAT,LON[,HEIGHT]",
                                  MISSING)
        plan, report = plan_for(result, origin, max_loss, firmware=firmware)
        atomic_write_text(target, json.dumps(plan, indent=4) + "\n")
        return ExportReport(target, fmt, report.n_after, report, origin)
    origin = DEFAULT_ORIGIN if origin is None else origin
    if fmt == "geojson":
        data = geojson_dict(result, origin, start_time=start_time)
        atomic_write_text(target, json.dumps(data, indent=1) + "\n")
    else:
        atomic_write_text(target, kml_text(result, origin, start_time=start_time))
    return ExportReport(target, fmt, result.trajectory.times.size, None, origin)


__all__ = [
    "DEFAULT_MAX_LOSS",
    "DEFAULT_ORIGIN",
    "DEFAULT_START",
    "EXPORT_FORMATS",
    "FIRMWARE_TYPES",
    "SUFFIXES",
    "ExportReport",
    "Origin",
    "csv_text",
    "default_export_path",
    "export_result",
    "geojson_dict",
    "kml_text",
    "plan_for",
    "qgc_plan_dict",
    "trajectory_from_geojson",
    "trajectory_from_kml",
    "trajectory_from_plan",
]
