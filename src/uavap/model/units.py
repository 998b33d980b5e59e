"""Units of a scenario's numbers: labels, readable reports in bits, and the normalisation.

``scenario.units`` is ``"si"`` (metres, seconds, m/s, dBm; :mod:`uavap.model.physical`) or
``"normalised"`` (the paper's dimensionless numbers: lengths in units of the altitude h
once normalised, times in units of h / V). Every number uavap reports is in the scenario's
units; this module names them and converts:

- labels for figures and tables: :func:`length_label` (``"x [m]"`` or ``"x / h"``),
  :func:`time_label`, :func:`speed_label`, :func:`rate_label`, :func:`throughput_label`;
- numbers with their unit: :func:`format_length`, :func:`format_time`, :func:`format_speed`,
  :func:`format_throughput` (``"10 Gbit"`` where the channel has a bandwidth, else
  ``"9997 bit/Hz"``), :func:`format_rate`;
- bits: :func:`to_bits` (``bandwidth * bit/Hz``, or None without a bandwidth);
- :func:`normalise`: the same problem with h = V = 1 and the SNR gains
  ``g_k h^-alpha``, with the maps of plans and throughputs between the two
  (:class:`Normalisation`). Every method's answer is the same, up to the scales, in both.

The integral of a rate in bit/s/Hz over the flight is in "bit/Hz" (bit/s/Hz x s); with a
bandwidth B in Hz it is B times that many bits. In normalised units the time unit is h/V.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from uavap.model.physical import NORMALISED, SI
from uavap.model.scenario import Channel, Scenario, Uav, User
from uavap.model.trajectory import Trajectory
from uavap.util import format_bit_rate, format_bits

#: Unit of an integrated rate without a bandwidth: bit/s/Hz x s.
BIT_PER_HZ = "bit/Hz"
#: Unit of a rate (spectral efficiency).
BPS_PER_HZ = "bit/s/Hz"


def units(scenario: Scenario) -> str:
    """``"si"`` or ``"normalised"`` (the same as ``scenario.units``)."""
    return scenario.units


def is_si(scenario: Scenario) -> bool:
    """True for a scenario in physical units."""
    return scenario.units == SI


def bandwidth(scenario: Scenario) -> float | None:
    """The bandwidth B in Hz, or None (normalised, or physical without ``bandwidth_hz``)."""
    return scenario.channel.bandwidth_hz


def length_unit(scenario: Scenario) -> str:
    """``"m"`` in physical units, ``"h"`` (the altitude) in normalised units."""
    return "m" if is_si(scenario) else "h"


def time_unit(scenario: Scenario) -> str:
    """``"s"`` in physical units, ``"h/V"`` in normalised units."""
    return "s" if is_si(scenario) else "h/V"


def speed_unit(scenario: Scenario) -> str:
    """``"m/s"`` in physical units, ``"V"`` in normalised units."""
    return "m/s" if is_si(scenario) else "V"


def _label(name: str, unit: str, si: bool) -> str:
    if si:
        return f"{name} [{unit}]"
    return f"{name} / {unit}" if "/" not in unit else f"{name} / ({unit})"


def length_label(scenario: Scenario, name: str = "x") -> str:
    """Axis label of a length: ``"x [m]"`` (physical) or ``"x / h"`` (normalised)."""
    return _label(name, length_unit(scenario), is_si(scenario))


def time_label(scenario: Scenario, name: str = "t") -> str:
    """Axis label of a time: ``"t [s]"`` or ``"t / (h/V)"``."""
    return _label(name, time_unit(scenario), is_si(scenario))


def speed_label(scenario: Scenario, name: str = "speed") -> str:
    """Axis label of a speed: ``"speed [m/s]"`` or ``"speed / V"``."""
    return _label(name, speed_unit(scenario), is_si(scenario))


def rate_scale(scenario: Scenario) -> tuple[float, str]:
    """``(factor, unit)`` to draw rates in bit/s/Hz: ``(B / 1e6, "Mbit/s")`` for B = 1 MHz.

    Without a bandwidth ``(1, "bit/s/Hz")``. The prefix follows the bandwidth (rates are
    O(1) bit/s/Hz).
    """
    b = bandwidth(scenario)
    if b is None:
        return 1.0, BPS_PER_HZ
    factor, prefix = _prefix(b)
    return b / factor, f"{prefix}bit/s"


def bits_scale(scenario: Scenario, largest: float) -> tuple[float, str]:
    """``(factor, unit)`` to draw amounts of data up to ``largest`` (in bit/Hz).

    With a bandwidth, ``value * factor`` is in the returned unit (kbit, Mbit, Gbit, chosen
    for ``largest``); without, ``(1, "bit/Hz")``.
    """
    b = bandwidth(scenario)
    if b is None:
        return 1.0, BIT_PER_HZ
    factor, prefix = _prefix(abs(largest) * b)
    return b / factor, f"{prefix}bit"


def _prefix(value: float) -> tuple[float, str]:
    for factor, prefix in ((1e12, "T"), (1e9, "G"), (1e6, "M"), (1e3, "k")):
        if value >= factor:
            return factor, prefix
    return 1.0, ""


def rate_label(scenario: Scenario, name: str = "rate") -> str:
    """Axis label of a rate: ``"rate [Mbit/s]"`` with a bandwidth, else ``"rate [bit/s/Hz]"``."""
    return f"{name} [{rate_scale(scenario)[1]}]"


def throughput_label(scenario: Scenario, largest: float, name: str = "throughput") -> str:
    """Axis label of an amount of data up to ``largest`` (bit/Hz), e.g. ``"throughput [Gbit]"``."""
    return f"{name} [{bits_scale(scenario, largest)[1]}]"


def to_bits(scenario: Scenario, value: float | np.ndarray) -> float | np.ndarray | None:
    """An integrated rate (bit/Hz, the evaluator's unit) in bits, or None without bandwidth."""
    b = bandwidth(scenario)
    if b is None:
        return None
    if isinstance(value, np.ndarray):
        return value * b
    return float(value) * b


def format_throughput(scenario: Scenario, value: float, digits: int = 6) -> str:
    """``"10 Gbit"`` (with a bandwidth; 4 significant digits) or ``"9996.72 bit/Hz"``."""
    bits = to_bits(scenario, value)
    if bits is not None:
        return format_bits(bits)
    return f"{value:.{digits}g} {BIT_PER_HZ}"


def format_rate(scenario: Scenario, value: float, digits: int = 6) -> str:
    """A rate in bit/s/Hz with its unit, and in bit/s when there is a bandwidth."""
    text = f"{value:.{digits}g} {BPS_PER_HZ}"
    b = bandwidth(scenario)
    return text if b is None else f"{format_bit_rate(value * b)} ({text})"


def format_length(scenario: Scenario, value: float, digits: int = 6) -> str:
    """``"123.4 m"`` or ``"1.234 h"``."""
    return f"{value:.{digits}g} {length_unit(scenario)}"


def format_point(scenario: Scenario, point: np.ndarray | tuple[float, float],
                 digits: int = 6) -> str:
    """``"(520.9, 542.8) m"`` or ``"(1.8303, 6.3206) h"``."""
    x, y = (float(v) for v in point)
    return f"({x:.{digits}g}, {y:.{digits}g}) {length_unit(scenario)}"


def format_time(scenario: Scenario, value: float, digits: int = 6) -> str:
    """``"200 s"`` or ``"24 h/V"``."""
    return f"{value:.{digits}g} {time_unit(scenario)}"


def format_speed(scenario: Scenario, value: float, digits: int = 6) -> str:
    """``"30 m/s"`` or ``"1 V"``."""
    return f"{value:.{digits}g} {speed_unit(scenario)}"


#: How each objective kind's value is measured: an amount of data, a time, or a sum of logs.
_OBJECTIVE_QUANTITY = {"weighted_sum": "data", "max_min": "data", "capped_sum": "data",
                       "min_time": "time", "proportional_fair": "log",
                       "min_energy": "energy", "energy_efficiency": "efficiency"}


def format_objective(scenario: Scenario, value: float) -> str:
    """The value of the scenario's objective (or a bound of it) with its unit.

    An amount of data (``weighted_sum``, ``max_min``, ``capped_sum``) as
    :func:`format_throughput`, a time (``min_time``) as :func:`format_time`, and
    ``proportional_fair`` (a weighted sum of logarithms of bit/Hz) as a plain number marked
    ``"(sum of w log bit/Hz)"``, an energy (``min_energy``) in J, bits per joule
    (``energy_efficiency``: ``"374 kbit/J (0.374 bit/Hz/J)"`` with a bandwidth); another
    kind as a plain number.
    """
    quantity = _OBJECTIVE_QUANTITY.get(scenario.objective.kind)
    if quantity == "data":
        return format_throughput(scenario, value)
    if quantity == "time":
        return format_time(scenario, value)
    if quantity == "log":
        return f"{value:.6g} (sum of w log {BIT_PER_HZ})"
    if quantity == "energy":
        return f"{value:.6g} J"
    if quantity == "efficiency":
        text = f"{value:.6g} {BIT_PER_HZ}/J"
        b = bandwidth(scenario)
        return text if b is None else f"{format_bits(value * b)}/J ({text})"
    return f"{value:.6g}"


# --------------------------------------------------------------------------- normalisation


@dataclass(frozen=True)
class Normalisation:
    """A scenario and its normalised twin (h = V = 1), with the maps between them.

    Attributes
    ----------
    original : Scenario
    scenario : Scenario
        The normalised scenario: positions / h, altitude 1, speed 1, horizon T V / h,
        SNR gains ``g_k h^-alpha`` (``power = g_k h^-alpha``, ``noise_power = 1``), demands
        divided by the time scale.
    length_scale : float
        h, in the original length unit.
    time_scale : float
        h / V, in the original time unit: a throughput (bit/Hz) of the normalised problem
        times ``time_scale`` is the original's.
    """

    original: Scenario
    scenario: Scenario
    length_scale: float
    time_scale: float

    def to_normalised(self, trajectory: Trajectory) -> Trajectory:
        """A plan of the original scenario as a plan of the normalised one."""
        return Trajectory(trajectory.times / self.time_scale,
                          trajectory.waypoints / self.length_scale)

    def from_normalised(self, trajectory: Trajectory) -> Trajectory:
        """A plan of the normalised scenario as a plan of the original one."""
        return Trajectory(trajectory.times * self.time_scale,
                          trajectory.waypoints * self.length_scale)

    def throughput(self, normalised_value: float) -> float:
        """A throughput (bit/Hz) of the normalised problem in the original's units."""
        return float(normalised_value) * self.time_scale


def normalise(scenario: Scenario) -> Normalisation:
    """The same problem in the paper's normalised units (h = V = 1).

    With lengths in units of h and times in units of h / V, the rate of user k at a point is
    unchanged when its SNR gain becomes ``g_k h^-alpha``: ``g (h^2 + d^2)^(-alpha/2) =
    g h^-alpha (1 + (d/h)^2)^(-alpha/2)``. So a plan flown in both has the same rates at
    corresponding times, and the throughputs differ by the factor h / V.

    Raises
    ------
    ValueError
        When the scenario has constraints beyond the implied ones (they would need their own
        rescaling).
    """
    if scenario.constraints:
        raise ValueError("normalise() handles the implied constraints only; this scenario has "
                         + ", ".join(c.kind for c in scenario.constraints))
    if scenario.propulsion is not None:
        raise ValueError("normalise() cannot keep the propulsion model: energy needs physical "
                         "units (metres, seconds)")
    h = scenario.uav.altitude
    tau = h / scenario.uav.max_speed
    alpha = scenario.channel.path_loss_exponent
    gains = scenario.snr_gains * h ** (-alpha)
    users = tuple(
        User(position=(u.position[0] / h, u.position[1] / h), weight=u.weight, power=float(g),
             demand=None if u.demand is None else u.demand / tau)
        for u, g in zip(scenario.users, gains, strict=True))
    uav = Uav(start=(scenario.uav.start[0] / h, scenario.uav.start[1] / h),
              end=(scenario.uav.end[0] / h, scenario.uav.end[1] / h), altitude=1.0,
              max_speed=1.0)
    normalised = replace(scenario, users=users, uav=uav, horizon=scenario.horizon / tau,
                         channel=Channel(noise_power=1.0, path_loss_exponent=alpha),
                         name=f"{scenario.name} (normalised)" if scenario.name else "")
    return Normalisation(original=scenario, scenario=normalised, length_scale=h,
                         time_scale=tau)


__all__ = [
    "BIT_PER_HZ",
    "BPS_PER_HZ",
    "NORMALISED",
    "SI",
    "Normalisation",
    "bandwidth",
    "bits_scale",
    "format_length",
    "format_objective",
    "format_point",
    "format_rate",
    "format_speed",
    "format_throughput",
    "format_time",
    "is_si",
    "length_label",
    "length_unit",
    "normalise",
    "rate_label",
    "rate_scale",
    "speed_label",
    "speed_unit",
    "throughput_label",
    "time_label",
    "time_unit",
    "to_bits",
    "units",
]
