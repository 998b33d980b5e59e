"""The result store: SQLite in WAL mode, one row per (case, method), and its file lock.

Only the parent process of a run writes to a store (:class:`SweepStore`); a second runner on
the same store is refused by :func:`store_lock`. The format (``meta.format`` =
:data:`FORMAT`) is stable: stores written by earlier versions stay readable (their rows
have no checksum and are trusted; new rows get one).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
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
    checksum TEXT,
    UNIQUE (case_id, method)
);
"""

_ROW_COLUMNS = (
    "case_id", "method", "config_hash", "params", "scenario", "options", "horizon",
    "max_speed", "altitude", "path_loss_exponent", "noise_power", "n_users", "seed",
    "drop_index", "status", "success", "message", "throughput", "upper_bound", "gap",
    "wall_time_s", "stats", "n_points", "trajectory", "error", "finished_at",
)
_REAL = frozenset({"horizon", "max_speed", "altitude", "path_loss_exponent", "noise_power",
                   "throughput", "upper_bound", "gap", "wall_time_s", "finished_at"})
_INTEGER = frozenset({"n_users", "seed", "drop_index", "success", "n_points"})
_BLOB = frozenset({"trajectory"})
_JSON = frozenset({"params", "scenario", "options", "stats"})
#: An SQLite database file starts with these 16 bytes.
_SQLITE_HEADER = b"SQLite format 3\x00"


def _normalised(row: Mapping[str, Any]) -> tuple[Any, ...]:
    """The values of ``row`` as SQLite stores and returns them (so checksums agree)."""
    out = []
    for column in _ROW_COLUMNS:
        value = row[column]
        if value is not None:
            if column in _REAL:
                value = float(value)
                if math.isnan(value):  # SQLite stores NaN as NULL
                    value = None
            elif column in _INTEGER:
                value = int(value)
            elif column in _BLOB:
                value = bytes(value)
            else:
                value = str(value)
        out.append(value)
    return tuple(out)


def row_checksum(values: Sequence[Any]) -> str:
    """SHA-256 (hex) of a row's values in :data:`_ROW_COLUMNS` order, each typed and sized.

    Text enters as its UTF-8 bytes, so a row read back as bytes (``text_factory=bytes``)
    gives the same digest; floats by their exact hex form.
    """
    digest = hashlib.sha256()
    for column, value in zip(_ROW_COLUMNS, values, strict=True):
        if value is None:
            part = b"N"
        elif isinstance(value, bool | int):
            part = b"I" + str(int(value)).encode()
        elif isinstance(value, float):
            part = b"F" + value.hex().encode()
        elif isinstance(value, bytes | bytearray | memoryview):
            part = (b"B" if column in _BLOB else b"S") + bytes(value)
        else:
            part = b"S" + str(value).encode("utf-8", "surrogatepass")
        digest.update(len(part).to_bytes(8, "little"))
        digest.update(part)
    return digest.hexdigest()


class SweepStore:
    """The SQLite result store: one row per (case, method), WAL mode, fsync on commit.

    Parameters
    ----------
    path : str or PathLike
        The database file (created with its schema when missing; an existing file must
        already be a uavap sweep store: an empty or foreign file is refused, never
        overwritten).
    readonly : bool
        Open an existing store for reading only.
    memory : bool
        Hold a new, empty store in memory instead: nothing is read from or written to
        ``path``, which is only the name the store reports (e.g. for the status of a sweep
        whose store does not exist yet).

    Notes
    -----
    Each :meth:`add` is one transaction, so a crash loses at most the results not yet
    committed; ``UNIQUE(case_id, method)`` keeps every pair at most once. Every row carries
    a checksum of its values (:func:`row_checksum`), verified whenever rows are read: a
    damaged row is left out of :meth:`keys` and :meth:`records` and listed in
    :attr:`damaged` (row ids), so a run re-solves it. Every SQLite error becomes a
    :class:`~uavap.errors.SweepError` that names the store and says what to do.
    """

    def __init__(self, path: str | os.PathLike[str], *, readonly: bool = False,
                 memory: bool = False) -> None:
        if readonly and memory:
            raise ValueError("a store in memory cannot be read-only (it starts empty)")
        self.path = Path(path)
        #: Row ids whose checksum did not match when they were last read.
        self.damaged: set[int] = set()
        existing = False
        try:
            if memory:
                self.conn = sqlite3.connect(":memory:")
            elif readonly:
                if not self.path.exists():
                    raise SweepError(f"{self.path}: no such sweep store")
                self._check_file()
                existing = True
                self.conn = sqlite3.connect(f"file:{self.path}?mode=ro", uri=True, timeout=30)
            else:
                existing = self.path.exists() or self.path.is_symlink()
                if existing:
                    self._check_file()
                else:
                    self.path.parent.mkdir(parents=True, exist_ok=True)
                self.conn = sqlite3.connect(self.path, timeout=30)
        except OSError as err:
            raise SweepError(f"{self.path}: cannot open the sweep store: "
                             f"{err.strerror or err}") from None
        except sqlite3.Error as err:
            raise SweepError(self._explain(err, "opening it")) from None
        try:
            if existing:  # read the format before writing anything into a foreign file
                self._check_format()
            if not readonly:
                self.conn.execute("PRAGMA journal_mode=WAL")
                self.conn.execute("PRAGMA synchronous=FULL")
                with self.conn:
                    self.conn.executescript(_SCHEMA)
                    self.conn.execute("INSERT OR IGNORE INTO meta VALUES ('format', ?)",
                                      (FORMAT,))
                    columns = {r[1] for r in self.conn.execute("PRAGMA table_info(results)")}
                    if "checksum" not in columns:  # a store of uavap before checksums
                        self.conn.execute("ALTER TABLE results ADD COLUMN checksum TEXT")
            self._check_format()
        except SweepError:
            self.conn.close()
            raise
        except (sqlite3.Error, UnicodeDecodeError) as err:  # undecodable text: damaged
            self.conn.close()
            raise SweepError(self._explain(err, "opening it")) from None

    def _check_file(self) -> None:
        """Refuse an existing file that cannot be a store (empty, a folder, not SQLite)."""
        if self.path.is_dir():
            raise SweepError(f"{self.path}: a folder, not a uavap sweep store")
        with open(self.path, "rb") as handle:
            head = handle.read(len(_SQLITE_HEADER))
        if not head:
            raise SweepError(f"{self.path}: an empty file, not a uavap sweep store; delete it "
                             "or choose another --store")
        if head != _SQLITE_HEADER:
            raise SweepError(f"{self.path}: not a uavap sweep store (not an SQLite database); "
                             "refusing to touch it: choose another --store")

    def _check_format(self) -> None:
        try:
            fmt = self.conn.execute("SELECT value FROM meta WHERE key = 'format'").fetchone()
        except sqlite3.OperationalError as err:
            if "no such table" in str(err):
                raise SweepError(f"{self.path}: not a uavap sweep store (an SQLite database "
                                 "of something else); refusing to touch it: choose another "
                                 "--store") from None
            raise
        if fmt is None or fmt[0] != FORMAT:
            raise SweepError(f"{self.path}: not a uavap sweep store (format {fmt})")

    def _explain(self, err: sqlite3.Error | UnicodeDecodeError, action: str) -> str:
        """One line for an SQLite error: which store, what happened, what to do."""
        text = str(err)
        low = text.lower()
        if isinstance(err, UnicodeDecodeError):
            text, low = f"undecodable text: {err.reason}", "malformed"
        if "full" in low:
            return (f"{self.path}: the disk is full ({action}); the results committed so far "
                    "are kept: free some space and re-run to resume")
        if ("malformed" in low or "not a database" in low or "corrupt" in low
                or "could not decode" in low):
            return (f"{self.path}: the store is damaged ({text}, {action}); move it aside and "
                    "re-run to start a new store, or recover what is left with "
                    f"'sqlite3 {self.path} .recover'")
        if "locked" in low or "busy" in low:
            return (f"{self.path}: the store is busy ({text}, {action}); another process "
                    "holds it: wait and retry")
        if "readonly" in low or "read-only" in low or "unable to open" in low:
            return f"{self.path}: cannot use the store ({text}, {action}); check its folder"
        return f"{self.path}: SQLite error ({text}, {action})"

    @contextlib.contextmanager
    def _sqlite(self, action: str) -> Iterator[None]:
        try:
            yield
        except (sqlite3.Error, UnicodeDecodeError) as err:
            raise SweepError(self._explain(err, action)) from None

    def close(self) -> None:
        """Close the connection."""
        self.conn.close()

    def __enter__(self) -> SweepStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def set_meta(self, key: str, value: str) -> None:
        """Record a metadata value (e.g. the last sweep spec)."""
        with self._sqlite("writing its metadata"), self.conn:
            self.conn.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, value))

    def _rows(self, where: str = "", params: Sequence[Any] = (),
              columns: Sequence[str] = _ROW_COLUMNS) -> Iterator[tuple[int, dict[str, Any]]]:
        """Verified rows ``(id, {column: value})`` in id order; damaged ids go to ``damaged``.

        Text is read as bytes and decoded here, so a damaged (undecodable) row is reported
        instead of stopping the scan.
        """
        names = ", ".join(_ROW_COLUMNS)
        sql = f"SELECT id, checksum, {names} FROM results {where} ORDER BY id"
        wanted = set(columns)
        previous = self.conn.text_factory
        self.conn.text_factory = bytes
        try:
            with self._sqlite("reading results"):
                for row in self.conn.execute(sql, tuple(params)):
                    row_id, stored, values = row[0], row[1], row[2:]
                    if stored is not None and row_checksum(values) != stored.decode(
                            "ascii", "replace"):
                        self.damaged.add(row_id)
                        continue
                    try:
                        record = {
                            c: (v.decode("utf-8") if isinstance(v, bytes) and c not in _BLOB
                                else v)
                            for c, v in zip(_ROW_COLUMNS, values, strict=True) if c in wanted}
                        if stored is None:  # a row without checksum: its JSON must parse
                            for c in _JSON & wanted:
                                json.loads(record[c])
                    except (UnicodeDecodeError, ValueError, TypeError):
                        self.damaged.add(row_id)
                        continue
                    self.damaged.discard(row_id)
                    yield row_id, record
        finally:
            self.conn.text_factory = previous

    def keys(self) -> dict[tuple[str, str], tuple[str, bool]]:
        """``(case_id, method) -> (config_hash, success)`` of every stored, undamaged row."""
        columns = ("case_id", "method", "config_hash", "success")
        return {(r["case_id"], r["method"]): (r["config_hash"], bool(r["success"]))
                for _, r in self._rows(columns=columns)}

    def add(self, rows: Sequence[Mapping[str, Any]]) -> None:
        """Commit ``rows`` (full row dicts) in one transaction; a re-solved pair is replaced."""
        columns = (*_ROW_COLUMNS, "checksum")
        marks = ", ".join("?" for _ in columns)
        sql = f"INSERT OR REPLACE INTO results ({', '.join(columns)}) VALUES ({marks})"
        values = []
        for row in rows:
            normal = _normalised(row)
            values.append((*normal, row_checksum(normal)))
        with self._sqlite("committing results"), self.conn:
            self.conn.executemany(sql, values)

    def trajectory(self, case_id: str, method: str) -> tuple[np.ndarray, np.ndarray] | None:
        """The stored plan ``(times, waypoints)`` of a pair, or None (also when damaged)."""
        for _, row in self._rows("WHERE case_id = ? AND method = ?", (case_id, method),
                                 columns=("trajectory", "n_points")):
            if row["trajectory"] is None:
                return None
            try:
                return decode_trajectory(row["trajectory"], row["n_points"])
            except (zlib.error, ValueError, TypeError):
                return None
        return None

    def records(self, keys: Iterable[tuple[str, str]] | None = None) -> list[dict[str, Any]]:
        """Stored, undamaged rows as dicts (trajectory and stats kept encoded)."""
        wanted = None if keys is None else set(keys)
        out = []
        for row_id, record in self._rows():
            if wanted is None or (record["case_id"], record["method"]) in wanted:
                out.append({"id": row_id, **record})
        return out

    def delete(self, keys: Iterable[tuple[str, str]]) -> int:
        """Delete the given pairs; return how many rows went."""
        with self._sqlite("deleting results"), self.conn:
            cur = self.conn.executemany(
                "DELETE FROM results WHERE case_id = ? AND method = ?", list(keys))
        return cur.rowcount

    def delete_damaged(self) -> int:
        """Delete the rows found damaged (a run then re-solves their pairs); how many."""
        ids = sorted(self.damaged)
        if not ids:
            return 0
        with self._sqlite("deleting damaged results"), self.conn:
            self.conn.executemany("DELETE FROM results WHERE id = ?", [(i,) for i in ids])
        self.damaged.clear()
        return len(ids)


def default_store_path(sweep_path: str | os.PathLike[str]) -> Path:
    """``dir/SWEEP.toml`` -> ``SWEEP.sqlite`` in the current directory.

    Not next to the sweep file, which may be inside a source tree (the examples).
    """
    return Path(Path(sweep_path).stem + ".sqlite")


@contextlib.contextmanager
def store_lock(store_path: str | os.PathLike[str]) -> Iterator[None]:
    """One runner per store: exclusive ``flock`` locks keyed on the resolved file (POSIX).

    Two locks: on ``REAL.lock`` next to the resolved path ``REAL`` (symlinks to one store
    share it, and it covers the store's creation), and on the store file itself (its device
    and inode: hard links and other mounts of one file share it). A missing store is
    created, empty, under the first lock. Close the store before leaving the block (on
    local file systems flock and SQLite's own locks do not interfere).

    Raises
    ------
    SweepError
        When another process holds the lock (another ``uavap sweep`` on this store).
    """
    if fcntl is None:  # pragma: no cover - not POSIX
        yield
        return
    real = Path(os.path.realpath(store_path))
    busy = f"{store_path}: another uavap sweep is running on this store"
    try:
        real.parent.mkdir(parents=True, exist_ok=True)
        handle = open(real.with_name(real.name + ".lock"), "a")
    except OSError as err:
        raise SweepError(f"{store_path}: cannot lock the sweep store: "
                         f"{err.strerror or err}") from None
    with handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise SweepError(busy) from None
        if not real.exists():
            SweepStore(real).close()
        try:
            inode = os.open(real, os.O_RDONLY)
        except OSError as err:
            raise SweepError(f"{store_path}: cannot open the sweep store: "
                             f"{err.strerror or err}") from None
        try:
            try:
                fcntl.flock(inode, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                raise SweepError(busy) from None
            try:
                yield
            finally:
                fcntl.flock(handle, fcntl.LOCK_UN)
        finally:
            os.close(inode)
