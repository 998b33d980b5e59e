"""Issue 20: sweep store integrity (lock by inode, row checksums, damaged and foreign files,
exit codes, orphaned workers, exports with missing rows, a full disk)."""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import io
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from uavap import cli, sweeps
from uavap.sweeps import SweepStore, load_sweep, run_sweep, store_lock

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "examples" / "scenarios" / "default.toml"

QUICK = f"""
name = "quick"
base = "{DEFAULT.as_posix()}"
methods = ["straight", "flyhover"]
[axes]
horizon = [14.0, 20.0, 24.0]
users = {{ count = [3], drops = 3, area = [[0, 0], [8, 8]], seed = 7 }}
"""
TOTAL = 18

SLOW = f"""
name = "slow"
base = "{DEFAULT.as_posix()}"
methods = ["nlp"]
[axes]
horizon = [12.0, 13.0, 14.0, 16.0, 18.0, 20.0, 22.0, 24.0]
users = {{ count = [4], drops = 8, area = [[0, 0], [8, 8]], seed = 3 }}
[options.nlp]
n_intervals = 400
[run]
continuation = false
"""


def quick_run(sweep: Path, store: Path, **kwargs) -> sweeps.SweepReport:
    """Run in threads (no process pool start-up)."""
    spec = load_sweep(sweep)
    with cf.ThreadPoolExecutor(2) as ex, SweepStore(store) as st:
        return run_sweep(spec, st, executor=ex, slots=2, progress=False,
                         stream=kwargs.pop("stream", io.StringIO()), **kwargs)


@pytest.fixture(scope="module")
def solved(tmp_path_factory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("quick")
    sweep = folder / "quick.toml"
    sweep.write_text(QUICK)
    store = folder / "quick.sqlite"
    report = quick_run(sweep, store)
    assert report.solved == TOTAL and report.failed == 0
    return sweep, store


def copy_store(solved, tmp_path: Path, name: str = "copy.sqlite") -> tuple[Path, Path]:
    sweep, store = solved
    target = tmp_path / name
    shutil.copyfile(store, target)
    return sweep, target


def cli_run(capsys, *args) -> tuple[int, str, str]:
    code = cli.main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def one_line(err: str, *expected: str) -> None:
    assert "Traceback" not in err and "internal error" not in err, err
    lines = [line for line in err.strip().splitlines() if line]
    assert len(lines) == 1, err
    for text in expected:
        assert text in lines[0], (text, lines[0])


# --------------------------------------------------------------------------- the lock


def test_lock_is_keyed_on_the_resolved_file(solved, tmp_path, capsys):
    sweep, store = copy_store(solved, tmp_path)
    link = tmp_path / "link.sqlite"
    link.symlink_to(store)
    hard = tmp_path / "hard.sqlite"
    os.link(store, hard)
    with store_lock(store):
        for other in (link, hard, tmp_path / "." / "copy.sqlite"):
            with pytest.raises(sweeps.SweepError, match="another uavap sweep is running"), \
                    store_lock(other):
                pass
        code, out, err = cli_run(capsys, "sweep", sweep, "--store", link)
        assert code == 2
        one_line(err, "another uavap sweep is running")
        # Readers still may read meanwhile.
        code, out, _ = cli_run(capsys, "sweep", sweep, "--store", link, "--status")
        assert code == 0 and "total" in out
    with store_lock(link):  # released
        pass


def test_a_new_store_is_created_under_the_lock(tmp_path):
    store = tmp_path / "sub" / "new.sqlite"
    with store_lock(store):
        assert store.exists()
        with pytest.raises(sweeps.SweepError):
            with store_lock(store):
                pass
    with SweepStore(store, readonly=True) as st:
        assert st.keys() == {}


# --------------------------------------------------------------------------- checksums


def _flip_inside_a_trajectory(store: Path, count: int = 32) -> tuple[str, str]:
    """Change ``count`` bytes inside one stored trajectory blob in the file itself."""
    with SweepStore(store, readonly=True) as st:
        record = next(r for r in st.records() if r["method"] == "flyhover")
    blob = record["trajectory"]
    data = bytearray(store.read_bytes())
    at = data.find(blob)
    assert at > 0 and len(blob) > count
    start = at + (len(blob) - count) // 2
    for i in range(start, start + count):
        data[i] ^= 0x5A
    store.write_bytes(bytes(data))
    return record["case_id"], record["method"]


def test_a_damaged_row_is_detected_reported_and_re_solved(solved, tmp_path, capsys):
    sweep, store = copy_store(solved, tmp_path)
    key = _flip_inside_a_trajectory(store)
    conn = sqlite3.connect(store)
    assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"  # SQLite sees nothing
    conn.close()

    code, out, _ = cli_run(capsys, "sweep", sweep, "--store", store, "--status")
    assert code == 0
    assert "1 stored results are damaged (checksum mismatch)" in out
    assert f"total{TOTAL - 1:>11}{0:>8}{1:>11}".replace(" ", "") in out.replace(" ", "")

    csv_path = tmp_path / "out.csv"
    code, out, err = cli_run(capsys, "sweep", sweep, "--store", store, "--export", csv_path)
    assert code == 0
    assert f"exported {TOTAL - 1} results" in out
    assert f"1 of the sweep's {TOTAL} results are missing" in err and "1 of them damaged" in err
    assert len(csv_path.read_text().splitlines()) == TOTAL  # header + 17

    stream = io.StringIO()
    report = quick_run(sweep, store, stream=stream)
    assert report.damaged == 1 and report.solved == 1 and report.skipped == TOTAL - 1
    assert "1 stored results were damaged (checksum mismatch) and are re-solved" in \
        stream.getvalue()
    with SweepStore(store, readonly=True) as st:
        rows = st.records()
        assert len(rows) == TOTAL and not st.damaged
        assert key in {(r["case_id"], r["method"]) for r in rows}


def test_garbage_mid_file_is_one_line_everywhere(solved, tmp_path, capsys):
    sweep, store = copy_store(solved, tmp_path)
    data = bytearray(store.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 8192] = os.urandom(8192)
    store.write_bytes(bytes(data))
    for args in (["sweep", sweep, "--store", store, "--status"],
                 ["sweep", sweep, "--store", store, "--export", tmp_path / "x.csv"],
                 ["sweep", sweep, "--store", store, "--workers", "1", "--quiet"],
                 ["sweep-plot", store, "--out", tmp_path / "p.png"]):
        code, _, err = cli_run(capsys, *args)
        assert code in (1, 2), (args, err)
        if code == 2:
            one_line(err, str(store))
        else:  # the run got going and stopped when a page turned out damaged
            assert "Traceback" not in err and str(store) in err
        assert "damaged" in err or "not a uavap sweep store" in err or "malformed" in err
    assert not (tmp_path / "x.csv").exists() and not (tmp_path / "p.png").exists()


@pytest.mark.parametrize("content", ["empty", "foreign", "text"])
def test_empty_or_foreign_files_are_refused_not_overwritten(solved, tmp_path, capsys,
                                                            content):
    sweep, _ = solved
    store = tmp_path / "other.sqlite"
    if content == "empty":
        store.write_bytes(b"")
    elif content == "foreign":
        conn = sqlite3.connect(store)
        conn.execute("CREATE TABLE mine (x)")
        conn.execute("INSERT INTO mine VALUES (42)")
        conn.commit()
        conn.close()
    else:
        store.write_text("precious notes\n" * 100)
    before = hashlib.sha256(store.read_bytes()).hexdigest()
    for args in (["sweep", sweep, "--store", store, "--status"],
                 ["sweep", sweep, "--store", store, "--workers", "1", "--quiet"]):
        code, _, err = cli_run(capsys, *args)
        assert code == 2, err
        one_line(err, str(store), "not a uavap sweep store")
    assert hashlib.sha256(store.read_bytes()).hexdigest() == before
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("other")) in (
        ["other.sqlite"], ["other.sqlite", "other.sqlite.lock"])


# --------------------------------------------------------------------------- disk full


def test_a_full_disk_stops_the_run_and_it_resumes_with_nothing_lost(solved, tmp_path,
                                                                    monkeypatch, capsys):
    sweep, _ = solved
    store = tmp_path / "full.sqlite"
    real_add = SweepStore.add
    state = {"calls": 0}

    def add_until_full(self, rows):
        state["calls"] += 1
        if state["calls"] == 3:  # the disk fills up: SQLite's own error, as on a real disk
            pages = self.conn.execute("PRAGMA page_count").fetchone()[0]
            self.conn.execute(f"PRAGMA max_page_count = {pages}")
            rows = [{**r, "message": "x" * 20000} for r in rows]
        return real_add(self, rows)

    monkeypatch.setattr(SweepStore, "add", add_until_full)
    code, _, err = cli_run(capsys, "sweep", sweep, "--store", store, "--workers", "1",
                             "--quiet")
    assert code == 1, err
    assert "stopped:" in err and "the disk is full" in err and "re-run to resume" in err
    assert "Traceback" not in err
    monkeypatch.setattr(SweepStore, "add", real_add)
    with SweepStore(store, readonly=True) as st:
        kept = {(r["case_id"], r["method"]): r["trajectory"] for r in st.records()}
    assert 0 < len(kept) < TOTAL
    report = quick_run(sweep, store)
    assert report.skipped == len(kept) and report.solved == TOTAL - len(kept)
    with SweepStore(store, readonly=True) as st:
        rows = st.records()
    assert len(rows) == TOTAL
    assert all(kept[(r["case_id"], r["method"])] == r["trajectory"] for r in rows
               if (r["case_id"], r["method"]) in kept)


# --------------------------------------------------------------------------- processes


def _descendants(pid: int) -> set[int]:
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        children.setdefault(int(fields[1]), []).append(int(entry.name))
    out, todo = set(), [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            out.add(child)
            todo.append(child)
    return out


def _alive(pid: int) -> bool:
    try:
        state = (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _start_slow_sweep(tmp_path: Path) -> tuple[subprocess.Popen, set[int]]:
    sweep = tmp_path / "slow.toml"
    sweep.write_text(SLOW)
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    proc = subprocess.Popen(
        [sys.executable, "-m", "uavap.cli", "sweep", str(sweep), "--store",
         str(tmp_path / "slow.sqlite"), "--workers", "2", "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 60
    workers: set[int] = set()
    while time.monotonic() < deadline and proc.poll() is None:
        store = tmp_path / "slow.sqlite"
        if store.exists():
            try:
                conn = sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=5)
                done = conn.execute("SELECT count(*) FROM results").fetchone()[0]
                conn.close()
            except sqlite3.OperationalError:
                done = 0
            if done >= 2:
                workers = _descendants(proc.pid)
                break
        time.sleep(0.05)
    assert proc.poll() is None and len(workers) >= 3, (workers, proc.poll())
    return proc, workers


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_killed_worker_exits_1_as_documented(tmp_path):
    proc, workers = _start_slow_sweep(tmp_path)
    try:
        # The pool's workers are the grandchildren (the forkserver is the child).
        children = {p for p in workers if _descendants(p)}
        victims = sorted(workers - children) or sorted(workers)
        os.kill(victims[-1], signal.SIGKILL)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1, err
    assert "stopped: a worker process died" in err and "re-run to resume" in err
    assert "Traceback" not in err


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_orphaned_workers_exit_within_a_second(tmp_path):
    proc, workers = _start_slow_sweep(tmp_path)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(10)
    killed = time.monotonic()
    while time.monotonic() - killed < 5 and any(_alive(p) for p in workers):
        time.sleep(0.02)
    gone_after = time.monotonic() - killed
    assert not any(_alive(p) for p in workers)
    assert gone_after < 1.0, gone_after


def test_export_says_how_many_are_missing(solved, tmp_path, capsys):
    sweep, store = copy_store(solved, tmp_path)
    with SweepStore(store) as st:
        keys = sorted(st.keys())[:5]
        st.delete(keys)
    code, out, err = cli_run(capsys, "sweep", sweep, "--store", store, "--export",
                             tmp_path / "e.csv")
    assert code == 0
    assert f"exported {TOTAL - 5} results" in out
    assert f"5 of the sweep's {TOTAL} results are missing (not solved yet)" in err


def test_batches_are_bounded_in_memory():
    from uavap.sweeps.plan import MAX_BATCH_BYTES, next_batch

    unit = {"items": [{}], "cost": 1, "bytes": MAX_BATCH_BYTES // 3}
    queue = [dict(unit) for _ in range(10)]
    batch = next_batch(queue, per_case=1e-6, target=10.0, in_flight_cap=1)
    assert len(batch) == 3 and len(queue) == 7
    big = [{"items": [{}], "cost": 1, "bytes": 4 * MAX_BATCH_BYTES}]
    assert len(next_batch(big, per_case=1e-6, target=10.0, in_flight_cap=1)) == 1


def test_undecodable_text_in_the_store_is_one_line(solved, tmp_path, capsys):
    sweep, store = copy_store(solved, tmp_path)
    data = bytearray(store.read_bytes())
    at = data.find(b"uavap-sweep-store/1")
    assert at > 0
    data[at + 3] = 0xFF  # not UTF-8 any more
    store.write_bytes(bytes(data))
    for args in (["sweep", sweep, "--store", store, "--status"],
                 ["sweep-plot", store, "--out", tmp_path / "p.png"]):
        code, _, err = cli_run(capsys, *args)
        assert code == 2
        one_line(err, str(store), "damaged")
