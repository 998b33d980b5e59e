"""The architecture, enforced: imports point one way, heavy libraries load when used.

The allowed direction is written once, here (and in the README's layout section): a module
may import modules of its own layer or of a layer below it, never above.
"""

from __future__ import annotations

import ast
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

from uavap.solvers import get_method, methods

SRC = Path(__file__).resolve().parents[1] / "src"

#: Bottom to top. A module belongs to the first layer whose prefix it starts with.
LAYERS: list[tuple[str, ...]] = [
    ("uavap.errors", "uavap.util", "uavap._version"),
    ("uavap.model",),
    ("uavap.analysis",),  # functions of a scenario alone: static optimum, bounds
    ("uavap.result",),
    ("uavap.solvers",),
    ("uavap.checks",),  # checks of an answer
    ("uavap.io", "uavap.plotting", "uavap.display"),
    ("uavap.reproduce", "uavap.sweeps"),
    ("uavap.commands",),  # one module per group of subcommands; never imports the CLI
    ("uavap.cli", "uavap._launch"),  # the parser, dispatch and error policy
]

#: Libraries that may be imported inside a function (so that they load only when used),
#: and the packages only one CLI command needs (``uavap solve`` starts without them).
HEAVY = ("matplotlib", "cvxpy", "numba", "dask", "distributed", "scipy", "highspy", "pyarrow",
         "PIL", "pymap3d", "shapely", "tqdm", "uavap.plotting", "uavap.display", "uavap.sweeps",
         "uavap.reproduce", "uavap.checks")

#: The upward imports, inside functions: ``Result.plot`` draws with uavap.plotting, and the
#: Jupyter summaries (``Result._repr_html_``, ``Scenario._repr_html_``) with uavap.display.
UPWARD_EXCEPTIONS = {("uavap.result", "uavap.plotting"), ("uavap.result", "uavap.display"),
                     ("uavap.model.scenario", "uavap.display")}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__" and len(parts) > 1:
        parts = parts[:-1]
    return ".".join(parts)


def _layer(module: str) -> int:
    if module == "uavap":
        return 0
    for index, prefixes in enumerate(LAYERS):
        if any(module == p or module.startswith(p + ".") for p in prefixes):
            return index
    raise AssertionError(f"module {module} is in no layer: add it to LAYERS")


def _imports(path: Path) -> list[tuple[str, int, bool]]:
    """(imported module, line, inside a function) for every import of ``path``."""
    tree = ast.parse(path.read_text(), str(path))
    module = _module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out: list[tuple[str, int, bool]] = []

    def visit(node: ast.AST, nested: bool) -> None:
        for child in ast.iter_child_nodes(node):
            inner = nested or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef))
            if isinstance(child, ast.Import):
                out.extend((alias.name, child.lineno, nested) for alias in child.names)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")[: len(package.split(".")) - child.level + 1]
                    name = ".".join([*base, child.module] if child.module else base)
                else:
                    name = child.module or ""
                # ``from uavap import plotting`` imports the submodule uavap.plotting.
                submodules = [f"{name}.{a.name}" for a in child.names
                              if (SRC / Path(*name.split(".")) / a.name).is_dir()
                              or (SRC / Path(*name.split(".")) / f"{a.name}.py").exists()]
                out.extend((m, child.lineno, nested) for m in submodules or [name])
            visit(child, inner)

    visit(tree, False)
    return out


MODULES = sorted((SRC / "uavap").rglob("*.py"))


def test_every_module_has_a_layer() -> None:
    for path in MODULES:
        _layer(_module_name(path))


@pytest.mark.parametrize("path", MODULES, ids=lambda p: _module_name(p))
def test_imports_point_down(path: Path) -> None:
    importer = _module_name(path)
    for name, line, _ in _imports(path):
        if not name.startswith("uavap"):
            continue
        if (importer, name) in UPWARD_EXCEPTIONS:
            continue
        assert _layer(name) <= _layer(importer), (
            f"{path.relative_to(SRC)}:{line}: {importer} (layer {_layer(importer)}) imports "
            f"{name} (layer {_layer(name)}), which is above it")


@pytest.mark.parametrize("path", MODULES, ids=lambda p: _module_name(p))
def test_function_level_imports_only_for_heavy_libraries(path: Path) -> None:
    for name, line, nested in _imports(path):
        if nested and name != "__future__":
            assert name.split(".")[0] in HEAVY or name.startswith(HEAVY), (
                f"{path.relative_to(SRC)}:{line}: import of {name} inside a function; only "
                f"optional heavy libraries ({', '.join(HEAVY)}) may load lazily")


def _fresh_modules(code: str) -> set[str]:
    script = f"{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         check=True)
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


@pytest.mark.parametrize("code", ["import uavap",
                                  "from uavap import solve, Scenario, static_optimum",
                                  "from uavap.cli import main\nmain(['--version'])"])
def test_heavy_libraries_stay_unloaded(code: str) -> None:
    loaded = _fresh_modules(code)
    for heavy in ("cvxpy", "numba", "dask", "distributed", "matplotlib", "casadi", "scipy",
                  "highspy"):
        assert heavy not in loaded, f"{code!r} imported {heavy}"


def test_solving_with_nlp_loads_casadi_but_not_cvxpy_or_numba() -> None:
    loaded = _fresh_modules(
        "from uavap.io import load_scenario\nfrom uavap import solve\n"
        "solve(load_scenario('examples/scenarios/default.toml'), 'nlp', "
        "{'n_intervals': 40})")
    assert "casadi" in loaded
    for heavy in ("cvxpy", "numba", "dask", "matplotlib"):
        assert heavy not in loaded


@pytest.mark.parametrize("name", methods())
def test_every_method_declares_the_protocol(name: str) -> None:
    method = get_method(name)
    assert method.name == name
    assert callable(method.accepts) and callable(method.solve)
    assert dataclasses.is_dataclass(method.options_type)
    assert method.summary
    assert (method.prepare is None) == (method.structure_key is None)
