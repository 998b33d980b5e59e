"""The relaxed lattice's passes on threads and its compiled filter (analysis/cellpasses.py,
analysis/cellkernel.py): the same values as one thread and numpy, errors and stops."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from uavap.analysis import cellkernel, cellpasses
from uavap.analysis.cellgrid import _stencil_widths, _Window
from uavap.analysis.cellpasses import OutOfTime, backward_pool, dp_passes


def _problem(n_steps: int = 12, size: int = 30, seed: int = 0, ratio: float = 3.0):
    """Windows drifting across the plane and random rewards (-inf outside the masks)."""
    rng = np.random.default_rng(seed)
    windows, rewards = [], []
    for j in range(n_steps + 1):
        mask = rng.uniform(size=(size, size - 3)) < 0.8
        windows.append(_Window(j - 4, 2 * j - 9, mask))
        values = rng.normal(size=mask.shape)
        rewards.append(np.where(mask, values, -np.inf))
    return rewards, windows, _stencil_widths(ratio)


@pytest.mark.parametrize("compiled", [False, True])
def test_two_threads_and_the_kernel_give_the_one_thread_values(compiled):
    if compiled and not cellkernel.available():
        pytest.skip("numba is not installed")
    rewards, windows, rows = _problem()
    value, through = dp_passes(rewards, windows, rows, deadline=math.inf)
    value2, through2 = dp_passes(rewards, windows, rows, deadline=math.inf,
                                 pool=backward_pool(), compiled=compiled)
    assert value == value2
    for a, b in zip(through, through2, strict=True):
        np.testing.assert_array_equal(a, b)
    # The through-values' best is the DP's value (the best path passes every step).
    assert all(np.max(t) == pytest.approx(value, rel=1e-12) for t in through)


def test_a_nan_reward_spreads_as_with_numpy_even_when_compiled():
    """The kernel's comparisons would drop a NaN: with one, the numpy filter runs."""
    if not cellkernel.available():
        pytest.skip("numba is not installed")
    rewards, windows, rows = _problem(seed=3)
    rewards[5] = rewards[5].copy()
    rewards[5][3, 4] = np.nan
    value, through = dp_passes(rewards, windows, rows, deadline=math.inf)
    value2, through2 = dp_passes(rewards, windows, rows, deadline=math.inf, compiled=True)
    assert math.isnan(value) and math.isnan(value2)
    for a, b in zip(through, through2, strict=True):
        np.testing.assert_array_equal(a, b)


def test_an_error_in_the_backward_pass_is_raised_and_stops_the_forward_pass(monkeypatch):
    rewards, windows, rows = _problem(n_steps=400, size=40)
    original = cellpasses._transfer
    forward_calls = []

    def failing(values, src, dst, rows_, pad):
        if threading.current_thread() is not threading.main_thread():
            raise MemoryError("backward pass")
        forward_calls.append(1)
        time.sleep(0.001)
        return original(values, src, dst, rows_, pad)

    monkeypatch.setattr(cellpasses, "_transfer", failing)
    with pytest.raises(MemoryError, match="backward pass"):
        dp_passes(rewards, windows, rows, deadline=math.inf, pool=backward_pool())
    assert len(forward_calls) < 100  # stopped early, not after all 400 steps


def test_the_deadline_keeps_the_forward_value_only_once_that_pass_ended(monkeypatch):
    rewards, windows, rows = _problem(n_steps=64)
    value, _ = dp_passes(rewards, windows, rows, deadline=math.inf)
    with pytest.raises(OutOfTime) as cut:
        dp_passes(rewards, windows, rows, deadline=time.perf_counter() - 1.0,
                  pool=backward_pool())
    assert cut.value.value is None  # nothing ended
    stop = threading.Event()
    original = cellpasses._transfer

    def stopping_backward(values, src, dst, rows_, pad):
        # The backward pass (on its thread) waits for the forward one to end, then stops.
        if threading.current_thread() is not threading.main_thread():
            while not stop.is_set():
                time.sleep(0.001)
        return original(values, src, dst, rows_, pad)

    monkeypatch.setattr(cellpasses, "_transfer", stopping_backward)
    done = threading.Timer(0.3, stop.set)
    done.start()
    with pytest.raises(OutOfTime) as late:
        dp_passes(rewards, windows, rows, deadline=math.inf, stop=stop,
                  pool=backward_pool())
    done.cancel()
    assert late.value.value == value


def test_the_kernel_is_wanted_only_when_loaded_or_worth_its_load(monkeypatch):
    monkeypatch.setattr(cellkernel, "_compiled", {})
    assert not cellkernel.wanted(None)
    assert not cellkernel.wanted(cellkernel.LOAD_WORTH_S / 2)
    assert cellkernel.wanted(cellkernel.LOAD_WORTH_S) == cellkernel.available()
    monkeypatch.setattr(cellkernel, "AVAILABLE", False)
    monkeypatch.setattr(cellkernel, "_compiled", dict.fromkeys(cellkernel._KERNELS))
    assert not cellkernel.wanted(100.0)  # switched off, even once loaded
