"""The result store: SQLite in WAL mode, one row per (case, method), and its file lock.

Only the parent process of a run writes to a store (:class:`SweepStore`); a second runner on
the same store is refused by :func:`store_lock`. The format (``meta.format`` =
:data:`FORMAT`) is stable: stores written by earlier versions stay readable.
"""

from __future__ import annotations

import contextlib
import os
import sqlite3
import zlib
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from uavap.errors import SweepError

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: no lock
    fcntl = None  # type: ignore[assignment]

FORMAT = "uavap-sweep-store/1"
#: Columns of the result table that hold a case's scenario parameters (plottable x axes).
PARAM_COLUMNS = ("horizon", "max_speed", "altitude", "path_loss_exponent", "noise_power",
                 "n_users", "seed", "drop_index")


# --------------------------------------------------------------------------- trajectories


def encode_trajectory(times: np.ndarray, waypoints: np.ndarray) -> bytes:
    """Compress ``[times; x; y]`` (shape (3, n)) as zlib of its float64 LE bytes (exact)."""
    data = np.vstack([np.asarray(times, dtype=float), np.asarray(waypoints, dtype=float).T])
    return zlib.compress(np.ascontiguousarray(data, dtype="<f8").tobytes(), 6)


def decode_trajectory(blob: bytes, n_points: int) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`encode_trajectory`: ``(times, waypoints)``."""
    data = np.frombuffer(zlib.decompress(blob), dtype="<f8").reshape(3, n_points)
    return data[0].copy(), data[1:].T.copy()


# --------------------------------------------------------------------------- the store

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS results (
    id INTEGER PRIMARY KEY,
    case_id TEXT NOT NULL,
    method TEXT NOT NULL,
    config_hash TEXT NOT NULL,
    params TEXT NOT NULL,
    scenario TEXT NOT NULL,
    options TEXT NOT NULL,
    horizon REAL NOT NULL,
    max_speed REAL NOT NULL,
    altitude REAL NOT NULL,
    path_loss_exponent REAL NOT NULL,
    noise_power REAL NOT NULL,
    n_users INTEGER NOT NULL,
    seed INTEGER,
    drop_index INTEGER,
    status TEXT NOT NULL,
    success INTEGER NOT NULL,
    message TEXT NOT NULL,
    throughput REAL,
    upper_bound REAL,
    gap REAL,
    wall_time_s REAL,
    stats TEXT NOT NULL,
    n_points INTEGER,
    trajectory BLOB,
    error TEXT,
    finished_at REAL NOT NULL,
    UNIQUE (case_id, method)
);
"""

_ROW_COLUMNS = (
    "case_id", "method", "config_hash", "params", "scenario", "options", "horizon",
    "max_speed", "altitude", "path_loss_exponent", "noise_power", "n_users", "seed",
    "drop_index", "status", "success", "message", "throughput", "upper_bound", "gap",
    "wall_time_s", "stats", "n_points", "trajectory", "error", "finished_at",
)


class SweepStore:
    """The SQLite result store: one row per (case, method), WAL mode, fsync on commit.

    Parameters
    ----------
    path : str or PathLike
        The database file (created with its schema when missing).
    readonly : bool
        Open an existing store for reading only.
    memory : bool
        Hold a new, empty store in memory instead: nothing is read from or written to
        ``path``, which is only the name the store reports (e.g. for the status of a sweep
        whose store does not exist yet).

    Notes
    -----
    Each :meth:`add` is one transaction, so a crash loses at most the results not yet
    committed; ``UNIQUE(case_id, method)`` keeps every pair at most once.
    """

    def __init__(self, path: str | os.PathLike[str], *, readonly: bool = False,
                 memory: bool = False) -> None:
        if readonly and memory:
            raise ValueError("a store in memory cannot be read-only (it starts empty)")
        self.path = Path(path)
        if memory:
            self.conn = sqlite3.connect(":memory:")
        elif readonly:
            if not self.path.exists():
                raise SweepError(f"{self.path}: no such sweep store")
            self.conn = sqlite3.connect(f"file:{self.path}?mode=ro", uri=True, timeout=30)
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.conn = sqlite3.connect(self.path, timeout=30)
        try:
            if not readonly:
                self.conn.execute("PRAGMA journal_mode=WAL")
                self.conn.execute("PRAGMA synchronous=FULL")
                with self.conn:
                    self.conn.executescript(_SCHEMA)
                    self.conn.execute("INSERT OR IGNORE INTO meta VALUES ('format', ?)",
                                      (FORMAT,))
            fmt = self.conn.execute("SELECT value FROM meta WHERE key = 'format'").fetchone()
        except sqlite3.DatabaseError as err:
            self.conn.close()
            raise SweepError(f"{self.path}: not a uavap sweep store ({err})") from None
        if fmt is None or fmt[0] != FORMAT:
            self.conn.close()
            raise SweepError(f"{self.path}: not a uavap sweep store (format {fmt})")

    def close(self) -> None:
        """Close the connection."""
        self.conn.close()

    def __enter__(self) -> SweepStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def set_meta(self, key: str, value: str) -> None:
        """Record a metadata value (e.g. the last sweep spec)."""
        with self.conn:
            self.conn.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, value))

    def keys(self) -> dict[tuple[str, str], tuple[str, bool]]:
        """``(case_id, method) -> (config_hash, success)`` of every stored row."""
        cur = self.conn.execute("SELECT case_id, method, config_hash, success FROM results")
        return {(c, m): (h, bool(s)) for c, m, h, s in cur}

    def add(self, rows: Sequence[Mapping[str, Any]]) -> None:
        """Commit ``rows`` (full row dicts) in one transaction; a re-solved pair is replaced."""
        marks = ", ".join("?" for _ in _ROW_COLUMNS)
        sql = f"INSERT OR REPLACE INTO results ({', '.join(_ROW_COLUMNS)}) VALUES ({marks})"
        with self.conn:
            self.conn.executemany(sql, [tuple(r[c] for c in _ROW_COLUMNS) for r in rows])

    def trajectory(self, case_id: str, method: str) -> tuple[np.ndarray, np.ndarray] | None:
        """The stored plan ``(times, waypoints)`` of a pair, or None."""
        row = self.conn.execute(
            "SELECT trajectory, n_points FROM results WHERE case_id = ? AND method = ?",
            (case_id, method)).fetchone()
        if row is None or row[0] is None:
            return None
        return decode_trajectory(row[0], row[1])

    def records(self, keys: Iterable[tuple[str, str]] | None = None) -> list[dict[str, Any]]:
        """Stored rows as dicts (trajectory and stats decoded lazily: blobs are kept)."""
        cur = self.conn.execute("SELECT * FROM results ORDER BY id")
        names = [d[0] for d in cur.description]
        rows = [dict(zip(names, r, strict=True)) for r in cur]
        if keys is not None:
            wanted = set(keys)
            rows = [r for r in rows if (r["case_id"], r["method"]) in wanted]
        return rows

    def delete(self, keys: Iterable[tuple[str, str]]) -> int:
        """Delete the given pairs; return how many rows went."""
        with self.conn:
            cur = self.conn.executemany(
                "DELETE FROM results WHERE case_id = ? AND method = ?", list(keys))
        return cur.rowcount


def default_store_path(sweep_path: str | os.PathLike[str]) -> Path:
    """``dir/SWEEP.toml`` -> ``SWEEP.sqlite`` in the current directory.

    Not next to the sweep file, which may be inside a source tree (the examples).
    """
    return Path(Path(sweep_path).stem + ".sqlite")


@contextlib.contextmanager
def store_lock(store_path: str | os.PathLike[str]) -> Iterator[None]:
    """One runner per store: hold an exclusive ``flock`` on ``STORE.lock`` (POSIX only).

    Raises
    ------
    SweepError
        When another process holds the lock (another ``uavap sweep`` on this store).
    """
    path = Path(store_path)
    if fcntl is None:  # pragma: no cover - not POSIX
        yield
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_name(path.name + ".lock"), "a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise SweepError(f"{path}: another uavap sweep is running on this store") \
                from None
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
