"""Scenario files in physical units: the keys, the conversions and the rules against mixing.

A scenario is written in one of two conventions (``Scenario.units``):

``"normalised"`` (the paper's, and every file before physical units)
    Dimensionless numbers: ``channel.noise_power`` (sigma^2) and ``users[k].power`` (P_k);
    the SNR gain is ``P_k / sigma^2``, lengths are in units of whatever the file means.
``"si"``
    Metres, seconds and m/s for positions, altitude, speed and horizon; the channel as the
    papers of the field write it: ``channel.noise_dbm`` (or ``noise_dbm_per_hz`` with
    ``bandwidth_hz``), ``channel.reference_gain_db`` (beta0, the channel power gain at
    1 m), optionally ``channel.bandwidth_hz``; ``users[k].power_dbm`` or ``power_w``. The
    SNR gain is ``g_k = P_k beta0 / sigma^2`` (linear, watts), so that
    ``SNR_k = g_k (h^2 + |s - u_k|^2)^(-alpha/2)`` with distances in metres.

Both become the same internal representation (the SNR gains, ``Scenario.snr_gains``), so
every solver is unchanged; the physical description is kept so that it round-trips through
``Scenario.to_dict`` and result files and so that reports can convert to bits
(``bits = bandwidth_hz * integral of the rate in bit/s/Hz over seconds``).

This module works on the plain data of a file (dicts); it imports nothing of the model.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from uavap.errors import MISSING, ValidationError

NORMALISED = "normalised"
SI = "si"
UNIT_SYSTEMS = (NORMALISED, SI)

#: ``[channel]`` keys of the physical convention.
PHYSICAL_CHANNEL_KEYS = ("bandwidth_hz", "noise_dbm", "noise_dbm_per_hz", "reference_gain_db")
#: ``users[k]`` keys of the physical convention.
PHYSICAL_USER_KEYS = ("power_dbm", "power_w")
_NOISE_KEYS = ("noise_power", "noise_dbm", "noise_dbm_per_hz")
_POWER_KEYS = ("power", "power_dbm", "power_w")


def dbm_to_watts(dbm: float) -> float:
    """Power in dBm to watts: ``10^((dBm - 30) / 10)`` (20 dBm = 0.1 W)."""
    return 10.0 ** ((float(dbm) - 30.0) / 10.0)


def watts_to_dbm(watts: float) -> float:
    """Power in watts to dBm: ``10 log10(W) + 30``."""
    return 10.0 * math.log10(float(watts)) + 30.0


def db_to_linear(db: float) -> float:
    """A power ratio in dB to linear: ``10^(dB / 10)`` (-60 dB = 1e-6)."""
    return 10.0 ** (float(db) / 10.0)


def noise_watts(noise_dbm: float | None, noise_dbm_per_hz: float | None,
                bandwidth_hz: float | None) -> float:
    """The noise power sigma^2 in watts from ``noise_dbm`` or ``noise_dbm_per_hz * B``."""
    if noise_dbm is not None:
        return dbm_to_watts(noise_dbm)
    if noise_dbm_per_hz is None or bandwidth_hz is None:
        raise ValueError("give noise_dbm, or noise_dbm_per_hz with bandwidth_hz")
    return dbm_to_watts(noise_dbm_per_hz) * float(bandwidth_hz)


def _given(table: Any, keys: Sequence[str]) -> list[str]:
    return [k for k in keys if isinstance(table, Mapping) and k in table]


def is_physical_data(data: Mapping[str, Any]) -> bool:
    """True when the plain data of a scenario file uses any physical-unit key."""
    if data.get("units") == SI:
        return True
    channel = data.get("channel", {})
    if _given(channel, PHYSICAL_CHANNEL_KEYS):
        return True
    users = data.get("users", [])
    if isinstance(users, Sequence) and not isinstance(users, (str, bytes)):
        return any(_given(u, PHYSICAL_USER_KEYS) for u in users)
    return False


def check_channel_table(data: Mapping[str, Any]) -> None:
    """Reject a ``[channel]`` table that gives the noise in both conventions (or twice)."""
    if not isinstance(data, Mapping):
        return
    noise = _given(data, _NOISE_KEYS)
    if len(noise) > 1:
        raise ValidationError(
            f"channel.{noise[1]}",
            f"mixes two ways of giving the noise power (channel.{noise[0]} is given too): "
            "use noise_power (normalised) or noise_dbm / noise_dbm_per_hz (physical units)",
            data[noise[1]])


def prepare_scenario_data(data: Mapping[str, Any]) -> dict[str, Any]:
    """Check the unit conventions of a scenario file's data; return it ready for the model.

    The top-level ``units`` key (optional, ``"si"`` or ``"normalised"``) must agree with the
    keys used. In physical units every user gives ``power_dbm`` or ``power_w`` (the plain
    ``power`` is the normalised P_k and is refused) and ``power_w`` becomes ``power``; in
    normalised units no physical key may appear. A quantity given twice (``noise_power`` and
    ``noise_dbm``, ``power`` and ``power_dbm``, ...) is refused with the two keys named.

    Raises
    ------
    ValidationError
        Naming the field, the rule and the value.
    """
    out = dict(data)
    declared = out.pop("units", MISSING)
    if declared is not MISSING and declared not in UNIT_SYSTEMS:
        raise ValidationError("units", f"must be one of {', '.join(map(repr, UNIT_SYSTEMS))}",
                              declared)
    channel = out.get("channel", {})
    check_channel_table(channel)
    physical_channel = _given(channel, PHYSICAL_CHANNEL_KEYS)
    users = out.get("users")
    user_list = (list(users) if isinstance(users, Sequence) and not isinstance(users, (str, bytes))
                 else [])
    for index, user in enumerate(user_list):
        power = _given(user, _POWER_KEYS)
        if len(power) > 1:
            raise ValidationError(
                f"users[{index}].{power[1]}",
                f"mixes two ways of giving the power (users[{index}].{power[0]} is given "
                "too): use power (normalised), power_dbm or power_w (physical units)",
                user[power[1]])
    physical_users = [i for i, u in enumerate(user_list) if _given(u, PHYSICAL_USER_KEYS)]
    physical = declared == SI or bool(physical_channel) or bool(physical_users)
    if declared == NORMALISED and physical:
        where = (f"channel.{physical_channel[0]}" if physical_channel
                 else f"users[{physical_users[0]}]")
        raise ValidationError("units", f"is 'normalised' but {where} is in physical units",
                              declared)
    if not physical:
        return out
    if physical_channel:
        why = f"channel.{physical_channel[0]}"
    elif physical_users:
        first = physical_users[0]
        why = f"users[{first}].{_given(user_list[first], PHYSICAL_USER_KEYS)[0]}"
    else:
        why = "units = 'si'"
    if isinstance(channel, Mapping) and "noise_power" in channel:
        raise ValidationError(
            "channel.noise_power",
            f"is the normalised sigma^2, but the file is in physical units ({why}): give "
            "channel.noise_dbm (or noise_dbm_per_hz with bandwidth_hz)", channel["noise_power"])
    prepared = []
    for index, user in enumerate(user_list):
        if not isinstance(user, Mapping):
            prepared.append(user)
            continue
        if "power" in user:
            raise ValidationError(
                f"users[{index}].power",
                f"is the normalised P_k, but the file is in physical units ({why}): give "
                f"users[{index}].power_dbm or power_w", user["power"])
        if not _given(user, PHYSICAL_USER_KEYS):
            raise ValidationError(f"users[{index}].power_dbm",
                                  f"(or power_w) is required in physical units ({why})", MISSING)
        user = dict(user)
        if "power_w" in user:
            user["power"] = user.pop("power_w")
        prepared.append(user)
    out["users"] = prepared
    out["channel"] = dict(channel) if isinstance(channel, Mapping) else channel
    if isinstance(out["channel"], Mapping):
        missing = [k for k in ("reference_gain_db",) if k not in out["channel"]]
        if not _given(out["channel"], ("noise_dbm", "noise_dbm_per_hz")):
            raise ValidationError("channel.noise_dbm",
                                  f"(or noise_dbm_per_hz with bandwidth_hz) is required in "
                                  f"physical units ({why})", MISSING)
        if missing:
            raise ValidationError("channel.reference_gain_db",
                                  f"(beta0, the channel power gain at 1 m in dB, e.g. -60) is "
                                  f"required in physical units ({why})", MISSING)
    return out


def physical_scenario_dict(out: dict[str, Any]) -> dict[str, Any]:
    """Turn the plain form of a physical-unit scenario into its file form (in place).

    Adds ``units = "si"`` first and writes each user's power as ``power_w`` unless it was
    given in dBm (``User.to_dict`` then writes ``power_dbm``).
    """
    for user in out.get("users", []):
        if "power" in user:
            items = [("power_w", v) if k == "power" else (k, v) for k, v in user.items()]
            user.clear()
            user.update(items)
    head = {"units": SI}
    head.update(out)
    return head


__all__ = [
    "NORMALISED",
    "PHYSICAL_CHANNEL_KEYS",
    "PHYSICAL_USER_KEYS",
    "SI",
    "UNIT_SYSTEMS",
    "check_channel_table",
    "db_to_linear",
    "dbm_to_watts",
    "is_physical_data",
    "noise_watts",
    "physical_scenario_dict",
    "prepare_scenario_data",
    "watts_to_dbm",
]
