"""Parameter sweeps: sweep files, case ids, the store, pool and Dask runners, resume."""

from __future__ import annotations

import io
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from uavap import cli, sweeps
from uavap.sweeps import SweepStore, expand_cases, load_sweep, parse_sweep, run_sweep

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "examples" / "scenarios" / "default.toml"

SMALL = f"""
name = "small"
base = "{DEFAULT.as_posix()}"
methods = ["straight", "flyhover", "nlp"]
[axes]
horizon = [12.0, 16.0, 20.0]
users = {{ count = [3], drops = 3, area = [[0, 0], [8, 8]], seed = 7 }}
[options.nlp]
n_intervals = 24
[run]
batch_seconds = 0.3
"""

# Long enough to be killed halfway (about 5 s on two cores): chains of 8 horizons.
KILLABLE = f"""
name = "killable"
base = "{DEFAULT.as_posix()}"
methods = ["flyhover", "nlp"]
[axes]
horizon = [12.0, 13.0, 14.0, 16.0, 18.0, 20.0, 22.0, 24.0]
users = {{ count = [4], drops = 4, area = [[0, 0], [8, 8]], seed = 3 }}
[options.nlp]
n_intervals = 40
[run]
batch_seconds = 0.5
"""

#: Columns that must agree between runs (timings and finish times may differ).
COMPARED = ("case_id", "method", "config_hash", "params", "scenario", "status", "success",
            "message", "throughput", "upper_bound", "gap", "n_points", "trajectory")


def write(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def table(store_path: Path) -> dict[tuple[str, str], tuple]:
    with SweepStore(store_path, readonly=True) as store:
        rows = store.records()
    out = {}
    for r in rows:
        key = (r["case_id"], r["method"])
        assert key not in out, f"{key} stored twice"
        out[key] = tuple(r[c] for c in COMPARED)
    return out


def integrity(store_path: Path) -> str:
    conn = sqlite3.connect(store_path)
    try:
        return conn.execute("PRAGMA integrity_check").fetchone()[0]
    finally:
        conn.close()


def run(path: Path, store: Path, **kwargs) -> sweeps.SweepReport:
    spec = load_sweep(path)
    with SweepStore(store) as st:
        return run_sweep(spec, st, progress=False, **kwargs)


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> tuple[Path, Path]:
    """The small sweep run once, uninterrupted, on a 2-process pool."""
    folder = tmp_path_factory.mktemp("reference")
    path = write(folder, SMALL)
    store = folder / "small.sqlite"
    report = run(path, store, workers=2)
    assert report.solved == report.total == 27 and report.failed == 0
    return path, store


# --------------------------------------------------------------------------- spec, cases


def test_case_ids_are_stable_and_seeded(tmp_path):
    spec = load_sweep(write(tmp_path, SMALL))
    cases = expand_cases(spec)
    again = expand_cases(load_sweep(write(tmp_path, SMALL, "again.toml")))
    assert [c.case_id for c in cases] == [c.case_id for c in again]
    assert len({c.case_id for c in cases}) == len(cases) == 9
    for a, b in zip(cases, again, strict=True):
        np.testing.assert_array_equal(a.scenario.user_positions, b.scenario.user_positions)
    # Axis order does not change the cases; the seed changes the drops.
    swapped = SMALL.replace('horizon = [12.0, 16.0, 20.0]', 'horizon = [20.0, 12.0, 16.0]')
    assert {c.case_id for c in expand_cases(load_sweep(write(tmp_path, swapped, "s.toml")))} \
        == {c.case_id for c in cases}
    reseeded = expand_cases(load_sweep(write(tmp_path, SMALL.replace("seed = 7", "seed = 8"),
                                             "r.toml")))
    assert not {c.case_id for c in reseeded} & {c.case_id for c in cases}
    # A drop depends only on (seed, count, drop index).
    users = spec.users
    assert users is not None
    np.testing.assert_array_equal(users.positions(3, 1), users.positions(3, 1))
    assert cases[0].params == {"horizon": 12.0, "n_users": 3, "drop_index": 0, "seed": 7}


def test_zip_and_axes_build_the_scenarios(tmp_path):
    text = f"""
base = "{DEFAULT.as_posix()}"
combine = "zip"
methods = ["straight"]
[axes]
horizon = [12.0, 20.0]
max_speed = [1.0, 2.0]
altitude = [1.5]
weights = [[1, 1, 1, 1, 1], [2, 1, 1, 1, 1]]
"""
    cases = expand_cases(load_sweep(write(tmp_path, text)))
    assert [(c.scenario.horizon, c.scenario.uav.max_speed) for c in cases] == [
        (12.0, 1.0), (20.0, 2.0)]
    assert all(c.scenario.uav.altitude == 1.5 for c in cases)
    assert cases[1].scenario.weights.tolist() == [2, 1, 1, 1, 1]


def test_trajectory_encoding_is_exact():
    rng = np.random.default_rng(0)
    times = np.sort(rng.random(17)) * 3
    times[0] = 0.0
    points = rng.normal(size=(17, 2))
    back_t, back_p = sweeps.decode_trajectory(sweeps.encode_trajectory(times, points), 17)
    assert np.array_equal(back_t, times) and np.array_equal(back_p, points)


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        (("horizon = [12.0, 16.0, 20.0]", "horizon = [12.0]\nspeed = [1.0]"), "axes.speed"),
        (("horizon = [12.0, 16.0, 20.0]", "horizon = []"), "axes.horizon must be a non-empty"),
        (("horizon = [12.0, 16.0, 20.0]", "horizon = [12.0, -3.0]"), "axes.horizon[1]"),
        (("horizon = [12.0, 16.0, 20.0]", "horizon = [5.0]"), "axes.horizon[0]"),
        (("horizon = [12.0, 16.0, 20.0]", "horizon = [12.0, 'x']"), "axes.horizon[1]"),
        (("count = [3]", "count = [0]"), "axes.users.count"),
        (("drops = 3", "drops = 0"), "axes.users.drops"),
        (('"straight", "flyhover", "nlp"', '"straight", "flyhovr"'), "methods[1]"),
        (("n_intervals = 24", "n_interval = 24"), "options.nlp.n_interval"),
        (("n_intervals = 24", "n_intervals = 1"), "options.nlp.n_intervals"),
        (("batch_seconds = 0.3", "batch_second = 0.3"), "run.batch_second"),
    ],
)
def test_bad_sweep_file_exits_2_naming_the_field(tmp_path, capsys, change, needle):
    path = write(tmp_path, SMALL.replace(*change))
    assert cli.main(["sweep", str(path), "--store", str(tmp_path / "s.sqlite")]) == 2
    err = capsys.readouterr().err
    assert needle in err and str(path) in err and "Traceback" not in err
    assert not (tmp_path / "s.sqlite").exists()


def test_status_before_the_first_run_creates_no_store(tmp_path, capsys):
    path = write(tmp_path, SMALL)
    store = tmp_path / "later.sqlite"
    assert cli.main(["sweep", str(path), "--store", str(store), "--status"]) == 0
    out = capsys.readouterr().out
    assert f"9 cases x 3 methods = 27 results ({store})" in out
    assert "  total              0       0         27" in out
    assert not store.exists()
    with SweepStore(store, memory=True) as empty:
        assert empty.path == store and empty.keys() == {}
    assert not store.exists()


def test_weights_must_match_the_users(tmp_path):
    text = SMALL.replace("[options.nlp]", "weights = [[1, 1]]\n[options.nlp]")
    with pytest.raises(sweeps.ValidationError, match=r"axes\.weights\[0\]"):
        load_sweep(write(tmp_path, text))


def test_parse_sweep_with_inline_base():
    base = {"horizon": 12.0, "uav": {"start": [0, 0], "end": [4, 0]},
            "users": [{"position": [2, 1]}]}
    spec = parse_sweep({"base": base, "axes": {"horizon": [5, 6]}, "methods": "straight"})
    assert [c.scenario.horizon for c in expand_cases(spec)] == [5.0, 6.0]
    with pytest.raises(sweeps.ValidationError, match=r"base\.uav\.end"):
        parse_sweep({"base": {**base, "uav": {"start": [0, 0]}}})


# --------------------------------------------------------------------------- running


def test_resume_skips_finished_cases(reference, tmp_path):
    path, store = reference
    report = run(path, store, workers=2)
    assert report.solved == 0 and report.skipped == 27
    assert integrity(store) == "ok"


def test_dask_cluster_gives_identical_results(reference, tmp_path):
    pytest.importorskip("distributed")
    sweeps.configure_dask()
    from distributed import Client, LocalCluster

    path, ref_store = reference
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        trims = client.run(lambda: os.environ.get("MALLOC_TRIM_THRESHOLD_"))
        assert set(trims.values()) == {None}
        store = tmp_path / "dask.sqlite"
        report = run(path, store, scheduler=cluster.scheduler_address)
    assert report.solved == 27 and report.failed == 0
    assert table(store) == table(ref_store)


def test_sigkill_halfway_then_resume_equals_uninterrupted(tmp_path):
    path = write(tmp_path, KILLABLE)
    store = tmp_path / "killed.sqlite"
    total = 64
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    proc = subprocess.Popen(
        [sys.executable, "-m", "uavap.cli", "sweep", str(path), "--store", str(store),
         "--workers", "2", "--quiet"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env,
    )
    committed = 0
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if store.exists():
                try:
                    conn = sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=5)
                    committed = conn.execute("SELECT count(*) FROM results").fetchone()[0]
                    conn.close()
                except sqlite3.OperationalError:
                    committed = 0
                if committed >= 4:
                    break
            time.sleep(0.02)
        assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert integrity(store) == "ok"
    partial = table(store)
    assert 0 < len(partial) < total

    report = run(path, store, workers=2)
    assert report.skipped == len(partial) and report.solved == total - len(partial)
    assert integrity(store) == "ok"
    resumed = table(store)
    assert len(resumed) == total
    assert all(resumed[k] == v for k, v in partial.items())  # nothing committed was lost

    clean = tmp_path / "clean.sqlite"
    run(path, clean, workers=2)
    assert resumed == table(clean)


def test_status_export_and_stale_cases(reference, tmp_path, capsys):
    path, ref_store = reference
    store = tmp_path / "copy.sqlite"
    src = sqlite3.connect(ref_store)
    dst = sqlite3.connect(store)
    src.backup(dst)
    src.close()
    dst.close()

    assert cli.main(["sweep", str(path), "--store", str(store), "--status"]) == 0
    out = capsys.readouterr().out
    assert "9 cases x 3 methods = 27 results" in out
    assert "nlp" in out and "total" in out and "remaining" in out

    csv_path = tmp_path / "out" / "results.csv"
    assert cli.main(["sweep", str(path), "--store", str(store), "--export", str(csv_path)]) == 0
    lines = csv_path.read_text().splitlines()
    assert len(lines) == 28 and lines[0].startswith("case_id,method,horizon")
    assert not list(csv_path.parent.glob(".*.tmp*"))

    parquet = tmp_path / "results.parquet"
    code = cli.main(["sweep", str(path), "--store", str(store), "--export", str(parquet)])
    try:
        import pyarrow  # noqa: F401
        assert code == 0 and parquet.exists()
    except ImportError:
        assert code == 2 and "pyarrow" in capsys.readouterr().err

    # Drop one horizon, add another: 3 new cases per method, 3 stale ones reported.
    changed = write(tmp_path, path.read_text().replace("[12.0, 16.0, 20.0]",
                                                       "[12.0, 16.0, 24.0]"), "changed.toml")
    assert cli.main(["sweep", str(changed), "--store", str(store), "--status"]) == 0
    out = capsys.readouterr().out
    assert "9 stored results no longer belong to this sweep" in out
    assert cli.main(["sweep", str(changed), "--store", str(store), "--workers", "2",
                     "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "9 solved now, 18 already stored" in out
    assert "9 stored results no longer belong to this sweep" in out
    assert len(table(store)) == 36
    assert cli.main(["sweep", str(changed), "--store", str(store), "--prune", "--quiet"]) == 0
    assert "pruned 9 stale results" in capsys.readouterr().out
    assert len(table(store)) == 27

    # Other nlp options: those results are re-solved (replaced), the others are kept.
    opts = write(tmp_path, changed.read_text().replace("n_intervals = 24", "n_intervals = 20"),
                 "opts.toml")
    assert cli.main(["sweep", str(opts), "--store", str(store), "--quiet"]) == 0
    assert "9 solved now, 18 already stored" in capsys.readouterr().out
    assert len(table(store)) == 27


def test_sweep_plot(reference, tmp_path, capsys):
    _, store = reference
    out = tmp_path / "fig.png"
    assert cli.main(["sweep-plot", str(store), "--x", "horizon", "--out", str(out)]) == 0
    assert out.stat().st_size > 1000
    assert cli.main(["sweep-plot", str(store), "--x", "colour", "--out", str(out)]) == 2
    assert "--x colour" in capsys.readouterr().err
    assert cli.main(["sweep-plot", str(tmp_path / "none.sqlite")]) == 2


def test_plot_sweep_returns_handles():
    from uavap.plotting import close, plot_sweep

    records = [{"method": m, "horizon": h, "throughput": h + d, "gap": 0.1}
               for m in ("a", "b") for h in (1.0, 2.0) for d in (0.0, 1.0)]
    summary = sweeps.summarise(records, "horizon")
    handles = plot_sweep(summary, "horizon")
    assert set(handles["lines"]) == {"a", "b"}
    np.testing.assert_allclose(handles["lines"]["a"].get_ydata(), [1.5, 2.5])
    close(handles["ax"].figure)
    assert summary["a"]["low"][0] < 1.5 < summary["a"]["high"][0]


def test_progress_lines_without_a_terminal():
    stream = io.StringIO()
    progress = sweeps.Progress(4, stream=stream, interval=0.0)
    progress.update(2)
    progress.update(2, failed=1)
    progress.close()
    lines = stream.getvalue().splitlines()
    assert lines[-1].startswith("sweep: 4/4 (100 %), 1 failed") and "ETA" in lines[0]


def test_failed_case_is_stored_with_its_error(tmp_path, monkeypatch):
    rows = sweeps.run_batch([{"items": [{
        "case_id": "x", "method": "straight", "config_hash": "h", "continuation": False,
        "scenario": {"horizon": 1.0}, "options": {},
    }]}])
    assert rows[0]["status"] == "error" and not rows[0]["success"]
    assert "ValidationError" in rows[0]["error"]


def test_store_rejects_other_files(tmp_path):
    bogus = tmp_path / "bogus.sqlite"
    bogus.write_bytes(b"not a database at all" * 100)
    with pytest.raises(sweeps.SweepError, match="not a uavap sweep store"):
        SweepStore(bogus)
    assert json.loads(sweeps.canonical_json({"b": 1, "a": [1.0]})) == {"a": [1.0], "b": 1}


def test_a_failed_task_is_reported_and_retried(tmp_path):
    import concurrent.futures as cf

    class Flaky(cf.ThreadPoolExecutor):
        calls = 0

        def submit(self, fn, *args, **kwargs):
            Flaky.calls += 1
            if Flaky.calls == 1:
                future: cf.Future = cf.Future()
                future.set_exception(RuntimeError("worker lost"))
                return future
            return super().submit(fn, *args, **kwargs)

    text = SMALL.replace('"straight", "flyhover", "nlp"', '"straight"')
    path = write(tmp_path, text.replace("[options.nlp]\nn_intervals = 24\n", ""))
    store = tmp_path / "flaky.sqlite"
    stream = io.StringIO()
    spec = load_sweep(path)
    with Flaky(2) as ex, SweepStore(store) as st:
        report = run_sweep(spec, st, executor=ex, slots=2, progress=False, stream=stream)
    assert report.lost >= 1 and report.solved == 9 - report.lost
    assert "worker lost" in stream.getvalue()
    again = run(path, store, workers=1)
    assert again.solved == report.lost and len(table(store)) == 9


def test_objective_is_a_sweep_axis(tmp_path):
    text = f"""
base = "{DEFAULT.as_posix()}"
methods = ["nlp"]
[axes]
objective = ["weighted_sum", "max_min", {{ kind = "proportional_fair" }}]
[options.nlp]
n_intervals = 40
"""
    path = write(tmp_path, text)
    cases = expand_cases(load_sweep(path))
    assert [c.scenario.objective.kind for c in cases] == [
        "weighted_sum", "max_min", "proportional_fair"]
    assert [c.params["objective"] for c in cases] == [
        "weighted_sum", "max_min", "proportional_fair"]
    # The paper's objective keeps the case id of the same sweep without the axis.
    plain = expand_cases(load_sweep(write(tmp_path, text.replace(
        'objective = ["weighted_sum", "max_min", { kind = "proportional_fair" }]',
        "horizon = [24.0]"), "plain.toml")))
    assert plain[0].case_id == cases[0].case_id
    report = run(path, tmp_path / "o.sqlite", workers=1)
    assert report.solved == 3 and report.failed == 0
    out = tmp_path / "o.csv"
    assert cli.main(["sweep", str(path), "--store", str(tmp_path / "o.sqlite"),
                     "--export", str(out)]) == 0
    import csv

    rows = {r["objective"]: r for r in csv.DictReader(out.open())}
    assert set(rows) == {"weighted_sum", "max_min", "proportional_fair"}
    assert float(rows["weighted_sum"]["objective_value"]) == pytest.approx(
        float(rows["weighted_sum"]["throughput"]))
    assert float(rows["max_min"]["objective_value"]) > 4.0  # every user gets > 4 bit/Hz
    bad = write(tmp_path, text.replace('"max_min"', '"max_minn"'), "bad.toml")
    with pytest.raises(sweeps.ValidationError, match=r"axes\.objective\[1\]\.kind is not a "
                                                      r"known objective, got 'max_minn'; "
                                                      r"did you mean "
                                                      r"'max_min'\?"):
        load_sweep(bad)


def test_default_store_goes_to_the_current_directory_not_next_to_the_spec(
        tmp_path, monkeypatch, capsys):
    spec_dir, work = tmp_path / "examples", tmp_path / "work"
    spec_dir.mkdir()
    work.mkdir()
    text = SMALL.replace('methods = ["straight", "flyhover", "nlp"]', 'methods = ["straight"]')
    path = write(spec_dir, text.replace("[options.nlp]\nn_intervals = 24\n", ""), "tiny.toml")
    monkeypatch.chdir(work)
    assert cli.main(["sweep", str(path), "--quiet", "--workers", "1"]) == 0
    assert sorted(p.name for p in spec_dir.iterdir()) == ["tiny.toml"]
    assert (work / "tiny.sqlite").exists()
    assert cli.main(["sweep-plot", "tiny.sqlite"]) == 0
    assert (work / "tiny-horizon.png").exists()
    assert sorted(p.name for p in spec_dir.iterdir()) == ["tiny.toml"]
