"""Exports: every format read back with its own reader, and the throughput of the read-back path.

csv (the csv module), GeoJSON (the ``geojson`` package's validation), KML (``fastkml``), and
QGroundControl plans (the required fields of the plan format, then flown as the mission
says). The round trips must lose at most the reported simplification loss.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
from datetime import UTC, datetime

import numpy as np
import pytest

from conftest import ROOT
from uavap import solve
from uavap.cli import main
from uavap.errors import ValidationError
from uavap.io import load_scenario
from uavap.io.exports import (
    DEFAULT_START,
    csv_text,
    export_result,
    geojson_dict,
    kml_text,
    plan_for,
    trajectory_from_geojson,
    trajectory_from_kml,
    trajectory_from_plan,
)
from uavap.io.geodesy import Origin
from uavap.io.results import write_result
from uavap.model import Trajectory, check_feasibility, throughput
from uavap.model.flight import (
    compass_headings,
    cumulative_bits,
    simplify,
    simplify_for_loss,
)
from uavap.model.scenario import Scenario

URBAN = ROOT / "examples" / "scenarios" / "urban-1km.toml"
PARIS = Origin(48.8566, 2.3522, 35.0)


@pytest.fixture(scope="module")
def urban() -> Scenario:
    return load_scenario(URBAN)


@pytest.fixture(scope="module")
def results(urban):
    """The urban example by the NLP (hover arc, smooth turns), the DP (lattice) and fly-hover."""
    return {m: solve(urban, m) for m in ("nlp", "dp", "flyhover", "straight")}


def _relative(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


# --------------------------------------------------------------------------- simplification


def test_simplify_stays_within_tolerance_at_every_time(results, urban):
    traj = results["nlp"].trajectory
    for tol in (0.01, 1.0, 30.0):
        simple = simplify(traj, tol)
        dense = np.linspace(0.0, traj.horizon, 20_001)
        gap = np.hypot(*(traj.sample(dense) - simple.sample(dense)).T).max()
        assert gap <= tol * (1 + 1e-9)
        assert simple.times[0] == 0.0 and simple.horizon == traj.horizon
        np.testing.assert_array_equal(simple.waypoints[[0, -1]], traj.waypoints[[0, -1]])
        assert check_feasibility(urban, simple).feasible  # chords never speed up


@pytest.mark.parametrize("max_loss", [1e-2, 1e-3, 1e-4])
def test_simplify_for_loss_meets_its_bound(results, urban, max_loss):
    for result in results.values():
        simple = simplify_for_loss(urban, result.trajectory, max_loss)
        assert simple.loss <= max_loss
        assert simple.throughput_after == pytest.approx(throughput(urban, simple.trajectory))
        assert simple.n_after <= simple.n_before
        assert len(simple.hovers) == simple.trajectory.n_segments
    nlp = simplify_for_loss(urban, results["nlp"].trajectory, 1e-3)
    assert nlp.n_after <= 12  # 601 waypoints -> a handful
    assert any(nlp.hovers)  # the hover arc at x* is kept as a hover


def test_headings_and_cumulative_bits(results, urban):
    result = results["flyhover"]
    headings = compass_headings(urban, result.trajectory)
    assert headings[0] == pytest.approx(math.degrees(math.atan2(520.9, 542.79)), abs=0.01)
    assert headings[1] is None  # hovering at x*
    cumulative = cumulative_bits(urban, result.trajectory)
    np.testing.assert_allclose(cumulative[-1], result.per_user_bits, rtol=1e-12)
    assert np.all(np.diff(cumulative, axis=0) >= 0)


# --------------------------------------------------------------------------- csv


@pytest.mark.parametrize("method", ["nlp", "dp"])
def test_csv_round_trip(results, urban, method):
    result = results[method]
    rows = list(csv.DictReader(io.StringIO(csv_text(result))))
    assert len(rows) == result.trajectory.times.size
    first = rows[0]
    for column in ("t_s", "x_m", "y_m", "altitude_m", "speed_m_s", "heading_deg",
                   "rate_1_bit_s", "rate_8_bit_s", "data_8_bit", "cumulative_bit"):
        assert column in first
    back = Trajectory(np.array([float(r["t_s"]) for r in rows]),
                      np.array([[float(r["x_m"]), float(r["y_m"])] for r in rows]))
    assert throughput(urban, back) == result.throughput
    assert float(rows[-1]["cumulative_bit"]) == pytest.approx(result.throughput_bits, rel=1e-12)
    assert all(float(r["altitude_m"]) == 100.0 for r in rows)
    speeds = [float(r["speed_m_s"]) for r in rows[:-1]]
    assert max(speeds) <= 30.0 * (1 + 1e-9)
    assert rows[-1]["speed_m_s"] == ""
    headings = [float(r["heading_deg"]) for r in rows if r["heading_deg"]]
    assert all(0.0 <= h < 360.0 for h in headings)


def test_csv_of_a_normalised_result(default_scenario):
    result = solve(default_scenario, "flyhover")
    rows = list(csv.DictReader(io.StringIO(csv_text(result))))
    assert {"t", "x", "y", "speed", "rate_1_bit_s_hz", "cumulative_bit_hz"} <= set(rows[0])
    assert float(rows[-1]["cumulative_bit_hz"]) == pytest.approx(result.throughput, rel=1e-12)


# --------------------------------------------------------------------------- geojson


@pytest.mark.parametrize("method", ["nlp", "dp"])
def test_geojson_round_trip(results, urban, method):
    geojson = pytest.importorskip("geojson")
    result = results[method]
    text = json.dumps(geojson_dict(result, PARIS))
    checked = geojson.loads(text)  # the geojson package validates (and rounds to 1e-6 deg)
    assert checked.is_valid, checked.errors()
    assert [f["geometry"]["type"] for f in checked["features"]][:2] == ["LineString", "Point"]
    data = json.loads(text)
    line = next(f for f in data["features"] if f["geometry"]["type"] == "LineString")
    coords = np.array(line["geometry"]["coordinates"])
    assert coords.shape == (result.trajectory.times.size, 3)
    # GeoJSON order is longitude, latitude; near Paris and within ~1.5 km of the origin.
    assert np.all(np.abs(coords[:, 1] - 48.8566) < 0.02)
    assert np.all(np.abs(coords[:, 0] - 2.3522) < 0.02)
    assert np.all(coords[:, 2] == 135.0)  # 100 m above the ground at 35 m
    props = line["properties"]
    stamps = [datetime.fromisoformat(s[:26] + "+00:00") for s in props["coordTimes"]]
    np.testing.assert_allclose([(s - DEFAULT_START).total_seconds() for s in stamps],
                               result.trajectory.times, atol=1e-6)
    back = trajectory_from_geojson(data)
    assert _relative(throughput(urban, back), result.throughput) < 1e-12
    # Even rounded to the geojson package's 6 decimals (0.1 m) the path keeps its value.
    assert _relative(throughput(urban, trajectory_from_geojson(checked)),
                     result.throughput) < 1e-5
    users = [f for f in data["features"] if f["properties"]["kind"] == "user"]
    assert len(users) == 8


# --------------------------------------------------------------------------- kml


@pytest.mark.parametrize("method", ["nlp", "dp"])
def test_kml_round_trip(results, urban, method):
    fastkml = pytest.importorskip("fastkml")
    result = results[method]
    start = datetime(2025, 6, 1, 12, 0, tzinfo=UTC)
    text = kml_text(result, PARIS, start_time=start)
    document = fastkml.KML.from_string(text.encode())
    placemarks = list(document.features[0].features)
    names = [p.name for p in placemarks]
    assert names[:2] == ["flight path", "timed track"] and names.count("user 1") == 1
    track = placemarks[1].kml_geometry
    items = track.track_items
    times = np.array([(i.when.dt - start).total_seconds() for i in items])
    lonlat = np.array([[i.coord.x, i.coord.y, i.coord.z] for i in items])
    assert np.all(lonlat[:, 2] == 100.0)  # relativeToGround
    line = np.array(placemarks[0].geometry.coords)  # (repeated hover points merged)
    np.testing.assert_allclose(line[[0, -1], :2], lonlat[[0, -1], :2], atol=1e-11)
    east, north = PARIS.to_local_at(lonlat[:, 1], lonlat[:, 0], 100.0)
    keep = np.concatenate([[True], np.diff(times) > 0])
    back = Trajectory(times[keep], np.column_stack([east, north])[keep])
    # fastkml reads microseconds: the read-back path is off by at most 30 m/s * 0.5 us.
    assert _relative(throughput(urban, back), result.throughput) < 1e-9
    # Ours: nanosecond stamps, degrees to 12 decimals (0.1 um).
    ours = trajectory_from_kml(text, PARIS, 100.0, start)
    assert _relative(throughput(urban, ours), result.throughput) < 1e-10


# --------------------------------------------------------------------------- qgc plan

PLAN_KEYS = {"fileType", "version", "groundStation", "mission", "geoFence", "rallyPoints"}
MISSION_KEYS = {"version", "firmwareType", "globalPlanAltitudeMode", "vehicleType",
                "cruiseSpeed", "hoverSpeed", "items", "plannedHomePosition"}
ITEM_KEYS = {"type", "autoContinue", "command", "doJumpId", "frame", "params"}


def _check_plan_schema(plan: dict) -> None:
    """The required fields of QGroundControl's plan format (docs: File Formats / Plan)."""
    assert PLAN_KEYS <= set(plan)
    assert plan["fileType"] == "Plan" and plan["version"] == 1
    mission = plan["mission"]
    assert MISSION_KEYS <= set(mission)
    assert mission["version"] == 2 and mission["vehicleType"] == 2
    assert len(mission["plannedHomePosition"]) == 3
    assert plan["geoFence"] == {"circles": [], "polygons": [], "version": 2}
    assert plan["rallyPoints"] == {"points": [], "version": 2}
    items = mission["items"]
    assert items, "a plan needs at least one mission item"
    for number, item in enumerate(items, start=1):
        assert ITEM_KEYS <= set(item)
        assert item["type"] == "SimpleItem" and item["doJumpId"] == number
        assert len(item["params"]) == 7
        if item["command"] in (16, 19, 21, 22):
            assert item["frame"] == 3  # MAV_FRAME_GLOBAL_RELATIVE_ALT
            assert item["AltitudeMode"] == 1 and "AMSLAltAboveTerrain" in item
        if item["command"] == 178:
            assert item["frame"] == 2 and item["params"][0] == 1  # ground speed
            assert item["params"][1] > 0
    commands = [i["command"] for i in items]
    assert commands[0] == 22 and commands[-1] == 21
    assert set(commands) <= {16, 19, 21, 22, 178}


@pytest.mark.parametrize("method", ["nlp", "dp", "flyhover", "straight"])
@pytest.mark.parametrize("max_loss", [1e-3, 1e-4])
def test_qgc_plan_round_trip(results, urban, method, max_loss, tmp_path):
    result = results[method]
    path = tmp_path / "mission.plan"
    report = export_result(result, "qgc-plan", path, origin=PARIS, max_loss=max_loss)
    plan = json.loads(path.read_text())
    _check_plan_schema(plan)
    flown = trajectory_from_plan(plan, PARIS, 100.0)
    assert flown.horizon == pytest.approx(200.0, abs=1e-6)
    loss = (result.throughput - throughput(urban, flown)) / result.throughput
    simple = report.simplification
    assert loss == pytest.approx(simple.loss, abs=1e-12)
    assert loss <= max_loss
    assert simple.throughput_before == result.throughput
    commands = [i["command"] for i in plan["mission"]["items"]]
    if method in ("flyhover", "dp"):
        # The hover at x* is a loiter with its hover time.
        loiters = [i for i in plan["mission"]["items"] if i["command"] == 19]
        assert loiters and max(i["params"][0] for i in loiters) > 140.0
    if method == "straight":
        assert commands == [22, 178, 16, 21]
        assert plan["mission"]["items"][1]["params"][1] == pytest.approx(1000 * 2**0.5 / 200)


def test_qgc_plan_speed_changes_per_leg(results):
    plan, report = plan_for(results["nlp"], PARIS, 1e-4)
    items = plan["mission"]["items"]
    speeds = [i["params"][1] for i in items if i["command"] == 178]
    assert len(speeds) >= 2 and max(speeds) <= 30.0 * (1 + 1e-9)
    # Every leg is announced by the speed it is flown at: consecutive changes differ.
    assert all(a != b for a, b in itertools.pairwise(speeds))
    assert report.n_after == sum(1 for i in items if i["command"] in (16, 19))


# --------------------------------------------------------------------------- refusals, CLI


def test_geodetic_exports_need_metres(default_scenario, tmp_path):
    result = solve(default_scenario, "flyhover")
    for fmt in ("geojson", "kml", "qgc-plan"):
        with pytest.raises(ValidationError, match="needs a scenario in metres"):
            export_result(result, fmt, tmp_path / "x", origin=PARIS)
    export_result(result, "csv", tmp_path / "x.csv")


def test_plan_needs_an_origin(results, tmp_path):
    with pytest.raises(ValidationError, match="origin is required"):
        export_result(results["straight"], "qgc-plan", tmp_path / "m.plan")
    with pytest.raises(ValidationError, match="must be in"):
        Origin.parse("91,0")
    assert Origin.parse("48.1, 11.5, 520") == Origin(48.1, 11.5, 520.0)


def test_cli_export(results, tmp_path, capsys):
    path = tmp_path / "r.json"
    write_result(path, results["dp"])
    for fmt, suffix in (("csv", ".csv"), ("geojson", ".geojson"), ("kml", ".kml")):
        assert main(["export", str(path), "--format", fmt]) == 0
        assert (tmp_path / f"r{suffix}").stat().st_size > 1000
    out = tmp_path / "flight.plan"
    assert main(["export", str(path), "--format", "qgc-plan", "--origin", "48.8566,2.3522",
                 "--out", str(out), "--max-loss", "0.0005", "--firmware", "ardupilot"]) == 0
    text = capsys.readouterr().out
    assert "throughput loss" in text and "allowed 0.05 %" in text and "Gbit as flown" in text
    plan = json.loads(out.read_text())
    _check_plan_schema(plan)
    assert plan["mission"]["firmwareType"] == 3
    assert main(["export", str(path), "--format", "qgc-plan"]) == 2
    assert "origin is required" in capsys.readouterr().err
    assert main(["export", str(path), "--format", "kml", "--start-time", "yesterday"]) == 2
