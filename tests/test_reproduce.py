"""``uavap reproduce --quick`` end to end, plus ``uavap plot`` and ``uavap animate``."""

from __future__ import annotations

import contextlib
import io
import json
import struct

import pytest
from PIL import Image

from uavap.cli import main
from uavap.io import load_result
from uavap.reproduce import DP_HORIZONS, EXTRA_HORIZON, HORIZONS
from uavap.solvers import methods

FIGURES = ("fig3_trajectories.png", "fig4_speed.png", "fig5_stencil.png", "fig6_dp.png",
           "large_T.png", "rates_T24.png")
LONG = (24.0, 40.0)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        code = main(["reproduce", "--out", str(out), "--quick"])
    summary = json.loads((out / "summary.json").read_text())
    return {"out": out, "code": code, "log": stdout.getvalue(), "summary": summary}


def _row(summary, horizon):
    return next(r for r in summary["horizons"] if r["horizon"] == horizon)


def test_exit_code_and_one_progress_line_per_stage(run):
    assert run["code"] == 0
    stages = [line for line in run["log"].splitlines() if line.startswith("[")]
    assert len(stages) == len(run["summary"]["stages"]) == 10
    assert all(line.rstrip().endswith(" s") for line in stages)
    assert "done in" in run["log"]


def test_every_file_is_written(run):
    out = run["out"]
    expected = [*FIGURES, "flight.gif", "summary.md", "summary.json"]
    compare = run["summary"]["methods"]
    expected += [f"results/{m}-T{t:g}.json" for m in compare for t in HORIZONS]
    expected += [f"results/dp_nlp-T{t:g}.json" for t in DP_HORIZONS]
    for name in expected:
        assert (out / name).is_file(), name
    assert sorted(run["summary"]["files"]) == sorted(expected)
    assert not list(out.rglob("*.tmp*")), "temporary files left behind"


@pytest.mark.parametrize("name", FIGURES)
def test_png_is_a_valid_nontrivial_image(run, name):
    path = run["out"] / name
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", data[16:24])  # IHDR
    with Image.open(path) as image:
        image.verify()
    with Image.open(path) as image:
        assert image.size == (width, height)
        assert width >= 250 and height >= 250
        colours = image.convert("RGB").getcolors(maxcolors=1_000_000)
        assert colours is None or len(colours) > 50  # not blank
    assert len(data) > 8_000


def test_animation_is_a_gif_with_every_frame(run):
    with Image.open(run["out"] / "flight.gif") as gif:
        assert gif.format == "GIF"
        assert gif.n_frames == run["summary"]["settings"]["frames"]
        assert min(gif.size) >= 200


def test_summary_compares_every_method(run):
    summary = run["summary"]
    expected = ["straight", "flyhover", "nlp", "dp", "auto"]
    if "sca" in methods():
        expected.append("sca")
    assert summary["methods"] == expected
    md = (run["out"] / "summary.md").read_text()
    assert "| T | " + " | ".join(expected) + " | upper bound | gap (auto) |" in md
    for row in summary["horizons"]:
        j = {m: e["throughput"] for m, e in row["methods"].items()}
        assert j["straight"] <= j["flyhover"] + 1e-9 <= j["auto"] + 2e-9
        assert j["nlp"] <= j["auto"] + 1e-6
        assert all(value <= row["upper_bound"] for value in j.values())
        assert 0 <= row["gap"] < 0.05


@pytest.mark.parametrize("horizon", LONG)
def test_long_horizons_satisfy_the_propositions(run, horizon):
    summary = run["summary"]
    altitude = summary["scenario"]["uav"]["altitude"]
    auto = _row(summary, horizon)["auto"]
    assert auto["asymptotic"]
    assert auto["distance_to_xstar"] < 1e-6 * altitude  # Prop. 1: through x*
    assert auto["hover_distance_to_xstar"] < 1e-3 * altitude  # ... and hovers there
    # Prop. 2 (the check allows one partial grid step at each end of the hover arc)
    assert auto["fraction_away_at_max_speed"] > 0.95
    assert auto["loss"] <= auto["flyhover_loss"]  # Prop. 3 for one T
    # the time away is the travel time via x* (give or take the curved path)
    assert auto["time_away"] == pytest.approx(auto["travel_time"], rel=0.02)
    assert auto["passed"] and set(auto["checks"].values()) == {"PASS"}
    assert _row(summary, horizon)["methods"]["auto"]["checks_passed"]


def test_time_away_is_bounded_for_auto_not_for_straight(run):
    prop3 = run["summary"]["prop3"]
    assert prop3["horizons"][-1] == EXTRA_HORIZON
    assert prop3["auto"]["bounded"] and prop3["auto"]["spans_doubling"]
    assert prop3["flyhover"]["bounded"]
    assert not prop3["straight"]["bounded"]
    away = prop3["auto"]["time_away"]
    assert max(away) - min(away) < 0.1


def test_fig6_polish_recovers_the_continuous_optimum(run):
    for item in run["summary"]["fig6"]:
        assert item["dp"]["throughput"] < item["dp_nlp"]["throughput"]
        assert item["dp_nlp"]["throughput"] == pytest.approx(item["auto_throughput"], rel=1e-6)
        assert item["dp_nlp"]["checks_passed"]


def test_result_files_load_and_check(run, capsys):
    path = run["out"] / "results" / "auto-T40.json"
    result = load_result(path)
    assert result.throughput == pytest.approx(_row(run["summary"], 40.0)["methods"]["auto"][
        "throughput"], rel=1e-12)
    assert main(["check", str(path)]) == 0
    assert "overall: PASS" in capsys.readouterr().out


@pytest.mark.parametrize("kind", ["trajectory", "speed", "rates"])
def test_plot_command(run, tmp_path, kind, capsys):
    out = tmp_path / f"{kind}.png"
    assert main(["plot", str(run["out"] / "results" / "auto-T24.json"), "--kind", kind,
                 "--out", str(out)]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG" and str(out) in capsys.readouterr().out


def test_plot_command_default_output_next_to_the_result(run, tmp_path):
    source = tmp_path / "r.json"
    source.write_bytes((run["out"] / "results" / "flyhover-T20.json").read_bytes())
    assert main(["plot", str(source)]) == 0
    assert (tmp_path / "r-trajectory.png").is_file()


def test_animate_command(run, tmp_path, capsys):
    out = tmp_path / "f.gif"
    assert main(["animate", str(run["out"] / "results" / "auto-T24.json"), "--out", str(out),
                 "--frames", "4"]) == 0
    with Image.open(out) as gif:
        assert gif.n_frames == 4
    assert "4 frames" in capsys.readouterr().out


def test_bad_input_exits_2(tmp_path, capsys):
    assert main(["plot", str(tmp_path / "missing.json")]) == 2
    assert main(["plot", str(tmp_path / "x.json"), "--kind", "nope"]) == 2
    assert main(["animate", str(tmp_path / "missing.json"), "--out", str(tmp_path / "a.gif")]) == 2
    assert main(["animate", str(tmp_path / "m.json"), "--out", "a.gif", "--frames", "1"]) == 2
    assert not (tmp_path / "a.gif").exists()
    capsys.readouterr()
