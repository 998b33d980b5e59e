"""Small helpers every layer may use: did-you-mean hints, JSON-ready data, quadrature rules.

Also readable amounts of bits (:func:`format_bits`, :func:`format_bit_rate`).
Also the progress bars of long work (:func:`progress_bar`, :func:`with_progress`).

This module imports nothing of uavap but :mod:`uavap.errors`, so any module may import it.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import os
import sys
import time
from collections.abc import Iterable, Iterator, Mapping
from typing import Any, Protocol

import numpy as np


class Stop(Protocol):
    """What a ``stop`` argument needs of a :class:`threading.Event`: set, the work ends early."""

    def is_set(self) -> bool:
        """Whether to stop."""
        ...


def suggestion(key: Any, choices: Iterable[str], *, listing: str = "valid") -> str:
    """The tail of an unknown-key message: ``"; did you mean 'x'?"`` or the list of choices.

    Parameters
    ----------
    key : Any
        The unknown key as given.
    choices : iterable of str
        The known keys.
    listing : str
        The word before the list when nothing is close (``"valid"``, ``"known"``, ...).
    """
    choices = list(choices)
    hint = difflib.get_close_matches(str(key), choices, n=1)
    if hint:
        return f"; did you mean {hint[0]!r}?"
    return f"; {listing}: {', '.join(choices)}"


def jsonable(value: Any) -> Any:
    """Convert numpy scalars/arrays, tuples, mappings and dataclasses into JSON-ready data.

    Non-finite floats become None (JSON has no NaN).
    """
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return jsonable(dataclasses.asdict(value))
    if value is None or isinstance(value, str):
        return value
    return str(value)


@functools.cache
def gauss_legendre(order: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes on [-1, 1] and weights of the ``order``-point Gauss-Legendre rule (read-only)."""
    nodes, weights = np.polynomial.legendre.leggauss(order)
    nodes.flags.writeable = False
    weights.flags.writeable = False
    return nodes, weights


class ReadOnlyDict(dict):
    """A dict that refuses changes after construction (JSON-serialisable, unlike a proxy)."""

    def _refuse(self, *args: Any, **kwargs: Any) -> Any:
        raise TypeError("this mapping is read-only (a Result's stats do not change)")

    __setitem__ = __delitem__ = __ior__ = _refuse
    clear = pop = popitem = setdefault = update = _refuse

    def __reduce__(self) -> Any:
        return (ReadOnlyDict, (dict(self),))


_SI_PREFIXES = ((1e15, "P"), (1e12, "T"), (1e9, "G"), (1e6, "M"), (1e3, "k"), (1.0, ""))


def format_si(value: float, unit: str, digits: int = 4) -> str:
    """``value`` with a decimal prefix (k, M, G, T) and ``unit``: ``format_si(1.23e7, "bit")``.

    ``digits`` significant digits; values below 1 keep the bare unit. Non-finite values print
    as ``"nan bit"`` / ``"inf bit"``.
    """
    value = float(value)
    if not math.isfinite(value):
        return f"{value} {unit}"
    size = abs(value)
    for factor, prefix in _SI_PREFIXES:
        # Compare the rounded mantissa, so that 999,999.9 prints as "1 Mbit", not "1e+03 kbit".
        if float(f"{size / factor:.{digits}g}") >= 1.0 or factor == 1.0:
            return f"{value / factor:.{digits}g} {prefix}{unit}"
    raise AssertionError("unreachable")  # pragma: no cover


def format_bits(value: float, digits: int = 4) -> str:
    """An amount of data with a readable prefix: ``format_bits(1.234e7) == "12.34 Mbit"``."""
    return format_si(value, "bit", digits)


def format_bit_rate(value: float, digits: int = 4) -> str:
    """A data rate with a readable prefix: ``format_bit_rate(4.5e7) == "45 Mbit/s"``."""
    return format_si(value, "bit/s", digits)


_NUMBA_IMPORTS: list[bool] = []


def numba_imports() -> bool:
    """Whether numba imports in this process (tried once, ~0.5 s the first time).

    An installed numba that does not import (numba pins the numpy versions it supports)
    gives False: the compiled kernels' callers then use their numpy versions.
    """
    if not _NUMBA_IMPORTS:
        try:
            import numba  # noqa: F401
        except Exception:  # pragma: no cover - depends on the installed versions
            _NUMBA_IMPORTS.append(False)
        else:
            _NUMBA_IMPORTS.append(True)
    return _NUMBA_IMPORTS[0]


def default_threads() -> int:
    """``UAVAP_THREADS`` if it is a positive integer, else the usable cores (at most 4).

    The parallelism of one solve: the NLP's evaluation threads, ``auto``'s seed workers.
    """
    value = os.environ.get("UAVAP_THREADS", "").strip()
    if value.isdigit() and int(value) >= 1:
        return min(int(value), 64)
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on every platform
        cores = os.cpu_count() or 1
    return max(1, min(cores, 4))


class _DelayedBar:
    """A tqdm bar made only once ``delay`` seconds have passed (see :func:`progress_bar`).

    Importing tqdm costs about 0.1 s, a tenth of a short solve: work that ends before the
    delay, or writes to no terminal, never loads it.
    """

    def __init__(self, total: int, desc: str, unit: str, delay: float) -> None:
        self.total, self.desc, self.unit, self.delay = total, desc, unit, delay
        self.started = time.monotonic()
        self.count = 0
        self.bar: Any = None
        stream = sys.stderr
        self.terminal = bool(stream is not None and getattr(stream, "isatty", bool)())

    def update(self, n: int = 1) -> None:
        self.count += n
        if self.bar is not None:
            self.bar.update(n)
        elif self.terminal and time.monotonic() - self.started >= self.delay:
            from tqdm import tqdm  # loaded only by long work on a terminal

            self.bar = tqdm(total=self.total, desc=self.desc, unit=self.unit, leave=False,
                            initial=self.count, disable=None)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()

    def __enter__(self) -> _DelayedBar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def progress_bar(total: int, desc: str, *, unit: str = "it", delay: float = 2.0) -> Any:
    """A tqdm bar on stderr for long work: shown on a terminal only, after ``delay`` seconds.

    Short runs never show it and non-terminals (pipes, logs, tests) never do; use it as a
    context manager and call ``update(n)``. The bar (and tqdm) appear at the first update
    after the delay.
    """
    return _DelayedBar(total, desc, unit, delay)


def with_progress(items: Iterable[Any], desc: str, *, unit: str = "it",
                  delay: float = 2.0) -> Iterator[Any]:
    """Iterate over ``items`` with a :func:`progress_bar` (shown only for long loops)."""
    items = list(items)
    with progress_bar(len(items), desc, unit=unit, delay=delay) as bar:
        for item in items:
            yield item
            bar.update(1)
