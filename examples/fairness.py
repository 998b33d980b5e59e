"""Sum-rate against max-min fairness on the default scenario (T = 24).

The paper's weighted sum-rate plan hovers over the best point x* and starves the far users;
the max-min plan tours the users so that the scarcest one gets as much as possible. The
figure shows both paths over the rate map and every user's bits as bars.

Usage: python examples/fairness.py [OUT_DIR]   (default: a new temporary folder)
"""

import sys
import tempfile
from pathlib import Path

import numpy as np

from uavap import plotting, solve
from uavap.checks import check_result, equivalent_weights
from uavap.io import load_scenario

HERE = Path(__file__).resolve().parent
out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="uavap-"))

scenario = load_scenario(HERE / "scenarios" / "default.toml")
sum_rate = solve(scenario)  # auto, the paper's objective
fair = solve(scenario.with_objective("max_min"))  # auto, max-min fairness
for label, result in (("sum-rate", sum_rate), ("max-min", fair)):
    bits = result.per_user_bits
    print(f"{label:9} throughput {result.throughput:8.4f} bit/Hz, smallest user "
          f"{bits.min():7.4f} bit/Hz, objective {result.objective:.4f} "
          f"(bound {result.upper_bound:.4f}, gap {100 * result.gap:.1f} %)")
print("max-min equivalent weights (epigraph multipliers):",
      np.round(equivalent_weights(fair), 4).tolist())
print("max-min plan passes Pontryagin with them:", check_result(fair).passed)

figure, (left, right) = plotting.new_figure(1, 2, figsize=(11.0, 4.6))
plotting.plot_trajectory([sum_rate, fair], ax=left, labels=[
    f"sum-rate (J = {sum_rate.throughput:.2f} bit/Hz)",
    f"max-min (min_k b_k = {fair.objective:.2f} bit/Hz)"])
users = np.arange(1, scenario.n_users + 1)
right.bar(users - 0.2, sum_rate.per_user_bits, width=0.4, label="sum-rate plan")
right.bar(users + 0.2, fair.per_user_bits, width=0.4, label="max-min plan")
right.set_xticks(users, [f"user {k}" for k in users])
right.set_ylabel("bits over the flight  [bit/Hz]")
right.set_title("per-user bits (unweighted)")
right.legend()
plotting.save_figure(figure, out / "fairness.png")
plotting.close(figure)
print(f"wrote {out / 'fairness.png'}")
