"""Physical units: scenario files in metres, dBm and dB; the normalised twin; readable bits."""

from __future__ import annotations

import copy
import math
import tomllib

import numpy as np
import pytest

from conftest import ROOT
from uavap import solve
from uavap.errors import ValidationError
from uavap.io import load_scenario
from uavap.model import Channel, Scenario, User
from uavap.model.channel import rates
from uavap.model.physical import db_to_linear, dbm_to_watts, noise_watts, watts_to_dbm
from uavap.model.units import (
    format_rate,
    format_throughput,
    length_label,
    normalise,
    speed_label,
    time_label,
    to_bits,
)
from uavap.result import make_result
from uavap.util import format_bit_rate, format_bits

URBAN_TOML = ROOT / "examples" / "scenarios" / "urban-1km.toml"


@pytest.fixture(scope="module")
def urban() -> Scenario:
    return load_scenario(URBAN_TOML)


@pytest.fixture()
def urban_dict() -> dict:
    with URBAN_TOML.open("rb") as f:
        return tomllib.load(f)


def test_conversions() -> None:
    assert dbm_to_watts(20.0) == pytest.approx(0.1, rel=1e-15)
    assert dbm_to_watts(30.0) == 1.0
    assert watts_to_dbm(0.1) == pytest.approx(20.0, rel=1e-15)
    assert db_to_linear(-60.0) == pytest.approx(1e-6, rel=1e-15)
    # -174 dBm/Hz over 1 MHz is -114 dBm.
    assert watts_to_dbm(noise_watts(None, -174.0, 1e6)) == pytest.approx(-114.0, abs=1e-12)


def test_urban_scenario_is_physical(urban: Scenario) -> None:
    assert urban.units == "si"
    assert urban.channel.bandwidth_hz == 1e6
    assert urban.channel.noise_power == pytest.approx(1e-14, rel=1e-12)
    # g_k = P beta0 / sigma^2 = 0.1 W * 1e-6 / 1e-14 W, as the papers write it.
    np.testing.assert_allclose(urban.snr_gains, 1e7, rtol=1e-12)
    assert urban.n_users == 8
    assert urban.uav.altitude == 100.0 and urban.uav.max_speed == 30.0
    assert urban.horizon == 200.0


def test_physical_round_trip(urban: Scenario) -> None:
    data = urban.to_dict()
    assert data["units"] == "si"
    assert "noise_power" not in data["channel"]
    assert all("power" not in u and u["power_dbm"] == 20.0 for u in data["users"])
    assert Scenario.from_dict(data) == urban
    assert Scenario.from_dict(copy.deepcopy(data)).snr_gains.tolist() == urban.snr_gains.tolist()


def test_power_in_watts_round_trips_as_watts(urban_dict: dict) -> None:
    for user in urban_dict["users"]:
        del user["power_dbm"]
        user["power_w"] = 0.1
    scenario = Scenario.from_dict(urban_dict)
    np.testing.assert_allclose(scenario.snr_gains, 1e7, rtol=1e-12)
    data = scenario.to_dict()
    assert all(u["power_w"] == 0.1 and "power" not in u for u in data["users"])
    assert Scenario.from_dict(data) == scenario


def test_noise_density_with_bandwidth(urban_dict: dict) -> None:
    del urban_dict["channel"]["noise_dbm"]
    urban_dict["channel"]["noise_dbm_per_hz"] = -170.0  # -110 dBm over 1 MHz
    scenario = Scenario.from_dict(urban_dict)
    assert scenario.channel.noise_power == pytest.approx(1e-14, rel=1e-12)
    assert Scenario.from_dict(scenario.to_dict()) == scenario


def test_normalised_files_are_unchanged(default_scenario: Scenario, default_dict: dict) -> None:
    assert default_scenario.units == "normalised"
    assert default_scenario.channel.bandwidth_hz is None
    data = default_scenario.to_dict()
    assert "units" not in data
    assert set(data["channel"]) == {"noise_power", "path_loss_exponent"}
    assert all(set(u) == {"position", "weight", "power"} for u in data["users"])
    powers = np.array([u["power"] for u in default_dict["users"]])
    noise = default_dict.get("channel", {}).get("noise_power", 1.0)
    assert default_scenario.snr_gains.tolist() == (powers / noise).tolist()


@pytest.mark.parametrize(("edit", "field", "words"), [
    (lambda d: d["channel"].update(noise_power=1.0), "channel.noise_dbm", "two ways"),
    (lambda d: d["channel"].update(noise_dbm_per_hz=-170.0), "channel.noise_dbm_per_hz",
     "two ways"),
    (lambda d: d["users"][3].update(power=1.0), "users[3].power_dbm", "two ways"),
    (lambda d: d["users"][2].update(power_w=0.1), "users[2].power_w", "two ways"),
    (lambda d: (d["users"][5].pop("power_dbm"), d["users"][5].update(power=1.0)),
     "users[5].power", "normalised P_k"),
    (lambda d: d["users"][1].pop("power_dbm"), "users[1].power_dbm", "required"),
    (lambda d: d["channel"].pop("reference_gain_db"), "channel.reference_gain_db", "required"),
    (lambda d: d["channel"].pop("noise_dbm"), "channel.noise_dbm", "required"),
    (lambda d: d.update(units="normalised"), "units", "physical units"),
    (lambda d: d.update(units="metric"), "units", "must be one of"),
    (lambda d: d["channel"].update(bandwidth_hz=-1.0), "channel.bandwidth_hz", "> 0"),
])
def test_mixing_conventions_is_rejected(urban_dict: dict, edit, field: str, words: str) -> None:
    edit(urban_dict)
    with pytest.raises(ValidationError) as info:
        Scenario.from_dict(urban_dict)
    assert info.value.field == field, str(info.value)
    assert words in str(info.value)


def test_normalised_file_with_physical_user_is_rejected(default_dict: dict) -> None:
    data = copy.deepcopy(default_dict)
    del data["users"][0]["power"]
    data["users"][0]["power_dbm"] = 20.0
    with pytest.raises(ValidationError, match=r"channel.noise_power is the normalised .*"
                       r"\(users\[0\].power_dbm\)"):
        Scenario.from_dict(data)
    with pytest.raises(ValidationError, match=r"users\[1\].power is the normalised P_k"):
        Scenario.from_dict({**data, "channel": {}})
    data["users"] = data["users"][:1]
    del data["channel"]
    with pytest.raises(ValidationError, match=r"channel.noise_dbm .*required"):
        Scenario.from_dict(data)
    with pytest.raises(ValidationError, match="needs a channel in physical units"):
        Scenario(users=(User((0.0, 0.0), power_dbm=20.0),))


def test_density_needs_bandwidth() -> None:
    with pytest.raises(ValidationError, match="bandwidth_hz is required with noise_dbm_per_hz"):
        Channel(noise_dbm_per_hz=-170.0, reference_gain_db=-60.0)


def test_units_explicit_si_needs_physical_channel(default_dict: dict) -> None:
    data = copy.deepcopy(default_dict)
    data["units"] = "si"
    with pytest.raises(ValidationError, match=r"channel\.noise_power is the normalised"):
        Scenario.from_dict(data)


def test_labels(urban: Scenario, default_scenario: Scenario) -> None:
    assert length_label(urban) == "x [m]"
    assert length_label(default_scenario, "y") == "y / h"
    assert time_label(urban) == "t [s]"
    assert time_label(default_scenario) == "t / (h/V)"
    assert speed_label(urban) == "speed [m/s]"
    assert format_throughput(urban, 9996.724) == "9.997 Gbit"
    assert format_throughput(default_scenario, 32.0094) == "32.0094 bit/Hz"
    assert format_rate(urban, 51.7343) == "51.73 Mbit/s (51.7343 bit/s/Hz)"
    assert to_bits(default_scenario, 1.0) is None
    assert to_bits(urban, 2.0) == 2e6


def test_readable_prefixes() -> None:
    assert format_bits(0.0) == "0 bit"
    assert format_bits(999.0) == "999 bit"
    assert format_bits(1.234e7) == "12.34 Mbit"
    assert format_bits(999_999.9) == "1 Mbit"
    assert format_bits(8.97e9) == "8.97 Gbit"
    assert format_bits(-2.5e6) == "-2.5 Mbit"
    assert format_bit_rate(4.5e7) == "45 Mbit/s"
    assert format_bits(float("nan")) == "nan bit"


def test_normalise_maps_rates_and_plans(urban: Scenario) -> None:
    twin = normalise(urban)
    norm = twin.scenario
    assert norm.units == "normalised"
    assert norm.uav.altitude == 1.0 and norm.uav.max_speed == 1.0
    assert norm.horizon == pytest.approx(60.0)
    np.testing.assert_allclose(norm.snr_gains, 1e3, rtol=1e-12)
    points = np.array([[0.0, 0.0], [520.0, 540.0], [1000.0, 250.0]])
    np.testing.assert_allclose(rates(norm, points / 100.0), rates(urban, points), rtol=1e-13)
    assert twin.time_scale == pytest.approx(100.0 / 30.0)


# Every method on the urban example, and on its normalised twin: the same numbers.
URBAN_METHODS = ["straight", "flyhover", "nlp", "dp", "sca", "auto"]


@pytest.mark.slow
@pytest.mark.parametrize("method", URBAN_METHODS)
def test_urban_every_method_equals_its_normalised_twin(urban: Scenario, method: str) -> None:
    twin = normalise(urban)
    physical = solve(urban, method)
    normalised = solve(twin.scenario, method)
    assert physical.success and normalised.success, (physical.message, normalised.message)
    assert physical.scenario.units == "si"
    # The same number in both: bit/Hz of the physical problem = h/V x the normalised one.
    assert physical.throughput == pytest.approx(twin.throughput(normalised.throughput),
                                                rel=1e-9)
    assert physical.upper_bound == pytest.approx(twin.throughput(normalised.upper_bound),
                                                 rel=1e-9)
    # The normalised plan flown in metres and seconds scores the same.
    flown = make_result(urban, twin.from_normalised(normalised.trajectory), method=method,
                        status=normalised.status)
    assert flown.throughput == pytest.approx(physical.throughput, rel=1e-9)
    assert flown.feasibility.feasible
    # About 10 Gbit over the flight with 1 MHz.
    assert 8.5e9 < physical.throughput * 1e6 < 1.01e10
    assert math.isfinite(physical.gap) and physical.gap < 0.12


# --------------------------------------------------------------------------- reports in bits


def test_result_json_gains_bits_with_a_bandwidth(urban: Scenario, default_scenario) -> None:
    from uavap.io.results import result_to_dict

    result = solve(urban, "flyhover")
    data = result_to_dict(result)
    assert data["throughput_bits"] == pytest.approx(result.throughput * 1e6, rel=1e-15)
    assert data["throughput_bits"] == result.throughput_bits
    np.testing.assert_allclose(data["per_user_throughput_bits"],
                               np.asarray(result.per_user_bits) * 1e6, rtol=1e-15)
    assert data["average_rate_bit_s"] == pytest.approx(result.throughput_bits / 200.0)
    assert result.average_rate == pytest.approx(result.throughput / 200.0)
    plain = result_to_dict(solve(default_scenario, "flyhover"))
    assert not any(key.endswith("_bits") and key != "per_user_bits" for key in plain)


def test_cli_prints_units(tmp_path, capsys) -> None:
    from uavap.cli import main

    out = tmp_path / "r.json"
    assert main(["solve", str(URBAN_TOML), "--method", "flyhover", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "throughput  9.994 Gbit  (9993.73 bit/Hz x 1 MHz)\n" in text
    assert "average     49.97 Mbit/s (49.9686 bit/s/Hz)" in text
    assert "upper bound 10.02 Gbit" in text
    assert "length 1414.554 m, horizon 200 s" in text
    assert main(["check", str(out)]) == 1  # fly-hover is not Pontryagin-optimal
    text = capsys.readouterr().out
    assert "T = 200 s" in text and ") m, C* = 51.734356 bit/s/Hz" in text
    assert "(9.994 Gbit)" in text
    assert main(["optimum", str(URBAN_TOML)]) == 0
    text = capsys.readouterr().out
    assert "x*  = (520.900053, 542.785645) m" in text and "C*  = 51.73 Mbit/s" in text
    assert main(["validate", str(URBAN_TOML)]) == 0
    text = capsys.readouterr().out
    assert "horizon 200 s (shortest feasible 47.1405 s), si units, bandwidth 1 MHz" in text


def test_cli_normalised_units(capsys) -> None:
    from uavap.cli import main

    default = str(ROOT / "examples" / "scenarios" / "default.toml")
    assert main(["solve", default, "--method", "flyhover"]) == 0
    text = capsys.readouterr().out
    assert "throughput  31.748956 bit/Hz\n" in text  # as before physical units
    assert "average     1.32287 bit/s/Hz" in text
    assert " h, horizon 24 h/V" in text


def test_sweep_on_a_physical_base_exports_bits(tmp_path) -> None:
    from uavap.sweeps import SweepStore, export, parse_sweep, run_sweep, summary_records

    spec = parse_sweep({
        "name": "urban-drops", "base": str(URBAN_TOML), "methods": ["flyhover"],
        "axes": {"horizon": [100.0, 200.0],
                 # In physical units the dropped users' power is in watts.
                 "users": {"count": 3, "drops": 2, "area": [[0, 0], [1000, 1000]],
                           "power": 0.1}},
    }, source="test")
    assert all(c.scenario.units == "si" for c in spec.cases)
    np.testing.assert_allclose(spec.cases[0].scenario.snr_gains, 1e7, rtol=1e-12)
    with SweepStore(tmp_path / "s.sqlite") as store:
        run_sweep(spec, store, workers=1, progress=False)
        export(spec, store, tmp_path / "s.csv")
        records = summary_records(store, "horizon")
    import csv

    rows = list(csv.DictReader((tmp_path / "s.csv").open()))
    assert len(rows) == 4
    for row in rows:
        assert float(row["throughput_bits"]) == pytest.approx(float(row["throughput"]) * 1e6)
    assert all(r["throughput_bits"] == pytest.approx(r["throughput"] * 1e6) for r in records)


def test_html_summaries(urban: Scenario, default_scenario, monkeypatch) -> None:
    from uavap import display

    html = urban._repr_html_()
    assert "Scenario urban-1km" in html and "200 s" in html and "1 MHz" in html
    assert "-110 dBm" in html and "data:image/png;base64," in html
    result = solve(urban, "flyhover")
    html = result._repr_html_()
    assert "9.994 Gbit" in html and "Mbit/s" in html and "1414.6 m" in html
    plain = solve(default_scenario, "straight")._repr_html_()
    assert "bit/Hz" in plain and "Gbit" not in plain and " h," in plain

    def broken(*args, **kwargs):
        raise RuntimeError("no display")

    from uavap import plotting

    monkeypatch.setattr(plotting, "new_figure", broken)
    html = display.result_html(result)
    assert "no figure: RuntimeError: no display" in html and "9.994 Gbit" in html
