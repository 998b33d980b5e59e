"""A commented scenario file to start from (``uavap new FILE``).

:func:`scenario_template` writes the paper's setting (the default scenario) as TOML with a
comment on every field: its rule and its default (read from the dataclasses, so the comments
cannot drift from the code), the optional tables (``[objective]``, ``[[constraints]]``) with
every registered kind, and how physical numbers map onto uavap's normalised units. With
five users it is the default scenario itself; ``users=K`` keeps the first K of its users
(K <= 5) or adds users spread over the square between start and end.

Units: ``units="normalised"`` (the paper's convention, Sec. VI): lengths in units of the
altitude h, times in units of h / V, powers as signal-to-noise ratios; ``units="si"``: the
field's units (metres, seconds, m/s, dBm, dB, Hz) on an urban cell of 1 km x 1 km
(H = 100 m, V = 30 m/s, 20 dBm, -110 dBm, -60 dB at 1 m, 1 MHz, T = 200 s), see
docs/units.md. Either file documents the other convention's fields as comments.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

from uavap.errors import ValidationError
from uavap.io.atomic import atomic_write_text
from uavap.io.scenarios import default_scenario
from uavap.model.constraints import IMPLIED_CONSTRAINTS, constraint_kinds
from uavap.model.objective import _OBJECTIVES, objective_kinds
from uavap.model.scenario import Channel, Uav, User

#: The unit systems ``uavap new --units`` writes.
UNITS = ("normalised", "si")
#: The SI template's cell: side [m], altitude [m], speed [m/s], horizon [s].
_SI_SIDE, _SI_ALTITUDE, _SI_SPEED, _SI_HORIZON = 1000.0, 100.0, 30.0, 200.0
#: Users placed when more are asked for than the default scenario has: this box.
_BOX = ((0.5, 0.5), (7.5, 7.5))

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
        '# kind = "no_fly_zone"                            # the track never enters it',
        "# circle = { center = [4.0, 4.0], radius = 1.0 }  # or polygon = [[x, y], ...]",
        "# [[constraints]]",
        '# kind = "area"                                   # the track stays inside',
        "# box = [[-1.0, -1.0], [9.0, 9.0]]                # or polygon = [[x, y], ...]",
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
        The paper's normalised units, or the field's physical units (module docstring).

    Raises
    ------
    ValidationError
        For ``users < 1`` or an unknown unit system.
    """
    if units not in UNITS:
        raise ValidationError("--units", f"must be one of {', '.join(UNITS)}", units)
    if isinstance(users, bool) or not isinstance(users, int) or users < 1:
        raise ValidationError("--users", "must be an integer >= 1", users)
    if units == "si":
        return _si_template(users, name)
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
        "# Physical units (m, s, dBm, MHz): `uavap new FILE --units si`, docs/units.md.",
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
        '# propulsion = { model = "rotary_wing" }  # energy model, physical units only '
        "(see docs/scenario-format.md) (default none)",
        "",
        f"{'[channel]':<30}# the whole table is optional",
        _line("noise_power", base.channel.noise_power,
              f"sigma^2 > 0 (default {_default(Channel, 'noise_power')!r})"),
        _line("path_loss_exponent", base.channel.path_loss_exponent,
              f"alpha >= 2 (default {_default(Channel, 'path_loss_exponent')!r})"),
        *_physical_channel_lines(commented=True),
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
            lines += _physical_power_lines(commented=True)
    lines += ["", *_objective_lines(), "", *_constraint_lines(), ""]
    return "\n".join(lines)


def _physical_channel_lines(*, commented: bool) -> list[str]:
    """The [channel] fields of physical units (commented out in the normalised template)."""
    mark = "# " if commented else ""
    head = ["# Physical units instead of noise_power (docs/units.md):"] if commented else []
    return [
        *head,
        mark + _line("bandwidth_hz", 1.0e6, "B > 0 [Hz]; reports in bits (default none)", 28),
        mark + _line("noise_dbm", -110.0, "sigma^2 over the band [dBm] (default none)", 28),
        "# " + _line("noise_dbm_per_hz", -170.0, "or the noise density [dBm/Hz], with the "
                     "bandwidth (default none)", 28),
        mark + _line("reference_gain_db", -60.0, "beta_0, the channel power gain at 1 m [dB] "
                     "(default none)", 28),
    ]


def _physical_power_lines(*, commented: bool) -> list[str]:
    """The user power fields of physical units."""
    mark = "# " if commented else ""
    return [
        mark + _line("power_dbm", 20.0, "P_k [dBm], physical units only (default none)", 28),
        "# " + _line("power_w", 0.1, "or P_k [W] (default none)", 28),
    ]


def _si_template(users: int, name: str) -> str:
    """The physical-units template: an urban cell of 1 km x 1 km (module docstring)."""
    weight = _default(User, "weight")
    side = _SI_SIDE
    positions = [(round(side * (0.1 + 0.8 * _halton(k + 1, 2)), 1),
                  round(side * (0.1 + 0.8 * _halton(k + 1, 3)), 1)) for k in range(users)]
    lines = [
        f"# uavap scenario in physical units with {users} user{'s' if users != 1 else ''}, "
        "written by `uavap new --units si`:",
        f"# a UAV access point at H = {_SI_ALTITUDE:g} m flying at most {_SI_SPEED:g} m/s "
        f"over a {side / 1000:g} km x {side / 1000:g} km cell,",
        "# users transmitting 20 dBm, noise -110 dBm over 1 MHz, beta_0 = -60 dB at 1 m. The",
        "# SNR gain of user k is P_k beta_0 / sigma^2; throughput is reported in bits.",
        "# Check it with `uavap validate FILE`, solve it with `uavap solve FILE`; the format:",
        "# docs/scenario-format.md and docs/units.md.",
        "#",
        "# Each field: its rule, then its default; 'required' fields have none.",
        "",
        _line("units", "si", 'physical units: m, s, m/s, dBm, dB, Hz (default "normalised")'),
        _line("name", name, 'free label (default "")'),
        _line("horizon", _SI_HORIZON, "T [s] > 0 and >= |end - start| / max_speed (required)"),
        "",
        "[uav]",
        _line("start", (0.0, 0.0), "ground position [x, y] [m] at t = 0 (required)"),
        _line("end", (side, side), "ground position [x, y] [m] at t = T (required)"),
        _line("altitude", _SI_ALTITUDE,
              f"h [m] > 0, constant (default {_default(Uav, 'altitude')!r})"),
        _line("max_speed", _SI_SPEED,
              f"V [m/s] > 0, the speed limit (default {_default(Uav, 'max_speed')!r})"),
        '# propulsion = { model = "rotary_wing" }  # rotary-wing energy model, Table I '
        "defaults, see docs/scenario-format.md (default none)",
        "",
        "[channel]",
        *_physical_channel_lines(commented=False),
        _line("path_loss_exponent", 2.0,
              f"alpha >= 2 (default {_default(Channel, 'path_loss_exponent')!r})"),
        "# " + _line("noise_power", 1.0, "sigma^2 of normalised files only (default "
                     f"{_default(Channel, 'noise_power')!r})", 28),
        "",
        "# One [[users]] table per user, at least one.",
    ]
    for k, position in enumerate(positions):
        lines += [
            "",
            "[[users]]",
            _line("position", position, f"u_{k + 1} = [x, y] [m] (required)"),
            _line("weight", weight, f"w_k >= 0, not all zero (default {weight!r})"),
            *_physical_power_lines(commented=False),
        ]
        if k == 0:
            lines += [
                "# " + _line("power", 1.0, "P_k of normalised files only (default "
                             f"{_default(User, 'power')!r})", 28),
                "# " + _line("demand", 1000.0, "D_k > 0, data to collect in bit/Hz (bits / "
                             "bandwidth), for capped_sum, min_time (default none)", 28),
            ]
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
