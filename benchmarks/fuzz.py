"""The big fuzz run of issue 20: thousands of hostile inputs against the command line.

Inputs come from the strategies of ``tests/fuzzing.py`` (hostile scenario files, result
files and command lines; here without the "fast" restriction, so ``auto``, ``sca`` and
every hostile grid step or interval count are tried). Each input runs in a persistent
worker process; one that does not answer within ``--timeout`` seconds (default 30) is
killed and counted as a hang. Prints the counts for the note:

    inputs, ok (exit 0/1), clear errors (exit 2, one line), tracebacks (any other
    outcome: traceback, internal error, several lines, warning, half-written file), hangs

and the first few failures in full. Exit code 0 when there are no tracebacks and no hangs.
Run: ``.venv/bin/python benchmarks/fuzz.py [--inputs 2000] [--workers 2]`` (~10 min on two
cores).
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import io
import json
import multiprocessing as mp
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import fuzzing  # noqa: E402

FAILURES = ("traceback", "internal", "lines", "warning", "half-written")


# --------------------------------------------------------------------------- the inputs


def generate(n_inputs: int, seed: int) -> list[dict[str, Any]]:
    """About ``n_inputs`` inputs: 55 % scenario files (2 commands each), 20 % result files,
    25 % command lines."""
    from uavap import solve
    from uavap.io import load_scenario, result_to_dict

    result = json.loads(json.dumps(result_to_dict(
        solve(load_scenario(fuzzing.DEFAULT_TOML), "nlp", {"n_intervals": 40}))))
    inputs: list[dict[str, Any]] = []
    n_files = int(0.55 * n_inputs / 2) + 1
    n_results = int(0.20 * n_inputs) + 1
    n_lines = n_inputs - 2 * n_files - n_results + 2
    common = {"deadline": None, "database": None, "phases": [Phase.generate],
              "suppress_health_check": list(HealthCheck)}

    @settings(max_examples=n_files, **common)
    @given(file=fuzzing.scenario_files())
    def scenario_inputs(file: tuple[str, bytes]) -> None:
        suffix, content = file
        inputs.append({"kind": "scenario", "files": {f"hostile{suffix}": content},
                       "argv": ["validate", "{dir}/hostile" + suffix]})
        inputs.append({"kind": "scenario", "files": {f"hostile{suffix}": content},
                       "argv": ["solve", "{dir}/hostile" + suffix, "--method", "flyhover",
                                "--out", "{dir}/r.json"]})

    @settings(max_examples=n_results, **common)
    @given(content=fuzzing.result_files(result), command=st.sampled_from(
        ["check", "check", "plot", "animate", "init"]))
    def result_inputs(content: bytes, command: str) -> None:
        argv = [command, "{dir}/hostile.json"]
        if command == "animate":
            argv += ["--out", "{dir}/m.gif", "--frames", "3", "--dpi", "20"]
        if command == "init":
            argv = ["solve", "{dir}/s.toml", "--method", "nlp", "--intervals", "20", "--init",
                    "{dir}/hostile.json"]
        inputs.append({"kind": "result", "files": {"hostile.json": content}, "argv": argv})

    @settings(max_examples=n_lines, **common)
    @given(data=st.data())
    def line_inputs(data: Any) -> None:
        argv = data.draw(fuzzing.cli_arguments("{dir}/s.toml", "{dir}/r.json", "{dir}",
                                               fast=False))
        inputs.append({"kind": "argv", "files": {}, "argv": argv, "valid_result": True})

    @settings(max_examples=max(1, n_inputs // 100), **common)
    @given(data=st.data())
    def extreme_inputs(data: Any) -> None:
        scenario = data.draw(fuzzing.extreme_scenarios())
        content = json.dumps(scenario).encode()
        for argv in fuzzing.extreme_commands(scenario, fast=False):
            inputs.append({"kind": "extreme", "files": {"extreme.json": content},
                           "argv": argv, "keep": True})

    @settings(max_examples=max(1, n_inputs // 8), **common)
    @given(content=fuzzing.sweep_files(), command=st.sampled_from(["status", "export", "init",
                                                                  "run"]))
    def sweep_inputs(content: bytes, command: str) -> None:
        argv = {"status": ["sweep", "{dir}/hostile.json", "--status"],
                "export": ["sweep", "{dir}/hostile.json", "--export", "{dir}/e.csv"],
                "run": ["sweep", "{dir}/hostile.json", "--workers", "1", "--quiet"],
                "init": ["solve", "{dir}/s.toml", "--method", "nlp", "--intervals", "20",
                         "--init", "{dir}/hostile.json"]}[command]
        inputs.append({"kind": "sweep", "files": {"hostile.json": content}, "argv": argv})

    store = _small_store()

    @settings(max_examples=max(1, n_inputs // 20), **common)
    @given(content=fuzzing.corrupted_store(store), command=st.sampled_from(
        ["status", "export", "plot", "run"]))
    def store_inputs(content: bytes, command: str) -> None:
        argv = {"status": ["sweep", "{dir}/q.toml", "--store", "{dir}/q.sqlite", "--status"],
                "export": ["sweep", "{dir}/q.toml", "--store", "{dir}/q.sqlite", "--export",
                           "{dir}/e.csv"],
                "plot": ["sweep-plot", "{dir}/q.sqlite", "--out", "{dir}/p.png"],
                "run": ["sweep", "{dir}/q.toml", "--store", "{dir}/q.sqlite", "--workers", "1",
                        "--quiet"]}[command]
        inputs.append({"kind": "store", "argv": argv,
                       "files": {"q.sqlite": content, "q.toml": fuzzing.QUICK_SWEEP.encode()}})

    del seed  # hypothesis draws fresh examples; the counts, not the inputs, are compared
    store_inputs()
    sweep_inputs()
    scenario_inputs()
    result_inputs()
    line_inputs()
    extreme_inputs()
    return inputs


def _small_store() -> bytes:
    """The bytes of a small solved sweep store (the corrupted stores start from it)."""
    from uavap.cli import main as cli

    with tempfile.TemporaryDirectory() as folder:
        sweep = Path(folder) / "q.toml"
        sweep.write_text(fuzzing.QUICK_SWEEP)
        with contextlib.redirect_stdout(io.StringIO()):
            assert cli(["sweep", str(sweep), "--store", f"{folder}/q.sqlite", "--workers", "1",
                        "--quiet"]) == 0
        return (Path(folder) / "q.sqlite").read_bytes()


# --------------------------------------------------------------------------- the workers


def _worker(conn: Any, base: str) -> None:
    """Run inputs sent over ``conn`` until it closes; answer ``(verdict, outcome)``."""
    from fuzzing import run_cli, verdict

    folder = Path(tempfile.mkdtemp(prefix="fuzz-", dir=base))
    default = Path(base) / "s.toml"
    result = Path(base) / "r.json"
    while True:
        try:
            item = conn.recv()
        except EOFError:
            return
        if item.get("keep") and item["argv"][0] == "check":
            if not (folder / "r.json").exists():  # the solve before it wrote nothing
                conn.send(("clear", {"argv": item["argv"], "code": 2, "err": "",
                                     "leftovers": []}))
                continue
        else:
            if folder.exists():
                shutil.rmtree(folder)
            folder.mkdir()
            (folder / "file.txt").write_text("a file where a folder is expected")
            shutil.copyfile(default, folder / "s.toml")
            if not item.get("keep"):
                shutil.copyfile(result, folder / "r.json")
            for name, content in item["files"].items():
                (folder / name).write_bytes(content)
        argv = [a.replace("{dir}", str(folder)) for a in item["argv"]]
        outcome = run_cli(argv, folder)
        kind = verdict(outcome)
        if kind == "ok" and item.get("keep") and argv[0] == "solve":
            written = json.loads((folder / "r.json").read_text())
            if written["success"] and written["throughput"] is None:
                kind = "silent"  # a success without a finite throughput
        conn.send((kind, {"argv": argv, "code": outcome.code,
                                      "err": outcome.err[-3000:],
                                      "leftovers": outcome.leftovers}))


class Pool:
    """Persistent workers; an input that takes longer than the timeout kills its worker."""

    def __init__(self, n: int, base: str, timeout: float) -> None:
        self.context = mp.get_context("forkserver")
        self.context.set_forkserver_preload(["uavap.cli", "uavap.solvers.nlp", "fuzzing"])
        self.base, self.timeout = base, timeout
        self.workers = [self._start() for _ in range(n)]

    def _start(self) -> list[Any]:
        parent, child = self.context.Pipe()
        # Not a daemon: a sweep input starts its own process pool.
        process = self.context.Process(target=_worker, args=(child, self.base), daemon=False)
        process.start()
        child.close()
        return [process, parent, None, 0.0]  # process, pipe, current input, started

    def run(self, inputs: list[dict[str, Any]], report: Any) -> None:
        queue = list(enumerate(inputs))[::-1]
        busy = 0
        while queue or busy:
            for slot in self.workers:
                if slot[2] is None and queue:
                    index, item = queue.pop()
                    slot[1].send(item)
                    slot[2], slot[3] = (index, item), time.monotonic()
                    busy += 1
            time.sleep(0.002)
            for n, slot in enumerate(self.workers):
                if slot[2] is None:
                    continue
                if slot[1].poll():
                    kind, detail = slot[1].recv()
                    report(slot[2], kind, detail, time.monotonic() - slot[3])
                    slot[2] = None
                    busy -= 1
                elif time.monotonic() - slot[3] > self.timeout or not slot[0].is_alive():
                    kind = "hang" if slot[0].is_alive() else "crash"
                    slot[0].kill()
                    slot[0].join()
                    report(slot[2], kind, {"argv": slot[2][1]["argv"]},
                           time.monotonic() - slot[3])
                    self.workers[n] = self._start()
                    busy -= 1

    def close(self) -> None:
        for process, pipe, _, _ in self.workers:
            pipe.close()
            process.join(5)
            if process.is_alive():
                process.kill()


def main() -> int:
    """Generate, run, print the counts."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--inputs", type=int, default=2000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--timeout", type=float, default=30.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--keep", help="write the files of failing inputs into this folder")
    args = parser.parse_args()

    started = time.perf_counter()
    inputs = generate(args.inputs, args.seed)
    print(f"generated {len(inputs)} inputs in {time.perf_counter() - started:.1f} s",
          flush=True)
    counts: collections.Counter[str] = collections.Counter()
    by_kind: dict[str, collections.Counter[str]] = collections.defaultdict(collections.Counter)
    failures: list[tuple[str, dict[str, Any]]] = []
    slowest: list[tuple[float, list[str]]] = []

    def report(job: tuple[int, dict[str, Any]], kind: str, detail: dict[str, Any],
               seconds: float) -> None:
        counts[kind] += 1
        by_kind[job[1]["kind"]][kind] += 1
        slowest.append((seconds, detail.get("argv", [])))
        if kind not in ("ok", "clear"):
            failures.append((kind, detail))
            if args.keep:  # the input's files, to reproduce it
                folder = Path(args.keep) / f"{len(failures):04d}-{kind}"
                folder.mkdir(parents=True, exist_ok=True)
                for name, content in job[1]["files"].items():
                    (folder / name).write_bytes(content)
                (folder / "argv.json").write_text(json.dumps(job[1]["argv"]))
        done = sum(counts.values())
        if done % 250 == 0:
            print(f"  {done}/{len(inputs)}: {dict(counts)}", flush=True)

    with tempfile.TemporaryDirectory(prefix="uavap-fuzz-") as base:
        shutil.copyfile(fuzzing.DEFAULT_TOML, Path(base) / "s.toml")
        from uavap.cli import main as cli

        with contextlib.redirect_stdout(io.StringIO()):
            assert cli(["solve", str(Path(base) / "s.toml"), "--method", "nlp",
                        "--intervals", "40", "--out", str(Path(base) / "r.json")]) == 0
        pool = Pool(args.workers, base, args.timeout)
        try:
            pool.run(inputs, report)
        finally:
            pool.close()
    elapsed = time.perf_counter() - started
    tracebacks = sum(counts[k] for k in counts if k not in ("ok", "clear", "hang"))
    print()
    print(f"inputs        {len(inputs)}")
    print(f"ok (exit 0/1) {counts['ok']}")
    print(f"clear errors  {counts['clear']}")
    kinds = {k: v for k, v in counts.items() if k not in ("ok", "clear", "hang")}
    print(f"tracebacks    {tracebacks}  {kinds}")
    print(f"hangs         {counts['hang']}  (limit {args.timeout:g} s each)")
    print(f"wall time     {elapsed:.0f} s on {args.workers} workers")
    for kind, tally in sorted(by_kind.items()):
        print(f"  {kind:<9} {dict(tally)}")
    print("slowest inputs:")
    for seconds, argv in sorted(slowest, key=lambda item: -item[0])[:5]:
        print(f"  {seconds:6.1f} s  {' '.join(a[:60] for a in argv)[:200]}")
    for kind, detail in failures[:10]:
        print(f"--- {kind}: {detail.get('argv')}\n{detail.get('err', '')[-1500:]}")
    return 0 if tracebacks == 0 and counts["hang"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
