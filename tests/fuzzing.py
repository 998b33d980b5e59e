"""Hostile inputs for the fuzz suite (``tests/test_fuzz.py``) and ``benchmarks/fuzz.py``.

Hypothesis strategies that produce scenario files, result files and command lines a hostile
user might give: wrong types, extreme magnitudes, deep nesting, unicode, truncated and
corrupted bytes, odd paths. :func:`run_cli` runs one command line in this process and
:func:`verdict` classifies what happened: ``ok`` (exit 0 or 1 with no error), ``clear``
(exit 2 with exactly one line naming the problem), or a failure (``traceback``,
``internal`` error, ``several lines``, ``warning``, ``half-written`` files, bad exit code).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_TOML = ROOT / "examples" / "scenarios" / "default.toml"
DEFAULT_TEXT = DEFAULT_TOML.read_text()
with DEFAULT_TOML.open("rb") as _f:
    DEFAULT_DATA: dict[str, Any] = tomllib.load(_f)

# --------------------------------------------------------------------------- values

EXTREME_FLOATS = [0.0, -0.0, 1e308, -1e308, 1.7976931348623157e308, 5e-324, -5e-324,
                  1e-308, 2.2250738585072014e-308, 1e-300, 1e300, 1e100, 1e-100, 1e12,
                  -1.0, 1e-9, 1e9, 1e16 + 1, 0.1, 3.0, 24.0, 11.313708498984761,
                  math.nan, math.inf, -math.inf]
EXTREME_INTS = [0, -1, 1, 2, 2**31, 2**63, -(2**63), 10**20, 10**400, 10**5000]
STRINGS = ["", "x", "1.0", "nan", "inf", "true", "\u00e9t\u00e9", "\u202e\u0647\u0644",
           "\U0001f681", "\x00", "\ud800", "a" * 10_000, "../../etc/passwd", "{}", "[]",
           "paper", "disk:3", "optimal", "weighted_sum", "max_min"]


def _nested(depth: int, kind: str = "list") -> Any:
    value: Any = 1
    for _ in range(depth):
        value = [value] if kind == "list" else {"a": value}
    return value


json_scalars = st.one_of(
    st.sampled_from(EXTREME_FLOATS),
    st.sampled_from(EXTREME_INTS),
    st.sampled_from(STRINGS),
    st.booleans(),
    st.none(),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(),
    st.text(max_size=20),
)


@st.composite
def hostile_values(draw: Any) -> Any:
    """A value a field should not hold (or an extreme one it might)."""
    choice = draw(st.integers(0, 9))
    if choice <= 5:
        return draw(json_scalars)
    if choice == 6:
        return draw(st.lists(json_scalars, max_size=4))
    if choice == 7:
        return draw(st.dictionaries(st.text(max_size=8), json_scalars, max_size=3))
    if choice == 8:
        return _nested(draw(st.sampled_from([2, 33, 100, 3000])), draw(st.sampled_from(
            ["list", "dict"])))
    return [draw(st.sampled_from(EXTREME_FLOATS)), draw(st.sampled_from(EXTREME_FLOATS))]


# --------------------------------------------------------------------------- mutations


def _paths(data: Any, max_depth: int = 6) -> list[tuple]:
    """Paths (tuples of keys / indices) into nested dicts and lists, at most ``max_depth``."""
    out: list[tuple] = []
    stack: list[tuple[Any, tuple]] = [(data, ())]
    while stack:
        item, prefix = stack.pop()
        out.append(prefix)
        if len(prefix) >= max_depth:
            continue
        if isinstance(item, dict):
            stack.extend((value, (*prefix, key)) for key, value in item.items())
        elif isinstance(item, list):
            stack.extend((value, (*prefix, i)) for i, value in enumerate(item[:50]))
    return sorted(out, key=repr)


def _set(data: Any, path: tuple, value: Any, *, delete: bool = False) -> Any:
    if not path:
        return value
    target = data
    for key in path[:-1]:
        target = target[key]
    if delete:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return data


@st.composite
def mutated_data(draw: Any, base: dict[str, Any], max_mutations: int = 3) -> Any:
    """``base`` with a few fields replaced, deleted or added."""
    data = json.loads(json.dumps(base))
    for _ in range(draw(st.integers(1, max_mutations))):
        if _depth(data) > 8:  # a deep value went in: it stays the last mutation
            break
        paths = _paths(data)
        numbers = [p for p in paths if p and isinstance(_get(data, p), (int, float))
                   and not isinstance(_get(data, p), bool)]
        action = draw(st.sampled_from(["number", "number", "replace", "replace", "delete",
                                       "add"]))
        if action == "number" and numbers:  # a numeric field gets an extreme or odd number
            path = draw(st.sampled_from(numbers))
            data = _set(data, path, draw(st.one_of(
                st.sampled_from(EXTREME_FLOATS), st.sampled_from(EXTREME_INTS),
                st.sampled_from([10**400, -(10**400), 10**5000]),  # beyond any float
                st.sampled_from([True, "1.0", None, [1.0]]))))
            continue
        path = draw(st.sampled_from(paths))
        if action == "delete" and path:
            data = _set(data, path, None, delete=True)
        elif action == "add" and isinstance(_get(data, path), dict):
            key = draw(st.sampled_from(["colour", "horizon", "users", "extra", "\u00e9", ""]))
            _get(data, path)[key] = draw(hostile_values())
        else:
            data = _set(data, path, draw(hostile_values()))
    return data


def _depth(data: Any) -> int:
    deepest, stack = 0, [(data, 0)]
    while stack:
        item, depth = stack.pop()
        deepest = max(deepest, depth)
        if isinstance(item, dict):
            stack.extend((v, depth + 1) for v in item.values())
        elif isinstance(item, list):
            stack.extend((v, depth + 1) for v in item)
    return deepest


def _get(data: Any, path: tuple) -> Any:
    for key in path:
        data = data[key]
    return data


TOML_LITERALS = ["1e308", "-1e308", "1e400", "nan", "inf", "-inf", "0", "-0.0", "1" + "0" * 400,
                 "'text'", '"\\u00e9"', "true", "[]", "[1, 2, 3]", "[[1, 2], [3]]",
                 "{ a = 1 }", "1979-05-27T07:32:00Z", "0x7fffffffffffffff", "[" * 40 + "]" * 40,
                 "[" * 5000 + "]" * 5000, '"' + "\U0001f681" * 50 + '"', "5e-324", "1e-308"]


@st.composite
def toml_texts(draw: Any) -> str:
    """The default scenario as TOML text with values, lines or bytes changed."""
    lines = DEFAULT_TEXT.splitlines()
    for _ in range(draw(st.integers(1, 3))):
        index = draw(st.integers(0, len(lines) - 1))
        action = draw(st.sampled_from(["value", "value", "value", "delete", "duplicate",
                                       "garbage"]))
        line = lines[index]
        if action == "value" and "=" in line:
            key = line.split("=", 1)[0]
            lines[index] = f"{key}= {draw(st.sampled_from(TOML_LITERALS))}"
        elif action == "delete":
            del lines[index]
        elif action == "duplicate":
            lines.insert(index, line)
        else:
            lines.insert(index, draw(st.text(max_size=30)))
        if not lines:
            lines = [""]
    return "\n".join(lines) + "\n"


@st.composite
def corrupted_bytes(draw: Any, text: str) -> bytes:
    """``text`` truncated, with bytes flipped, or with garbage inserted."""
    raw = text.encode("utf-8", "surrogatepass")
    action = draw(st.sampled_from(["truncate", "flip", "insert", "bom", "latin1"]))
    if action == "truncate":
        return raw[: draw(st.integers(0, max(0, len(raw) - 1)))]
    if action == "flip" and raw:
        at = draw(st.integers(0, len(raw) - 1))
        return raw[:at] + bytes([raw[at] ^ draw(st.integers(1, 255))]) + raw[at + 1:]
    if action == "insert":
        at = draw(st.integers(0, len(raw)))
        return raw[:at] + draw(st.binary(min_size=1, max_size=64)) + raw[at:]
    if action == "bom":
        return b"\xef\xbb\xbf" + raw
    return text.encode("latin-1", "replace")


def dumps_json(data: Any) -> str:
    """JSON text, NaN and Infinity included (Python's json reads them)."""
    try:
        return json.dumps(data, allow_nan=True)
    except (ValueError, RecursionError):
        return json.dumps({"unserialisable": True})


@st.composite
def scenario_files(draw: Any) -> tuple[str, bytes]:
    """``(suffix, content)`` of a hostile scenario file."""
    kind = draw(st.sampled_from(["json", "json", "toml", "toml", "bytes-json", "bytes-toml"]))
    if kind == "json":
        return ".json", dumps_json(draw(mutated_data(DEFAULT_DATA))).encode(
            "utf-8", "surrogatepass")
    if kind == "toml":
        return ".toml", draw(toml_texts()).encode("utf-8", "surrogatepass")
    if kind == "bytes-json":
        return ".json", draw(corrupted_bytes(json.dumps(DEFAULT_DATA)))
    return ".toml", draw(corrupted_bytes(DEFAULT_TEXT))


@st.composite
def result_files(draw: Any, result: dict[str, Any]) -> bytes:
    """A hostile result file made from the valid result JSON ``result``."""
    if draw(st.integers(0, 4)) == 0:
        return draw(corrupted_bytes(json.dumps(result)))
    return dumps_json(draw(mutated_data(result))).encode("utf-8", "surrogatepass")


# --------------------------------------------------------------------------- command lines

ARG_VALUES = ["nan", "inf", "-inf", "-1", "0", "1e308", "1e-308", "1e-3", "abc", "", "1" * 400,
              "1000000000", "2", "12", "24", "0.2", "disk:3", "disk:1e308", "disk:nan",
              "disk:0.5", "disk:", "paper", "straight", "flyhover", "\u00e9"]


@st.composite
def cli_arguments(draw: Any, scenario: str, result: str, folder: str, *,
                  fast: bool = True) -> list[str]:
    """A command line with hostile flag values (``fast``: no long solves)."""
    command = draw(st.sampled_from(["solve", "solve", "solve", "validate", "optimum", "check",
                                    "plot", "animate", "nonsense"]))
    argv = [command]
    paths = [scenario, result, folder, f"{folder}/missing.toml", f"{folder}/x.xyz",
             f"{folder}/file.txt/r.json", f"{folder}", "", "-", f"{folder}/out.json"]
    if command in ("solve", "validate", "optimum"):
        argv.append(draw(st.sampled_from([scenario] * 4 + paths)))
    elif command in ("check", "plot", "animate"):
        argv.append(draw(st.sampled_from([result] * 4 + paths)))
    flags = {
        "solve": ["--method", "--horizon", "--intervals", "--init", "--grid-step", "--stencil",
                  "--out", "--plot", "--json", "--objective"],
        "check": ["--json"], "optimum": ["--json"], "validate": [],
        "plot": ["--kind", "--out"], "animate": ["--out", "--frames", "--fps", "--dpi"],
        "nonsense": ["--x"],
    }[command]
    for flag in draw(st.lists(st.sampled_from(flags), max_size=4, unique=True)) if flags else []:
        argv.append(flag)
        if flag == "--json":
            continue
        if flag == "--method":
            methods = ["straight", "flyhover", "dp", "nlp", "nope"]
            if not fast:
                methods += ["auto", "sca"]
            argv.append(draw(st.sampled_from(methods)))
        elif flag in ("--out", "--plot", "--init"):
            argv.append(draw(st.sampled_from([*paths, f"{folder}/r.json", f"{folder}/f.png",
                                              f"{folder}/m.gif", "straight", "flyhover"])))
        elif flag == "--kind":
            argv.append(draw(st.sampled_from(["trajectory", "speed", "rates", "x"])))
        elif flag == "--objective":
            argv.append(draw(st.sampled_from(["max_min", "weighted_sum", "x"])))
        else:
            argv.append(draw(st.sampled_from(ARG_VALUES)))
    if command == "solve" and "--method" not in argv:
        argv += ["--method", draw(st.sampled_from(["straight", "flyhover"]))]
    if fast and command == "solve":
        method = argv[argv.index("--method") + 1]
        # Keep the examples short: coarse lattices and few intervals (hostile values stay).
        if method == "dp" and "--grid-step" not in argv:
            argv += ["--grid-step", "0.5"]
        if method == "nlp" and "--intervals" not in argv:
            argv += ["--intervals", "30"]
        if method == "nlp" and argv[argv.index("--intervals") + 1] not in (
                "-1", "0", "1e308", "abc", "", "2", "12", "24", "1000000000", "nan"):
            argv[argv.index("--intervals") + 1] = "30"
    if command == "animate" and "--frames" not in argv:
        argv += ["--frames", "3", "--dpi", "20"]
    return argv


# --------------------------------------------------------------------------- running


@dataclass
class Outcome:
    """What one command line did."""

    argv: list[str]
    code: int
    out: str
    err: str
    leftovers: list[str]


def run_cli(argv: list[str], folder: Path) -> Outcome:
    """Run ``uavap argv`` in this process, capturing stdout and stderr."""
    from uavap.cli import main

    out, err = io.StringIO(), io.StringIO()
    # In the folder: relative paths of the command line ("-", "straight") land there.
    with contextlib.chdir(folder), contextlib.redirect_stdout(out), \
            contextlib.redirect_stderr(err):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("always")
            with warnings.catch_warnings(record=True) as caught:
                code = main(argv)
            for w in caught:
                err.write(f"{w.category.__name__}: {w.message}\n")
    leftovers = sorted(p.name for p in folder.rglob("*") if ".uavap-tmp" in p.name)
    return Outcome(argv, code, out.getvalue(), err.getvalue(), leftovers)


_ONE_LINE = re.compile(r"^uavap( [\w-]+)?: (error: .+|interrupted)$")


def verdict(outcome: Outcome) -> str:
    """``ok``, ``clear`` or the kind of failure (see the module docstring)."""
    err = outcome.err
    if "Traceback" in err:
        return "traceback"
    if "internal error" in err:
        return "internal"
    if "Warning" in err:
        return "warning"
    if outcome.leftovers:
        return "half-written"
    if outcome.code == 2:
        lines = [line for line in err.splitlines() if line.strip()]
        usage = any(line.startswith("usage:") for line in lines)
        if usage:  # argparse: its usage text, then one error line
            return "clear" if _ONE_LINE.match(lines[-1]) else "lines"
        if len(lines) == 1 and _ONE_LINE.match(lines[0]):
            return "clear"
        return "lines"
    if outcome.code in (0, 1):
        return "ok"
    return f"exit {outcome.code}"


# --------------------------------------------------------------------------- valid extremes


@st.composite
def extreme_scenarios(draw: Any) -> dict[str, Any]:
    """Scenarios at the edges of the scale limits (most valid): any unit of length, far
    from the origin, tiny or huge gains and weights, steep path loss, T = T_min."""
    unit = 10.0 ** draw(st.integers(-6, 6))
    offset = draw(st.sampled_from([0.0, 1e3, -1e6, 1e9, 9e9])) * unit
    k = draw(st.integers(1, 12))
    coordinate = st.floats(-40.0, 40.0, allow_nan=False)
    users = [[offset + unit * draw(coordinate), offset + unit * draw(coordinate)]
             for _ in range(k)]
    start = [offset + unit * draw(coordinate), offset + unit * draw(coordinate)]
    end = draw(st.one_of(st.just(start), st.just([offset + unit * draw(coordinate),
                                                  offset + unit * draw(coordinate)])))
    speed = 10.0 ** draw(st.integers(-6, 6))
    distance = math.dist(start, end)
    slack = draw(st.sampled_from([1.0, 1.0 + 1e-12, 1.5, 3.0, 50.0]))
    horizon = (slack * distance / speed if distance > 0
               else unit / speed * draw(st.sampled_from([1e-3, 1.0, 100.0])))
    alpha = draw(st.sampled_from([2.0, 2.5, 4.0, 6.0, 12.0]))
    noise = 10.0 ** draw(st.integers(-90, 90))
    snr = 10.0 ** draw(st.integers(-12, 12))  # peak SNR at the altitude
    power = min(max(snr * noise * unit**alpha, 1e-100), 1e100)
    weights = [draw(st.sampled_from([0.0, 1e-300, 1e-50, 1.0, 1e50, 1e100])) for _ in users]
    if not any(weights):
        weights[0] = 1.0
    return {"horizon": horizon,
            "uav": {"start": start, "end": end, "altitude": unit, "max_speed": speed},
            "channel": {"noise_power": noise, "path_loss_exponent": alpha},
            "users": [{"position": p, "weight": w, "power": power}
                      for p, w in zip(users, weights, strict=True)]}


def extreme_commands(data: dict[str, Any], *, fast: bool = True) -> list[list[str]]:
    """Solve (each method, modest sizes) and check a scenario at the scale limits."""
    reach = data["uav"]["max_speed"] * data["horizon"]
    grid = f"{max(reach / 30, data['uav']['altitude'] / 10):.17g}"
    solves = [["--method", "straight"], ["--method", "flyhover"],
              ["--method", "nlp", "--intervals", "30"], ["--method", "dp", "--grid-step", grid]]
    if not fast:
        solves += [["--method", "sca", "--intervals", "30"],
                   ["--method", "auto", "--intervals", "40"],
                   ["--method", "flyhover", "--intervals", "7"]]
    out = []
    for options in solves:
        out.append(["solve", "{dir}/extreme.json", *options, "--out", "{dir}/r.json"])
        out.append(["check", "{dir}/r.json"])
    return out


# --------------------------------------------------------------------------- sweep files

SWEEP_DATA: dict[str, Any] = {
    "name": "fuzz",
    "base": {k: v for k, v in DEFAULT_DATA.items() if k != "name"},
    "methods": ["straight", "flyhover"],
    "axes": {"horizon": [14.0, 24.0], "max_speed": [1.0],
             "users": {"count": [3], "drops": 2, "area": [[0, 0], [8, 8]], "seed": 1}},
    "options": {"flyhover": {"n_intervals": 20}},
    "run": {"continuation": True, "chain_length": 0, "batch_seconds": 1.0},
}


@st.composite
def sweep_files(draw: Any) -> bytes:
    """A hostile sweep file (JSON) made from a small valid one."""
    if draw(st.integers(0, 5)) == 0:
        return draw(corrupted_bytes(json.dumps(SWEEP_DATA)))
    return dumps_json(draw(mutated_data(SWEEP_DATA))).encode("utf-8", "surrogatepass")


QUICK_SWEEP = f"""
base = "{DEFAULT_TOML.as_posix()}"
methods = ["straight", "flyhover"]
[axes]
horizon = [14.0, 24.0]
users = {{ count = [3], drops = 2, area = [[0, 0], [8, 8]], seed = 7 }}
"""


@st.composite
def corrupted_store(draw: Any, store: bytes) -> bytes:
    """A sweep store's bytes with a stretch overwritten, bytes flipped, or cut short."""
    data = bytearray(store)
    action = draw(st.sampled_from(["flip", "flip", "stretch", "truncate", "zero-page"]))
    if action == "truncate":
        return bytes(data[: draw(st.integers(0, len(data) - 1))])
    if action == "stretch":
        at = draw(st.integers(0, len(data) - 1))
        size = draw(st.sampled_from([1, 32, 512, 4096, 8192]))
        data[at:at + size] = draw(st.binary(min_size=size, max_size=size))
        return bytes(data[: len(store)])
    if action == "zero-page":
        page = draw(st.integers(0, max(0, len(data) // 4096 - 1)))
        data[page * 4096:(page + 1) * 4096] = bytes(4096)
        return bytes(data)
    for _ in range(draw(st.integers(1, 32))):
        at = draw(st.integers(0, len(data) - 1))
        data[at] ^= draw(st.integers(1, 255))
    return bytes(data)
