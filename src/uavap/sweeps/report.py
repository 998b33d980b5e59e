"""Reports on a sweep's store: the status table, CSV/Parquet exports and summaries.

:func:`status_table` counts done / failed / remaining pairs per method. :func:`export`
writes one row per pair (CSV, or Parquet with pyarrow). :func:`summary_records` and
:func:`summarise` give, per method and value of a swept parameter, the mean and the
Student-t confidence interval over the drops (what ``uavap sweep-plot`` draws).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from uavap.errors import SweepError
from uavap.io.atomic import atomic_path
from uavap.sweeps._checks import is_number
from uavap.sweeps.plan import plan_sweep
from uavap.sweeps.spec import SweepSpec
from uavap.sweeps.store import PARAM_COLUMNS, SweepStore

#: Columns of an export (``params`` flattened into one column per axis before them).
EXPORT_COLUMNS = (
    "case_id", "method", "horizon", "max_speed", "altitude", "path_loss_exponent",
    "noise_power", "n_users", "seed", "drop_index", "status", "success", "throughput",
    "upper_bound", "gap", "wall_time_s", "iterations", "objective", "objective_value",
    "message", "params",
)


# --------------------------------------------------------------------------- status, export


def status_table(spec: SweepSpec, store: SweepStore) -> str:
    """Done / failed / remaining per method, plus outdated and stale pairs, as text."""
    plan = plan_sweep(spec, store)
    n_cases = len(plan.cases)
    lines = [f"sweep {spec.name}: {n_cases} cases x {len(spec.methods)} methods = "
             f"{len(plan.expected)} results ({store.path})",
             f"  {'method':<12}{'done':>8}{'failed':>8}{'remaining':>11}"]
    todo = set(plan.todo)
    for method in spec.methods:
        keys = [k for k in plan.expected if k[1] == method.name]
        done = sum(1 for k in keys if k in plan.done and k not in plan.failed)
        failed = sum(1 for k in keys if k in plan.failed)
        remaining = sum(1 for k in keys if k in todo)
        lines.append(f"  {method.name:<12}{done:>8}{failed:>8}{remaining:>11}")
    total_done = len(plan.done) - len(plan.failed)
    lines.append(f"  {'total':<12}{total_done:>8}{len(plan.failed):>8}{len(plan.todo):>11}")
    lines.extend(stale_lines(plan.stale, plan.outdated))
    if plan.damaged:
        lines.append(f"{plan.damaged} stored results are damaged (checksum mismatch) and "
                     "counted as remaining; a run re-solves them")
    return "\n".join(lines)


def stale_lines(stale: Iterable[tuple[str, str]], outdated: Iterable[tuple[str, str]],
                show: int = 5) -> list[str]:
    """Lines on outdated pairs (re-solved by a run) and stale ones (listed, up to ``show``).

    Parameters
    ----------
    stale, outdated : iterable of (case_id, method)
        See :class:`~uavap.sweeps.plan.SweepPlan`.
    show : int
        How many stale pairs to list.

    Returns
    -------
    list of str
        No lines when there is nothing outdated or stale.
    """
    lines = []
    stale, outdated = sorted(stale), sorted(outdated)
    if outdated:
        lines.append(f"{len(outdated)} stored results were solved with other method options; "
                     "a run re-solves them")
    if stale:
        lines.append(f"{len(stale)} stored results no longer belong to this sweep (kept; "
                     "--prune deletes them):")
        lines.extend(f"  {c} {m}" for c, m in stale[:show])
        if len(stale) > show:
            lines.append(f"  ... and {len(stale) - show} more")
    return lines


def export_rows(spec: SweepSpec | None, store: SweepStore) -> list[dict[str, Any]]:
    """Rows for an export: the sweep's pairs (every stored pair when ``spec`` is None)."""
    keys = None
    if spec is not None:
        plan = plan_sweep(spec, store)
        keys = plan.done
    rows = []
    for record in store.records(keys):
        params = json.loads(record["params"])
        stats = json.loads(record["stats"] or "{}")
        row = {c: record.get(c) for c in EXPORT_COLUMNS if c in record}
        row["success"] = bool(record["success"])
        row["iterations"] = stats.get("iterations")
        objective = stats.get("objective") or {"kind": "weighted_sum",
                                               "value": record.get("throughput")}
        row["objective"] = objective["kind"]
        row["objective_value"] = objective["value"]
        row["params"] = record["params"]
        if stats.get("bandwidth_hz") is not None and record.get("throughput") is not None:
            row["throughput_bits"] = record["throughput"] * stats["bandwidth_hz"]
        for key, value in params.items():
            if key not in row:
                row[key] = json.dumps(value) if isinstance(value, list) else value
        rows.append(row)
    return rows


def export(spec: SweepSpec | None, store: SweepStore, path: str | os.PathLike[str]) -> int:
    """Write the results as CSV (``.csv``) or Parquet (``.parquet``) atomically.

    Returns
    -------
    int
        The number of rows written.

    Raises
    ------
    SweepError
        On another suffix, or Parquet without pyarrow.
    """
    target = Path(path)
    suffix = target.suffix.lower()
    if suffix not in (".csv", ".parquet"):
        raise SweepError(f"{target}: export to .csv or .parquet, not {suffix or 'no suffix'!r}")
    if suffix == ".parquet":
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise SweepError("Parquet export needs pyarrow: pip install 'uavap[parquet]' "
                             "(or export to .csv)") from None
    rows = export_rows(spec, store)
    columns = list(EXPORT_COLUMNS)
    for row in rows:
        columns.extend(k for k in row if k not in columns)
    if suffix == ".csv":
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        with atomic_path(target) as tmp:
            tmp.write_text(buffer.getvalue(), encoding="utf-8")
    else:
        table = pa.Table.from_pylist([{c: r.get(c) for c in columns} for r in rows])
        with atomic_path(target) as tmp:
            pq.write_table(table, tmp)
    return len(rows)


# --------------------------------------------------------------------------- summaries


def summary_records(store: SweepStore, x: str) -> list[dict[str, Any]]:
    """``{"method", x, "throughput", "gap", "success"}`` of every stored row with a value.

    ``x`` is a column (``horizon``, ``max_speed``, ``altitude``, ``path_loss_exponent``,
    ``noise_power``, ``n_users``) or a numeric axis in the rows' parameters. Rows of a
    scenario in physical units with a bandwidth also have ``throughput_bits``.
    """
    records = store.records()
    out = []
    for record in records:
        if record["throughput"] is None:
            continue
        if x in PARAM_COLUMNS:
            value = record[x]
        else:
            params = json.loads(record["params"])
            if x not in params:
                raise SweepError(f"--x {x}: not a parameter of the store; use one of "
                                 f"{', '.join(PARAM_COLUMNS[:6])} or a swept axis")
            value = params[x]
        if not is_number(value):
            raise SweepError(f"--x {x}: not a numeric parameter (got {value!r})")
        out.append({"method": record["method"], x: float(value),
                    "throughput": record["throughput"], "gap": record["gap"],
                    "success": bool(record["success"])})
        bandwidth = json.loads(record["stats"] or "{}").get("bandwidth_hz")
        if bandwidth is not None:
            out[-1]["throughput_bits"] = record["throughput"] * bandwidth
    if not out:
        raise SweepError(f"{store.path}: no results to plot")
    return out


def summarise(records: Sequence[Mapping[str, Any]], x: str, y: str = "throughput",
              level: float = 0.95) -> dict[str, dict[str, np.ndarray]]:
    """Mean and ``level`` confidence interval of ``y`` per method and value of ``x``.

    The interval is Student's t over the rows (drops and any other axis) sharing the method
    and ``x``; with one row it collapses to the mean.

    Returns
    -------
    dict
        ``method -> {"x", "mean", "low", "high", "n"}`` (arrays sorted by x).
    """
    from scipy import stats as sps

    groups: dict[str, dict[float, list[float]]] = {}
    for r in records:
        if r.get(y) is None:
            continue
        groups.setdefault(r["method"], {}).setdefault(float(r[x]), []).append(float(r[y]))
    out = {}
    for method, by_x in groups.items():
        xs = np.array(sorted(by_x))
        mean, low, high, n = [], [], [], []
        for value in xs:
            v = np.array(by_x[value])
            m = float(v.mean())
            half = 0.0
            if v.size > 1:
                half = float(sps.t.ppf(0.5 + level / 2, v.size - 1) * v.std(ddof=1)
                             / math.sqrt(v.size))
            mean.append(m)
            low.append(m - half)
            high.append(m + half)
            n.append(v.size)
        out[method] = {"x": xs, "mean": np.array(mean), "low": np.array(low),
                       "high": np.array(high), "n": np.array(n)}
    return out
