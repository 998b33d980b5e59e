"""A commented scenario file to start from (``uavap new FILE``).

:func:`scenario_template` writes the paper's setting (the default scenario) as TOML with a
comment on every field: its rule and its default (read from the dataclasses, so the comments
cannot drift from the code), the optional tables (``[objective]``, ``[[constraints]]``) with
every registered kind, and how physical numbers map onto uavap's normalised units. With
five users it is the default scenario itself; ``users=K`` keeps the first K of its users
(K <= 5) or adds users spread over the square between start and end.

Units: uavap's scenarios are normalised (the paper's convention, Sec. VI): lengths in units
of the altitude h, times in units of h / V, powers as signal-to-noise ratios. Physical units
(metres, seconds, dBm, MHz) are not supported yet, so ``units="si"`` is refused with the
recipe for scaling physical numbers.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

from uavap.errors import MISSING, ValidationError
from uavap.io.atomic import atomic_write_text
from uavap.io.scenarios import default_scenario
from uavap.model.constraints import IMPLIED_CONSTRAINTS, constraint_kinds
from uavap.model.objective import _OBJECTIVES, objective_kinds
from uavap.model.scenario import Channel, Uav, User

#: The unit systems ``uavap new --units`` knows; only ``normalised`` is supported today.
UNITS = ("normalised", "si")
#: Users placed when more are asked for than the default scenario has: this box.
_BOX = ((0.5, 0.5), (7.5, 7.5))

_SI_REFUSAL = (
    "is not supported yet: physical units (metres, seconds, dBm, MHz) are a later "
    "addition; uavap's scenarios are normalised: lengths in units of the altitude h (so "
    "altitude = 1), times in units of h / V (so max_speed = 1), and power / noise_power is "
    "each user's SNR with the UAV straight above it. Write the normalised template (--units "
    "normalised) and scale your numbers as its header explains")


def _default(cls: type, name: str) -> Any:
    for item in dataclasses.fields(cls):
        if item.name == name:
            return item.default
    raise KeyError(name)  # pragma: no cover - a typo in this module


def _toml(value: Any) -> str:
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(float(value))


def _line(key: str, value: Any, comment: str, width: int = 30) -> str:
    text = f"{key} = {_toml(value)}"
    return f"{text:<{width}}# {comment}"


def _halton(index: int, base: int) -> float:
    out, f = 0.0, 1.0
    while index > 0:
        f /= base
        out += f * (index % base)
        index //= base
    return out


def _positions(count: int) -> list[tuple[float, float]]:
    """The default scenario's users, then Halton points in :data:`_BOX` (2 decimals)."""
    base = [u.position for u in default_scenario().users]
    out = list(base[:count])
    (x0, y0), (x1, y1) = _BOX
    index = 1
    while len(out) < count:
        p = (round(x0 + (x1 - x0) * _halton(index, 2), 2),
             round(y0 + (y1 - y0) * _halton(index, 3), 2))
        index += 1
        if p not in out:
            out.append(p)
    return out


def _objective_lines() -> list[str]:
    lines = ["# What is maximised; the whole table is optional (default: the paper's weighted",
             "# sum). The kinds, with their parameters:"]
    for kind in objective_kinds():
        cls = _OBJECTIVES[kind]
        first = (cls.__doc__ or kind).strip().splitlines()[0].replace("``", "")
        params = [f"{f.name} (default {f.default!r})" for f in dataclasses.fields(cls)] \
            if dataclasses.is_dataclass(cls) else []
        extra = f" Parameters: {', '.join(params)}." if params else ""
        lines.append(f"#   {kind}: {first}{extra}")
    lines += ["# [objective]", '# kind = "weighted_sum"']
    return lines


def _constraint_lines() -> list[str]:
    implied = ", ".join(c.kind for c in IMPLIED_CONSTRAINTS)
    kinds = constraint_kinds()
    listing = ", ".join(kinds) if kinds else "none registered in this version"
    return [
        f"# Constraints beyond the implied ones ({implied}: from [uav] and the horizon),",
        f"# one table each; kinds: {listing}.",
        "# [[constraints]]",
        '# kind = "..."',
    ]


def scenario_template(users: int = 5, *, name: str = "", units: str = "normalised") -> str:
    """The text of a commented scenario file (TOML) with ``users`` users.

    Parameters
    ----------
    users : int
        Number of users K >= 1: the default scenario's first K (K <= 5), then users spread
        over the square between start and end.
    name : str
        The scenario's ``name``.
    units : {"normalised", "si"}
        Only ``"normalised"`` is supported; ``"si"`` raises with the scaling recipe.

    Raises
    ------
    ValidationError
        For ``users < 1``, an unknown unit system or ``units="si"``.
    """
    if units not in UNITS:
        raise ValidationError("--units", f"must be one of {', '.join(UNITS)}", units)
    if units == "si":
        raise ValidationError("--units si", _SI_REFUSAL, MISSING)
    if isinstance(users, bool) or not isinstance(users, int) or users < 1:
        raise ValidationError("--users", "must be an integer >= 1", users)
    base = default_scenario()
    uav = base.uav
    lines = [
        f"# uavap scenario with {users} user{'s' if users != 1 else ''}, written by `uavap new`",
        "# (the paper's setting, Gangula et al. Sec. VI; the first five users are uavap's",
        "# own coordinates, which the paper does not give). Check it with `uavap validate",
        "# FILE`, solve it with `uavap solve FILE`; the format: docs/scenario-format.md.",
        "#",
        "# Units are normalised (the paper's convention): lengths in units of the altitude h,",
        "# times in units of h / V, rates in bit/s/Hz and throughput (rates integrated over",
        "# time) in bit/Hz. From physical numbers: divide lengths by h and times by h / V;",
        "# power / noise_power is a user's SNR when the UAV is straight above it",
        "# (P_k beta_0 / (sigma^2 h^alpha), beta_0 the channel gain at unit distance).",
        "# Physical units (m, s, dBm, MHz fields) are not supported yet.",
        "#",
        "# Each field: its rule, then its default; 'required' fields have none.",
        "",
        _line("name", name, 'free label (default "")'),
        _line("horizon", base.horizon,
              "T > 0 and >= |end - start| / max_speed (required)"),
        "",
        "[uav]",
        _line("start", uav.start, "ground position [x, y] at t = 0 (required)"),
        _line("end", uav.end, "ground position [x, y] at t = T (required)"),
        _line("altitude", uav.altitude,
              f"h > 0, constant (default {_default(Uav, 'altitude')!r})"),
        _line("max_speed", uav.max_speed,
              f"V > 0, the speed limit (default {_default(Uav, 'max_speed')!r})"),
        "",
        f"{'[channel]':<30}# the whole table is optional",
        _line("noise_power", base.channel.noise_power,
              f"sigma^2 > 0 (default {_default(Channel, 'noise_power')!r})"),
        _line("path_loss_exponent", base.channel.path_loss_exponent,
              f"alpha >= 2 (default {_default(Channel, 'path_loss_exponent')!r})"),
        "",
        "# One [[users]] table per user, at least one. User k's rate at the UAV's ground",
        "# position s: R_k = log2(1 + (P_k / sigma^2) (h^2 + |s - u_k|^2)^(-alpha / 2)).",
    ]
    weight, power = _default(User, "weight"), _default(User, "power")
    for k, position in enumerate(_positions(users)):
        lines += [
            "",
            "[[users]]",
            _line("position", position, f"u_{k + 1} = [x, y] (required)"),
            _line("weight", weight, f"w_k >= 0, not all zero (default {weight!r})"),
            _line("power", power, f"P_k > 0 (default {power!r})"),
        ]
        if k == 0:
            lines.append("# " + _line("demand", 10.0, "D_k > 0, data to collect in bit/Hz, "
                                       "for capped_sum, min_time (default none)", 28))
    lines += ["", *_objective_lines(), "", *_constraint_lines(), ""]
    return "\n".join(lines)


def write_template(path: str | os.PathLike[str], users: int = 5, *,
                   units: str = "normalised", overwrite: bool = False) -> Path:
    """Write :func:`scenario_template` to ``path`` (atomically); its stem is the name.

    Raises
    ------
    FileExistsError
        When ``path`` exists and ``overwrite`` is false.
    ValidationError
        As :func:`scenario_template`.
    """
    target = Path(path)
    if target.suffix.lower() != ".toml":
        raise ValidationError("FILE", "must end in .toml (the template is TOML)", str(target))
    text = scenario_template(users, name=target.stem, units=units)
    if target.exists() and not overwrite:
        raise FileExistsError(f"{target}: exists; pass --force to replace it")
    atomic_write_text(target, text)
    return target


__all__ = ["UNITS", "scenario_template", "write_template"]
