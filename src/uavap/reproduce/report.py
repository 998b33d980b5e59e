"""What a reproduction did: its stages with their wall times, the files, the summary."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class Stage:
    """One stage of the run and its wall time in seconds."""

    name: str
    seconds: float
    detail: str = ""


@dataclass
class Reproduction:
    """What :func:`uavap.reproduce.reproduce` did.

    Attributes
    ----------
    out_dir : Path
        The output folder.
    files : list of Path
        Every file written, in order.
    summary : dict
        The content of ``summary.json``.
    stages : list of Stage
        Wall time per stage.
    """

    out_dir: Path
    files: list[Path] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)
    stages: list[Stage] = field(default_factory=list)

    @property
    def seconds(self) -> float:
        """Total wall time."""
        return float(sum(s.seconds for s in self.stages))

    @property
    def passed(self) -> bool:
        """Every auto result succeeded and passed its checks (also the Prop. 3 verdict)."""
        rows = self.summary.get("horizons", [])
        ok = all(row["methods"]["auto"]["success"] and row["methods"]["auto"]["checks_passed"]
                 for row in rows)
        return bool(ok and self.summary.get("prop3", {}).get("auto", {}).get("bounded", False))


class _Progress:
    """Prints one line per stage with its wall time (and optional sub-lines)."""

    def __init__(self, report: Reproduction, log: Callable[[str], None] | None, total: int):
        self.report = report
        self.log = log
        self.total = total
        self.index = 0

    def say(self, text: str) -> None:
        if self.log is not None:
            self.log(text)

    @contextmanager
    def stage(self, name: str, what: str) -> Iterator[list[str]]:
        self.index += 1
        detail: list[str] = []
        started = time.perf_counter()
        yield detail
        seconds = time.perf_counter() - started
        self.report.stages.append(Stage(name, seconds, "; ".join(detail)))
        extra = f" ({'; '.join(detail)})" if detail else ""
        self.say(f"[{self.index}/{self.total}] {name:<10} {what}{extra}: {seconds:.1f} s")
