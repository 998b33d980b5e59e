"""``auto`` with many users (issue 16: K = 1000 under 60 s; prints a table).

Not a test. Scenario: K users uniform over a 20 x 20 map (altitude 1, V = 1), the start
and end at opposite corners' thirds, T = 1.5 T_min, SNR gamma = 10, alpha = 2, random
weights in [0.1, 1] (``numpy.random.default_rng(seed)``). For each K (default 1000; ``--users``)
it runs ``solve(sc, "auto")`` in this process after a one-user warm-up (imports and CasADi
loaded) and prints the wall time, the throughput, the upper bound, the gap, the NLP's N,
the winner seed and how many seeds were screened. ``--nlp`` also times one plain
``nlp`` solve from the fly-hover start at the same N for comparison.

Run: ``.venv/bin/python benchmarks/many_users.py [--users 100 1000] [--nlp]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from uavap import solve
from uavap.model.scenario import Channel, Scenario, Uav, User


def many_users_scenario(n_users: int, seed: int = 0, width: float = 20.0) -> Scenario:
    """K random users on a ``width`` x ``width`` map, T = 1.5 T_min (module docstring)."""
    rng = np.random.default_rng([seed, n_users])
    positions = rng.uniform(0.0, width, (n_users, 2))
    weights = rng.uniform(0.1, 1.0, n_users)
    users = tuple(User(tuple(p), weight=float(w), power=10.0)
                  for p, w in zip(positions, weights, strict=True))
    start, end = (width / 3.0, 0.0), (2.0 * width / 3.0, width)
    distance = float(np.hypot(end[0] - start[0], end[1] - start[1]))
    return Scenario(users=users, channel=Channel(noise_power=1.0, path_loss_exponent=2.0),
                    uav=Uav(start, end, altitude=1.0, max_speed=1.0),
                    horizon=1.5 * distance, name=f"many{n_users}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--users", type=int, nargs="*", default=[1000])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--nlp", action="store_true", help="also time one plain nlp solve")
    args = parser.parse_args(argv)
    solve(many_users_scenario(1, args.seed), "auto")  # warm-up: imports, CasADi
    print(f"{'K':>6} {'N':>5} {'t_auto s':>9} {'throughput':>14} {'bound':>14} {'gap %':>7} "
          f"{'seeds':>5} {'screened':>8} {'winner':>14} {'t_nlp s':>8}")
    for n_users in args.users:
        sc = many_users_scenario(n_users, args.seed)
        started = time.perf_counter()
        result = solve(sc, "auto")
        wall = time.perf_counter() - started
        stats = result.stats
        screened = sum(1 for c in stats.get("candidates", []) if "screen_intervals" in c)
        t_nlp = ""
        if args.nlp:
            started = time.perf_counter()
            solve(sc, "nlp", {"n_intervals": stats["n_intervals"]})
            t_nlp = f"{time.perf_counter() - started:.1f}"
        gap = (result.upper_bound / result.objective - 1.0) * 100.0
        print(f"{n_users:>6} {stats['n_intervals']:>5} {wall:>9.1f} {result.throughput:>14.6f} "
              f"{result.upper_bound:>14.6f} {gap:>7.2f} {stats['n_seeds']:>5} {screened:>8} "
              f"{stats.get('winner')!s:>14} {t_nlp:>8}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
