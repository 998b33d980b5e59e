"""Parameter sweeps and Monte Carlo studies: sweep files, cases, the result store, the runner.

A *sweep file* (TOML, documented in ``docs/sweeps.md``) names a base scenario, the axes to
vary, how to combine them (``product`` or ``zip``), the methods to run and their options.
:func:`load_sweep` parses and validates it (errors name the field) into a
:class:`SweepSpec` holding its :class:`Case` objects, each with a stable id (a hash of the
canonical JSON of its scenario, seed and drop), and :func:`run_sweep` solves every (case,
method) pair that the :class:`SweepStore` (SQLite, WAL) does not hold yet, on a local
process pool or on an existing Dask cluster, committing each result as it arrives.

Only the parent process writes to the store; workers receive plain data and return plain
data (:func:`run_batch`). Dask is imported only for ``scheduler=...``.

Modules, each importing only those above it:

========================  ==============================================================
``sweeps.cases``          axes, random user drops, :class:`Case`, case ids, canonical JSON
``sweeps.spec``           the sweep file: :func:`parse_sweep`, :class:`SweepSpec`
``sweeps.store``          :class:`SweepStore` (SQLite), the trajectory codec, the lock
``sweeps.plan``           :func:`plan_sweep`: what remains to solve; units and batches
``sweeps.worker``         :func:`run_batch`: what a worker does
``sweeps.executors``      the local process pool and Dask (:func:`open_executor`)
``sweeps.runner``         :func:`run_sweep`, :class:`Progress`, :class:`SweepReport`
``sweeps.report``         :func:`status_table`, :func:`export`, :func:`summarise`
========================  ==============================================================
"""

from uavap.errors import SweepError, ValidationError
from uavap.sweeps.cases import (
    AXES,
    POINT_AXES,
    SCALAR_AXES,
    Case,
    UsersAxis,
    build_cases,
    canonical_json,
    case_id_of,
    expand_cases,
    stable_hash,
)
from uavap.sweeps.executors import configure_dask, default_workers, open_executor
from uavap.sweeps.plan import SweepPlan, plan_sweep
from uavap.sweeps.report import (
    EXPORT_COLUMNS,
    export,
    export_rows,
    stale_lines,
    status_table,
    summarise,
    summary_records,
)
from uavap.sweeps.runner import Progress, SweepReport, bar_log, run_sweep
from uavap.sweeps.spec import (
    RUN_KEYS,
    TOP_KEYS,
    USERS_KEYS,
    MethodSpec,
    SweepSpec,
    load_sweep,
    parse_sweep,
)
from uavap.sweeps.store import (
    FORMAT,
    PARAM_COLUMNS,
    SweepStore,
    decode_trajectory,
    default_store_path,
    encode_trajectory,
    store_lock,
)
from uavap.sweeps.worker import run_batch

__all__ = [
    "AXES",
    "EXPORT_COLUMNS",
    "FORMAT",
    "PARAM_COLUMNS",
    "POINT_AXES",
    "RUN_KEYS",
    "SCALAR_AXES",
    "TOP_KEYS",
    "USERS_KEYS",
    "Case",
    "MethodSpec",
    "Progress",
    "SweepError",
    "SweepPlan",
    "SweepReport",
    "SweepSpec",
    "SweepStore",
    "UsersAxis",
    "ValidationError",
    "bar_log",
    "build_cases",
    "canonical_json",
    "case_id_of",
    "configure_dask",
    "decode_trajectory",
    "default_store_path",
    "default_workers",
    "encode_trajectory",
    "expand_cases",
    "export",
    "export_rows",
    "load_sweep",
    "open_executor",
    "parse_sweep",
    "plan_sweep",
    "run_batch",
    "run_sweep",
    "stable_hash",
    "stale_lines",
    "status_table",
    "store_lock",
    "summarise",
    "summary_records",
]
