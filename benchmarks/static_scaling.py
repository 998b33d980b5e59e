"""Scaling of ``static_optimum`` with the number of users K.

Users uniform in a 50 x 50 square, altitude 1, weights uniform in [0, 1), alpha = 2.
Prints K, the best-of-``REPEATS`` wall time, the number of local maxima found and C*.
Run: ``.venv/bin/python benchmarks/static_scaling.py`` (a benchmark, not a timed test).
"""

from __future__ import annotations

import time

import numpy as np

from uavap.analysis.static import static_optimum
from uavap.model.scenario import Scenario, Uav, User

SIZES = (10, 100, 1000, 10000)
REPEATS = 3
SIDE = 50.0


def random_scenario(n_users: int, seed: int = 0) -> Scenario:
    """K users uniform in the square, random weights, UAV at altitude 1."""
    rng = np.random.default_rng(seed)
    positions = rng.uniform(0.0, SIDE, size=(n_users, 2))
    weights = rng.uniform(0.0, 1.0, size=n_users)
    users = tuple(
        User((float(x), float(y)), float(w)) for (x, y), w in zip(positions, weights, strict=True)
    )
    uav = Uav((0.0, 0.0), (SIDE, SIDE), altitude=1.0, max_speed=1.0)
    return Scenario(users, uav=uav, horizon=2.0 * SIDE, name=f"uniform-{n_users}")


def main() -> None:
    print(f"{'K':>6}  {'time [s]':>9}  {'local maxima':>12}  {'C*':>12}")
    for n_users in SIZES:
        scenario = random_scenario(n_users)
        best = float("inf")
        for _ in range(REPEATS if n_users < 10000 else 1):
            started = time.perf_counter()
            optimum = static_optimum(scenario)
            best = min(best, time.perf_counter() - started)
        n_max = len(optimum.local_maxima)
        print(f"{n_users:>6}  {best:>9.3f}  {n_max:>12}  {optimum.value:>12.6f}")


if __name__ == "__main__":
    main()
