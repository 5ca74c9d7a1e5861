"""Print the README's kinematic figures, with the machine that measured them:

    .venv/bin/python docs/kinematic_figures.py [--seeds 10]

- equal-mass partitioning of a-bridge for 4, 6 and 10 robots: the relative spread of the
  masses over the seeds, and whether the cost ever rose;
- the demand balance of Algorithm 1 (what the slow test
  test_kinematic.py::test_local_max_keeps_the_demand_balanced asserts as a distribution):
  the largest max_i |D_i - mean D| at a hand-over of the planar a-bridge built by 10 + 10
  robots with the CLI's defaults, per seed, with the mean and the 0.8 quantile, for both
  policies, in mass units (D_i of Sec. II-B), in parts (mass over the mean part weight, as
  Theorems 1 and 2 count balls) and in parts counted; and the same in connected order;
- the bounds of Theorem 1, sqrt(2 (m/n) ln n), and Theorem 2, ln ln n / ln 2, for m = 156
  parts into n = 10 assemblers (natural logarithms).
"""

from __future__ import annotations

import argparse

import numpy as np

import trussim
from trussim.machine import machine_line

N = 10


KEYS = ("max_demand_deviation", "max_demand_deviation_parts",
        "max_demand_deviation_part_counts")


def deviations(policy: str, seeds: range, order: str = "auto") -> dict[str, list[float]]:
    runs = [trussim.build("a-bridge", assemblers=N, deliverers=N, policy=policy, order=order,
                          seed=s) for s in seeds]
    return {k: [r[k] for r in runs] for k in KEYS}


def partitions(seeds: range) -> None:
    for robots in (4, 6, 10):
        runs = [trussim.partition("a-bridge", robots=robots, seed=s) for s in seeds]
        spread = [r["relative_spread"] for r in runs]
        rise = max(max(np.diff(r["cost_history"]), default=0.0) for r in runs)
        print(f"partition a-bridge, {robots:2d} robots, seeds {seeds.start}-{seeds.stop - 1}: "
              f"relative spread {min(spread):.3f}-{max(spread):.3f}, settled "
              f"{sum(r['settled'] for r in runs)}/{len(runs)}, largest cost step {rise:+.1e}")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", type=int, default=10)
    seeds = range(parser.parse_args().seeds)
    print(machine_line())
    partitions(seeds)
    m_parts = 156  # the a-bridge's parts
    print(f"Theorem 1 bound (probabilistic): sqrt(2 m/n ln n) = "
          f"{np.sqrt(2 * m_parts / N * np.log(N)):.2f} parts; Theorem 2 bound (local-max): "
          f"ln ln n / ln 2 = {np.log(np.log(N)) / np.log(2):.2f} parts (m = {m_parts}, "
          f"n = {N})")
    for order, policy in (("auto", "local-max"), ("auto", "probabilistic"),
                          ("grounded", "local-max"), ("grounded", "probabilistic")):
        dev = deviations(policy, seeds, order)
        for key, unit in zip(KEYS, ("mass units", "parts", "parts counted"), strict=True):
            d = dev[key]
            print(f"balance, order {order:9s} {policy:14s} seeds {seeds.start}-"
                  f"{seeds.stop - 1}, {unit:13s}: mean {np.mean(d):.2f}, 0.8 quantile "
                  f"{np.quantile(d, 0.8):.2f}, range {min(d):.2f}-{max(d):.2f}"
                  f"  [{' '.join(f'{x:.2f}' for x in d)}]")


if __name__ == "__main__":
    main()
