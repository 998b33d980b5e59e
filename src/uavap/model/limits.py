"""Limits: the scale a scenario may have, and the sizes and memory this machine allows.

Scale (:func:`check_scale`, run by every :class:`~uavap.model.scenario.Scenario`)
    Every number of a scenario is finite, but finite is not enough: the solvers form
    products such as ``V T``, ``h^2 + |s - u|^2``, ``(P / sigma^2) h^-alpha`` and squares of
    derivatives of C, and they resolve positions to a fraction of the altitude. A scenario
    is refused, with the field, the rule and the value, unless

    * the altitude, max speed, horizon, powers and noise power lie in
      ``[MAGNITUDE_MIN, MAGNITUDE_MAX]`` = [1e-100, 1e100]; weights and demands are at most
      ``MAGNITUDE_MAX``;
    * every coordinate is within ``COORDINATE_RANGE`` = 1e10 altitudes of the origin
      (float64 then resolves positions to 2e-6 altitudes);
    * the reach ``V T`` is at most ``REACH_RANGE`` = 1e4 altitudes (C's features are
      altitude-sized; a plan across more of them cannot be resolved by the default grids);
    * the path-loss products stay finite and normal: the peak SNR
      ``(P_k / sigma^2) h^-alpha <= 1e300``, ``(P_k / sigma^2) z_max <= 1e300``,
      ``z_max^(alpha/2 + 1) <= 1e150`` and ``(P_k / sigma^2) h^2 >= 1e-150``, where
      ``z_max = h^2 + (largest distance from a user to a reachable point)^2``;
    * there are at most ``MAX_USERS`` = 100,000 users.

Sizes and memory
    :func:`memory_budget` is what one computation may allocate (the memory the machine has
    available, within the process's resource limits); :func:`check_memory` refuses an
    estimated peak above it (or above an explicit limit) with the estimate and how to
    reduce it, before anything is allocated. The methods estimate their peaks from sizes
    alone (:func:`nlp_peak_bytes`, :func:`evaluation_peak_bytes`, the DP's lattice plan).
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

try:
    import resource
except ImportError:  # pragma: no cover - not POSIX
    resource = None  # type: ignore[assignment]

from uavap.errors import ValidationError

MAGNITUDE_MIN = 1e-100
MAGNITUDE_MAX = 1e100
COORDINATE_RANGE = 1e10
REACH_RANGE = 1e4
MAX_USERS = 100_000
#: Most time intervals of a plan any method builds (``n_intervals``, ``--intervals``).
INTERVALS_LIMIT = 1_000_000
#: log10 of the largest value a product may take (finite with room to spare) and of the
#: smallest a square's operand may take (its square stays a normal float).
_LOG_FINITE = 300.0
#: Estimates below this are not checked against the machine (reading /proc costs time).
_ALWAYS_FITS = 64 * 2**20
_LOG_SQUARE = 150.0


def _magnitude(value: float, name: str, *, upper_only: bool = False) -> None:
    if upper_only:
        if abs(value) > MAGNITUDE_MAX:
            raise ValidationError(name, f"must be at most {MAGNITUDE_MAX:g} (the scale limits "
                                  "of docs/scenario-format.md)", value)
        return
    if not MAGNITUDE_MIN <= abs(value) <= MAGNITUDE_MAX:
        raise ValidationError(name, f"must be between {MAGNITUDE_MIN:g} and {MAGNITUDE_MAX:g} "
                              "(the scale limits of docs/scenario-format.md)", value)


def check_scale(scenario: Any) -> None:
    """Refuse a scenario whose numbers would overflow or defeat the solvers (module docstring).

    Raises
    ------
    ValidationError
        Naming the field, the rule (with the limit) and the value.
    """
    uav, channel = scenario.uav, scenario.channel
    if scenario.n_users > MAX_USERS:
        raise ValidationError("users", f"must hold at most {MAX_USERS:,} users",
                              scenario.n_users)
    h, speed, horizon = uav.altitude, uav.max_speed, scenario.horizon
    _magnitude(h, "uav.altitude")
    _magnitude(speed, "uav.max_speed")
    _magnitude(horizon, "horizon")
    _magnitude(channel.noise_power, "channel.noise_power")
    # Per user, vectorised (100,000 users are checked in milliseconds); the first offender
    # is named.
    powers = np.array([u.power for u in scenario.users])
    demands = np.nan_to_num(scenario.demands, nan=0.0)
    for values, name, upper_only in ((scenario.weights, "weight", True),
                                     (powers, "power", False), (demands, "demand", True)):
        bad = np.abs(values) > MAGNITUDE_MAX
        if not upper_only:
            bad |= np.abs(values) < MAGNITUDE_MIN
        if bad.any():
            index = int(np.argmax(bad))
            _magnitude(float(values[index]), f"users[{index}].{name}", upper_only=upper_only)
    far = COORDINATE_RANGE * h
    positions = scenario.user_positions
    for name, point in (("uav.start", uav.start), ("uav.end", uav.end)):
        if max(abs(point[0]), abs(point[1])) > far:
            raise ValidationError(name, f"must be within {COORDINATE_RANGE:g} altitudes "
                                  f"({far:.6g}) of the origin", list(point))
    outside = np.flatnonzero(np.abs(positions).max(axis=1) > far)
    if outside.size:
        k = int(outside[0])
        raise ValidationError(f"users[{k}].position", f"must be within {COORDINATE_RANGE:g} "
                              f"altitudes ({far:.6g}) of the origin", positions[k].tolist())
    reach = speed * horizon
    if reach > REACH_RANGE * h:
        raise ValidationError(
            "horizon", f"makes the reach max_speed * horizon = {reach:.6g} more than "
            f"{REACH_RANGE:g} altitudes ({REACH_RANGE * h:.6g}); C's features are "
            "altitude-sized and cannot be resolved over such a reach (shorten the horizon, "
            "lower max_speed or raise the altitude)", horizon)
    # The path-loss products, in logarithms (nothing here may overflow itself).
    half = channel.path_loss_exponent / 2.0
    log_gain = np.log10(scenario.snr_gains)
    start = np.asarray(uav.start, dtype=float)
    spread = float(np.max(np.hypot(*(positions - start).T))) + reach
    log_z_max = 2.0 * math.log10(math.hypot(h, spread))
    log_z_min = 2.0 * math.log10(h)
    worst = int(np.argmax(log_gain))
    if log_gain[worst] - half * log_z_min > _LOG_FINITE:
        raise ValidationError(
            f"users[{worst}].power", f"gives a peak SNR (P / noise_power) * altitude^-alpha of "
            f"1e{log_gain[worst] - half * log_z_min:.0f}, above the limit 1e{_LOG_FINITE:.0f} "
            "(lower the power, raise the noise power or the altitude)",
            scenario.users[worst].power)
    if log_gain[worst] + log_z_max > _LOG_FINITE:
        raise ValidationError(
            f"users[{worst}].power", f"times the largest squared distance (1e{log_z_max:.0f}) "
            f"exceeds 1e{_LOG_FINITE:.0f} (lower the power or raise the noise power)",
            scenario.users[worst].power)
    if (half + 1.0) * log_z_max > _LOG_SQUARE:
        largest = 2.0 * (_LOG_SQUARE / log_z_max - 1.0)
        raise ValidationError(
            "channel.path_loss_exponent", f"must be <= {largest:.4g} for this scenario's "
            f"distances (z^(alpha/2 + 1) must stay below 1e{_LOG_SQUARE:.0f} for the squared "
            f"distances z up to 1e{log_z_max:.0f})", channel.path_loss_exponent)
    weakest = int(np.argmin(log_gain))
    if log_gain[weakest] + log_z_min < -_LOG_SQUARE:
        raise ValidationError(
            f"users[{weakest}].power", f"is too small: (P / noise_power) * altitude^2 = "
            f"1e{log_gain[weakest] + log_z_min:.0f} is below 1e-{_LOG_SQUARE:.0f} (raise the "
            "power or lower the noise power)", scenario.users[weakest].power)


# --------------------------------------------------------------------------- memory


def _meminfo_available() -> int | None:
    """MemAvailable of /proc/meminfo in bytes (Linux), else None."""
    try:
        with open("/proc/meminfo", encoding="ascii") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _cgroup_limit() -> int | None:
    """The memory limit of this process's cgroup (v2 or v1) minus its usage, or None."""
    for limit_file, usage_file in (("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
                                   ("/sys/fs/cgroup/memory/memory.limit_in_bytes",
                                    "/sys/fs/cgroup/memory/memory.usage_in_bytes")):
        try:
            with open(limit_file, encoding="ascii") as handle:
                text = handle.read().strip()
            if text == "max":
                continue
            limit = int(text)
            with open(usage_file, encoding="ascii") as handle:
                usage = int(handle.read().strip())
        except (OSError, ValueError):
            continue
        if limit < 1 << 60:
            return max(0, limit - usage)
    return None


def memory_budget() -> int:
    """Bytes one computation may allocate: the available memory within the process's limits.

    The smallest of: ``MemAvailable`` (Linux), the free part of a cgroup memory limit, and
    the address-space / data-segment resource limits (``RLIMIT_AS``, ``RLIMIT_DATA``) less
    what the process already uses. ``UAVAP_MEMORY_LIMIT`` (bytes) overrides it. Without
    any of these (not Linux), the physical memory, or 4 GiB.
    """
    override = os.environ.get("UAVAP_MEMORY_LIMIT")
    if override:
        try:
            return max(0, int(float(override)))
        except ValueError:
            pass
    candidates = [v for v in (_meminfo_available(), _cgroup_limit()) if v is not None]
    try:
        used = 0
        try:
            with open("/proc/self/statm", encoding="ascii") as handle:
                used = int(handle.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
        except (OSError, ValueError, IndexError):
            pass
        for which in (resource.RLIMIT_AS, resource.RLIMIT_DATA) if resource else ():
            soft, _ = resource.getrlimit(which)
            if soft != resource.RLIM_INFINITY and soft > 0:
                candidates.append(max(0, soft - used))
    except (OSError, ValueError):  # pragma: no cover
        pass
    if not candidates:
        try:
            candidates.append(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
        except (ValueError, OSError, AttributeError):  # pragma: no cover
            candidates.append(4 * 2**30)
    return int(min(candidates))


def format_bytes(n: float) -> str:
    """``n`` bytes in binary units, for messages (``"1.5 GiB"``)."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} PiB"  # pragma: no cover


def check_memory(estimate: float, field: str, value: Any, what: str, advice: str,
                 limit: int | None = None) -> None:
    """Refuse a computation whose estimated peak memory exceeds the budget.

    Parameters
    ----------
    estimate : float
        Estimated peak in bytes (from sizes alone; nothing allocated yet).
    field, value : str, Any
        The option or field that sets the size, and its value (for the message).
    what : str
        What needs the memory (``"the NLP with 10,000,000 intervals and 5 users"``).
    advice : str
        How to reduce it (``"use fewer intervals"``).
    limit : int, optional
        An explicit limit (e.g. an option); the machine's :func:`memory_budget` applies too.

    Raises
    ------
    ValidationError
        ``field`` needs more memory than allowed; the message has the estimate, the limit
        and the advice.
    """
    if estimate <= _ALWAYS_FITS and (limit is None or estimate <= limit):
        return  # small: no need to ask the system
    budget = memory_budget()
    source = "this machine has available"
    if limit is not None and limit < budget:
        budget, source = limit, "the memory limit"
    if not math.isfinite(estimate) or estimate > budget:
        raise ValidationError(
            field, f"needs an estimated {format_bytes(estimate)} for {what}, more than "
            f"{source} ({format_bytes(budget)}); {advice}", value)


def nlp_peak_bytes(n_users: int, sizes: list[int] | tuple[int, ...], expanded: bool) -> float:
    """Estimated peak memory of the NLPs on the grids ``sizes`` (bytes, measured).

    CasADi's graph and IPOPT's (MUMPS) factors grow with N and with N K: about 24 KiB per
    interval plus 1.2 KiB per interval and user for the mapped graph, 24 KiB per interval
    and user expanded (peak RSS of full solves, K = 5 ... 2000, N = 100 ... 128,000).
    """
    per_interval = 24 * 1024 * n_users if expanded else 24 * 1024 + 1229 * n_users
    return 64 * 2**20 + float(sum(sizes)) * per_interval


def plan_peak_bytes(n_intervals: int) -> float:
    """Least memory any method needs for a plan of ``n_intervals`` (its evaluation), bytes."""
    return evaluation_peak_bytes(10.0 * n_intervals, n_intervals) + 48.0 * n_intervals


def check_intervals_size(n_intervals: Any, method: str) -> None:
    """Refuse ``n_intervals`` above :data:`INTERVALS_LIMIT` or above what memory holds."""
    if isinstance(n_intervals, bool) or not isinstance(n_intervals, (int, np.integer)):
        return
    if n_intervals > INTERVALS_LIMIT:
        raise ValidationError("n_intervals", f"must be <= {INTERVALS_LIMIT:,}", n_intervals)
    check_memory(plan_peak_bytes(int(n_intervals)), "n_intervals", n_intervals,
                 f"a plan of {int(n_intervals):,} intervals ({method})", "use fewer intervals")


def evaluation_peak_bytes(n_nodes: float, n_segments: float) -> float:
    """Estimated peak memory of the evaluator for ``n_nodes`` quadrature nodes (bytes)."""
    return 64.0 * n_nodes + 160.0 * n_segments + (1 << 20)


__all__ = [
    "COORDINATE_RANGE",
    "INTERVALS_LIMIT",
    "MAGNITUDE_MAX",
    "MAGNITUDE_MIN",
    "MAX_USERS",
    "REACH_RANGE",
    "check_intervals_size",
    "check_memory",
    "check_scale",
    "evaluation_peak_bytes",
    "format_bytes",
    "memory_budget",
    "nlp_peak_bytes",
    "plan_peak_bytes",
]
