"""The progress bar of long work: tqdm only on a terminal and only after its delay."""

from __future__ import annotations

import io
import sys

from uavap.util import progress_bar


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_no_bar_before_the_delay_or_off_a_terminal(monkeypatch):
    monkeypatch.setattr(sys, "stderr", _Terminal())
    with progress_bar(10, "work", delay=3600.0) as bar:
        bar.update(5)
        assert bar.bar is None  # the delay has not passed: tqdm never made
    monkeypatch.setattr(sys, "stderr", io.StringIO())  # a pipe or a log
    with progress_bar(10, "work", delay=0.0) as bar:
        bar.update(5)
        assert bar.bar is None and bar.count == 5


def test_a_bar_on_a_terminal_after_the_delay_keeps_the_count(monkeypatch):
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    with progress_bar(10, "work", unit="case", delay=0.0) as bar:
        bar.update(3)  # the bar starts here, at 3 of 10
        bar.update(2)
        assert bar.bar is not None and bar.bar.n == 5 and bar.bar.total == 10
    assert "work" in terminal.getvalue()
