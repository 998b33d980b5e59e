"""Issue 20: sizes with limits, memory guarded before it is spent, scale checked at validation.

Every method that allocates in proportion to a user's choice is run at a size that would
need far more memory than any machine has; the refusal must come quickly (well under a
second) and with little memory used. Measured in a fresh process (tracemalloc peak and the
time of each refusal), so nothing else in the test session distorts the numbers.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from uavap import solve
from uavap.errors import ValidationError
from uavap.io import default_scenario
from uavap.model import limits
from uavap.model.scenario import Scenario, User

ROOT = Path(__file__).resolve().parents[1]

REFUSALS = r'''
import json, sys, time, tracemalloc
import numpy as np
from dataclasses import replace
from uavap import solve
from uavap.errors import UavapError
from uavap.io import default_scenario
from uavap.model.scenario import User
from uavap.model.trajectory import Trajectory
from uavap.model.evaluation import throughput
from uavap.analysis.bounds import upper_bound
from uavap.sweeps import parse_sweep

sc = default_scenario()
rng = np.random.default_rng(0)
many = replace(sc, users=tuple(User(tuple(p)) for p in rng.random((1000, 2)) * 8))
zigzag = Trajectory(np.linspace(0, 24, 200_001),
                    np.tile([[0.0, 0.0], [9e9, 9e9]], (100_001, 1))[:200_001])
base = sc.to_dict()
cases = {
    "dp grid_step 1e-3": lambda: solve(sc, "dp", {"grid_step": 1e-3}),
    "dp grid_step 1e-4 disk": lambda: solve(sc, "dp", {"grid_step": 1e-4, "stencil": "disk:5"}),
    "nlp 10**7 intervals": lambda: solve(sc, "nlp", {"n_intervals": 10**7}),
    "nlp 10**6 intervals, 1000 users": lambda: solve(many, "nlp", {"n_intervals": 10**6}),
    "auto 10**6 intervals": lambda: solve(many, "auto", {"n_intervals": 10**6}),
    "auto n_random 10**6": lambda: solve(sc, "auto", {"n_random": 10**6}),
    "straight 10**9 intervals": lambda: solve(sc, "straight", {"n_intervals": 10**9}),
    "evaluating a plan of length 4e15": lambda: throughput(sc, zigzag),
    "bound 10**9 intervals": lambda: upper_bound(sc, n_intervals=10**9),
    "sweep 1e8 users": lambda: parse_sweep({"base": base, "axes": {"users": {"count": 10**8}}}),
    "sweep 1e8 drops": lambda: parse_sweep(
        {"base": base, "axes": {"users": {"count": 5, "drops": 10**8}}}),
    "sweep 1e5 cases of 1e5 users": lambda: parse_sweep(
        {"base": base, "axes": {"users": {"count": 100_000, "drops": 100_000}}}),
}
out = {}
for name, call in cases.items():
    tracemalloc.start()
    started = time.perf_counter()
    try:
        call()
        outcome = "ran"
    except UavapError as err:
        outcome = str(err)
    elapsed = time.perf_counter() - started
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    out[name] = {"outcome": outcome, "seconds": elapsed, "peak_bytes": peak}
print(json.dumps(out))
'''


@pytest.fixture(scope="module")
def refusals():
    done = subprocess.run([sys.executable, "-c", REFUSALS], capture_output=True, text=True,
                          timeout=300, cwd=ROOT, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize(
    ("case", "expected"),
    [
        ("dp grid_step 1e-3", "estimated peak memory of the DP"),
        ("dp grid_step 1e-4 disk", "estimated peak memory of the DP"),
        ("nlp 10**7 intervals", "n_intervals must be <= 1,000,000"),
        ("nlp 10**6 intervals, 1000 users", "needs an estimated"),
        ("auto 10**6 intervals", "n_intervals needs an estimated"),
        ("auto n_random 10**6", "n_random must be <= 2000"),
        ("straight 10**9 intervals", "n_intervals must be <= 1,000,000"),
        ("evaluating a plan of length 4e15", "trajectory needs an estimated"),
        ("bound 10**9 intervals", "n_intervals needs an estimated"),
        ("sweep 1e8 users", "axes.users.count must be <= 100,000"),
        ("sweep 1e8 drops", "axes.users.drops must be <= 100,000"),
        ("sweep 1e5 cases of 1e5 users", "needs an estimated"),
    ],
)
def test_refused_quickly_with_little_memory(refusals, case, expected):
    got = refusals[case]
    assert expected in got["outcome"], got["outcome"]
    assert got["seconds"] < 1.0, got
    assert got["peak_bytes"] < 64 * 2**20, got


def test_refusals_state_the_estimate_and_how_to_reduce_it(refusals):
    text = refusals["nlp 10**6 intervals, 1000 users"]["outcome"]
    assert "GiB" in text or "TiB" in text
    assert "more than this machine has available" in text and "use fewer intervals" in text
    text = refusals["dp grid_step 1e-3"]["outcome"]
    assert "use a larger grid_step or a smaller stencil" in text


def test_cli_refuses_a_billion_intervals_at_once(capsys):
    from uavap.cli import main

    for method in ("flyhover", "straight", "nlp", "auto"):
        code = main(["solve", str(ROOT / "examples" / "scenarios" / "default.toml"),
                     "--method", method, "--intervals", "1000000000"])
        assert code == 2
        err = capsys.readouterr().err
        assert "n_intervals must be <= 1,000,000" in err and "Traceback" not in err


def test_memory_budget_is_positive_and_can_be_set(monkeypatch):
    assert limits.memory_budget() > 2**20
    monkeypatch.setenv("UAVAP_MEMORY_LIMIT", str(2**30))
    assert limits.memory_budget() == 2**30
    with pytest.raises(ValidationError, match="more than this machine has available"):
        limits.check_memory(2**31, "n", 1, "a test", "use less")
    limits.check_memory(2**29, "n", 1, "a test", "use less")


def test_dp_below_the_limit_still_runs(monkeypatch):
    # The pre-check is an estimate from samples; it must not refuse what fits.
    result = solve(default_scenario(), "dp", {"grid_step": 0.2, "memory_limit_bytes": 2**26})
    assert result.success


@pytest.mark.parametrize(
    ("options", "field"),
    [({"seed": -1}, "seed must be an integer >= 0"),
     ({"seed": True}, "seed must be an integer >= 0"),
     ({"tour_candidates": 40, "max_tour_stops": 6}, "max_tour_stops"),
     ({"max_tour_stops": 10**9}, "max_tour_stops must be <= 8"),
     ({"nlp_options": {"max_itr": 3}}, "nlp_options.max_itr is not an option"),
     ({"nlp_options": {"ipopt_options": {"mu_stratgy": "adaptive"}}},
      "nlp_options.ipopt_options.mu_stratgy is not an IPOPT option")],
)
def test_auto_options_are_checked_before_any_work(options, field):
    with pytest.raises(ValidationError, match=field.replace("(", r"\(")):
        solve(default_scenario(), "auto", options)


@pytest.mark.parametrize(
    ("ipopt", "field"),
    [({"mu_stratgy": "adaptive"}, "ipopt_options.mu_stratgy is not an IPOPT option"),
     ({"mu_strategy": 3}, "ipopt_options.mu_strategy has the wrong type"),
     ({"mu_strategy": "bogus"}, 'Setting: "bogus" is not a valid setting'),
     ({"acceptable_tol": -1.0}, "ipopt_options.acceptable_tol is not a valid setting")],
)
def test_ipopt_options_are_checked_when_the_options_are_made(ipopt, field, capfd):
    with pytest.raises(ValidationError, match=field):
        solve(default_scenario(), "nlp", {"n_intervals": 40, "ipopt_options": ipopt})
    assert capfd.readouterr().out == ""  # IPOPT's complaint is in the error, not on stdout


def test_good_ipopt_options_still_work():
    result = solve(default_scenario(), "nlp",
                   {"n_intervals": 40, "ipopt_options": {"mu_strategy": "adaptive"}})
    assert result.success


def test_ipopt_option_errors_in_a_sweep_file_name_the_field(tmp_path):
    from uavap.sweeps import parse_sweep

    data = {"base": default_scenario().to_dict(), "methods": ["nlp"],
            "options": {"nlp": {"ipopt_options": {"mu_stratgy": 1}}}}
    with pytest.raises(ValidationError, match=r"options\.nlp\.ipopt_options\.mu_stratgy"):
        parse_sweep(data, "s.toml")


# --------------------------------------------------------------------------- scale


def _with(scenario: Scenario, **changes) -> Scenario:
    data = json.loads(json.dumps(scenario.to_dict()))
    for path, value in changes.items():
        target = data
        keys = path.split("__")
        for key in keys[:-1]:
            target = target[int(key)] if key.isdigit() else target[key]
        target[keys[-1]] = value
    return Scenario.from_dict(data)


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"horizon": 1e101}, "horizon must be between"),
        ({"uav__altitude": 1e-101}, "uav.altitude must be between"),
        ({"channel__noise_power": 1e-200}, "channel.noise_power must be between"),
        ({"users__0__weight": 1e308}, "users[0].weight must be at most"),
        ({"users__0__power": 1e99, "channel__noise_power": 1e-99, "uav__altitude": 0.01,
          "channel__path_loss_exponent": 60.0}, "peak SNR"),
        ({"users__0__power": 1e-99, "channel__noise_power": 1e99}, "is too small"),
        ({"channel__path_loss_exponent": 500.0}, "channel.path_loss_exponent must be <="),
        ({"uav__start": [2e10, 0.0], "uav__end": [2e10, 0.0]}, "uav.start must be within"),
        ({"users__2__position": [0.0, -2e10]}, "users[2].position must be within"),
        ({"uav__altitude": 1e-9}, "more than 10000 altitudes"),
    ],
)
def test_scale_limits(changes, field):
    with pytest.raises(ValidationError, match=field.replace("[", r"\[").replace("]", r"\]")):
        _with(default_scenario(), **changes)


def test_scale_limits_are_scale_free():
    # The same scenario in other units (x 1e6, x 1e-6) is accepted and gives the same bits.
    base = default_scenario()
    value = solve(base, "flyhover").throughput
    for factor in (1e-6, 1e6):
        data = base.to_dict()
        data["uav"] = {**data["uav"], "start": [0.0, 0.0], "end": [8 * factor, 8 * factor],
                       "altitude": factor}
        data["users"] = [{**u, "position": [p * factor for p in u["position"]]}
                         for u in data["users"]]
        # Same rates: powers scale with distance^alpha (alpha = 2), time unchanged.
        data["users"] = [{**u, "power": factor**2} for u in data["users"]]
        data["uav"]["max_speed"] = factor
        scaled = Scenario.from_dict(data)
        assert solve(scaled, "flyhover").throughput == pytest.approx(value, rel=1e-9)


def test_many_users_limit():
    users = tuple(User((float(i % 300), float(i // 300))) for i in range(limits.MAX_USERS + 1))
    base = default_scenario()
    with pytest.raises(ValidationError, match="users must hold at most 100,000 users"):
        Scenario(users, base.channel, base.uav, base.horizon)


def test_user_scale_numbers_in_arrays():
    rng = np.random.default_rng(3)
    positions = rng.random((50, 2)) * 8
    base = default_scenario()
    users = tuple(User(tuple(p)) for p in positions)
    assert Scenario(users, base.channel, base.uav, base.horizon).n_users == 50


# --------------------------------------------------------------------------- Ctrl-C


def _interrupt_after(argv: list[str], delay: float, env: dict | None = None,
                     ready: str | None = None) -> tuple[int, str, float]:
    """Start ``argv``, send SIGINT after ``delay`` s; (exit code, stderr, seconds to exit).

    ``ready``: a line the program writes to stderr first; the delay counts from it.
    """
    import os
    import signal
    import time

    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, cwd=ROOT, env={**os.environ, **(env or {})})
    if ready is not None:
        line = proc.stderr.readline()
        assert line.strip() == ready, line + proc.stderr.read()
    time.sleep(delay)
    assert proc.poll() is None, proc.stderr.read()
    proc.send_signal(signal.SIGINT)
    sent = time.monotonic()
    try:
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, err, time.monotonic() - sent


def test_ctrl_c_stops_auto_with_many_seeds_at_once():
    # Inside IPOPT, CasADi turns Ctrl-C into a failed solve; auto used to go on seeding.
    code = ("from uavap.io import default_scenario\nfrom uavap import solve\n"
            "solve(default_scenario(), 'auto', {'n_random': 1900})\n")
    returncode, err, seconds = _interrupt_after([sys.executable, "-c", code], 3.0)
    assert returncode == -2 and "KeyboardInterrupt" in err  # Python's exit on Ctrl-C
    assert seconds < 2.0, seconds


def test_ctrl_c_stops_the_bound_of_many_users(tmp_path):
    rng = np.random.default_rng(1)
    users = [{"position": [float(x), float(y)]} for x, y in rng.random((20_000, 2)) * 8]
    path = tmp_path / "many.json"
    path.write_text(json.dumps({"horizon": 24.0, "uav": {"start": [0, 0], "end": [8, 8]},
                                "users": users}))
    # The delay counts from when the library is loaded: on a loaded machine it could still
    # be loading after a fixed 4.5 s, and the Ctrl-C then missed the bound it is meant for.
    program = ("import sys, uavap.cli; print('ready', file=sys.stderr, flush=True); "
               "from uavap._launch import run; sys.argv[0] = 'uavap'; run()")
    returncode, err, seconds = _interrupt_after(
        [sys.executable, "-c", program, "solve", str(path), "--method", "straight"], 3.0,
        {"PYTHONPATH": str(ROOT / "src")}, ready="ready")
    assert returncode == 1 and err.strip() == "uavap solve: interrupted", err
    assert seconds < 1.0, seconds


def test_long_bounds_show_progress(monkeypatch):
    import uavap.analysis.lens as bounds  # the lens bound and its bar

    seen = []

    class Bar:
        def __init__(self, total, desc, **kwargs):
            seen.append((total, desc))

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def update(self, n):
            seen.append(n)

    monkeypatch.setattr(bounds, "progress_bar", Bar)
    bounds.upper_bound(default_scenario())
    assert seen[0] == (2 * bounds.DEFAULT_INTERVALS, "upper bound")
    assert sum(n for n in seen[1:]) == 2 * bounds.DEFAULT_INTERVALS
