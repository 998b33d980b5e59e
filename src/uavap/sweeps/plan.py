"""Planning a run: what the store holds, what remains to solve, and how it is batched.

:func:`plan_sweep` compares a sweep with its store. :func:`work_units` groups the pairs to
solve into units (one case with its methods, or a piece of a horizon continuation chain)
and :func:`next_batch` packs units into tasks of about ``batch_seconds`` (and at most
:data:`MAX_BATCH_BYTES` of scenarios).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from uavap.sweeps.cases import Case, expand_cases
from uavap.sweeps.spec import SweepSpec
from uavap.sweeps.store import SweepStore


@dataclass
class SweepPlan:
    """What a run of the sweep on a store has to do.

    Attributes
    ----------
    cases : list of Case
    expected : dict
        ``(case_id, method) -> config_hash`` of every pair of the sweep.
    done, failed : set
        Pairs stored with the current configuration (``failed``: not a success).
    todo : list
        Pairs to solve, in case order.
    outdated : set
        Pairs stored with other method options; re-solved (replaced) by a run.
    stale : set
        Stored pairs that no longer belong to the sweep (kept unless pruned).
    damaged : int
        Stored rows whose checksum does not match (their pairs are to do: a run deletes
        and re-solves them).
    """

    cases: list[Case]
    expected: dict[tuple[str, str], str]
    done: set[tuple[str, str]]
    failed: set[tuple[str, str]]
    todo: list[tuple[str, str]]
    outdated: set[tuple[str, str]]
    stale: set[tuple[str, str]]
    damaged: int = 0


def plan_sweep(spec: SweepSpec, store: SweepStore, *, retry_failed: bool = False) -> SweepPlan:
    """Compare the sweep with the store: what is done, failed, to do, outdated or stale."""
    cases = expand_cases(spec)
    expected = {(c.case_id, m.name): m.config_hash for c in cases for m in spec.methods}
    stored = store.keys()
    done, failed, outdated = set(), set(), set()
    for key, config in expected.items():
        if key in stored:
            stored_config, success = stored[key]
            if stored_config != config:
                outdated.add(key)
            else:
                done.add(key)
                if not success:
                    failed.add(key)
    todo_set = {k for k in expected if k not in done or (retry_failed and k in failed)}
    todo = [k for k in expected if k in todo_set]
    stale = set(stored) - set(expected)
    return SweepPlan(cases, expected, done - todo_set, failed - todo_set, todo, outdated,
                     stale, len(store.damaged))


def _stored_init(key: tuple[str, str], plan: SweepPlan,
                 store: SweepStore) -> dict[str, Any] | None:
    """The stored plan of a solved, successful pair (a warm start), else None."""
    if key not in plan.done or key in plan.failed:
        return None
    stored = store.trajectory(*key)
    if stored is None:
        return None
    return {"times": stored[0].tolist(), "waypoints": stored[1].tolist()}


def work_units(spec: SweepSpec, plan: SweepPlan, store: SweepStore) -> list[dict[str, Any]]:
    """Group the pairs to solve into units (the smallest pieces of work a task holds).

    Without continuation a unit is one case with all its unsolved methods (they share the
    upper bound, computed once per process). With continuation a unit is a piece of a
    horizon chain (cases equal but for the horizon, in increasing horizon, at most
    ``chain_length`` of them), again with all unsolved methods; each continuation item
    names its chain predecessor (``prev``), and carries the predecessor's stored plan
    (``init``) when that one was solved by an earlier run, so a resumed chain starts
    exactly as an uninterrupted run would.
    """
    todo = set(plan.todo)
    continuing = any(m.continuation for m in spec.methods)
    groups: dict[str, list[Case]] = {}
    for case in plan.cases:
        groups.setdefault(case.chain_key if continuing else case.case_id, []).append(case)
    units: list[dict[str, Any]] = []
    for chain in groups.values():
        chain.sort(key=lambda c: c.scenario.horizon)
        size = spec.chain_length or len(chain)
        for start in range(0, len(chain), size):
            piece = chain[start:start + size]
            items = []
            for index, case in enumerate(piece):
                for method in spec.methods:
                    if (case.case_id, method.name) not in todo:
                        continue
                    item = {"case_id": case.case_id, "method": method.name,
                            "config_hash": method.config_hash, "scenario": case.scenario_dict,
                            "options": method.options, "continuation": method.continuation}
                    if method.continuation and index > 0:
                        prev = (piece[index - 1].case_id, method.name)
                        item["prev"] = prev[0]
                        if prev not in todo:
                            item["init"] = _stored_init(prev, plan, store)
                    items.append(item)
            if items:
                size = sum(1024 + 160 * len(it["scenario"]["users"])
                           + (0 if it.get("init") is None else 64 * len(it["init"]["times"]))
                           for it in items)
                units.append({"items": items, "cost": len(items), "bytes": size})
    return units


#: Largest task sent to a worker (its scenarios and warm starts, estimated), bytes: the
#: runner keeps two tasks per worker in flight, so this bounds its memory.
MAX_BATCH_BYTES = 32 * 2**20


def next_batch(queue: list[dict[str, Any]], per_case: float | None, target: float,
                in_flight_cap: int) -> list[dict[str, Any]]:
    """Pop units worth about ``target`` seconds (one unit while the cost is unknown)."""
    if per_case is None or per_case <= 0:
        return [queue.pop()]
    remaining = sum(u["cost"] for u in queue) * per_case
    budget = min(target, max(per_case, remaining / max(1, in_flight_cap)))
    batch = [queue.pop()]
    cost = batch[0]["cost"] * per_case
    size = batch[0].get("bytes", 0)
    while (queue and cost + queue[-1]["cost"] * per_case <= budget
           and size + queue[-1].get("bytes", 0) <= MAX_BATCH_BYTES):
        unit = queue.pop()
        batch.append(unit)
        cost += unit["cost"] * per_case
        size += unit.get("bytes", 0)
    return batch
