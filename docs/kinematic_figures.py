"""Print the README's kinematic figures, with the machine that measured them:

    .venv/bin/python docs/kinematic_figures.py [--seeds 10]

- equal-mass partitioning of a-bridge for 4, 6 and 10 robots: the relative spread of the
  masses over the seeds, and whether the cost ever rose;
- the demand balance of Algorithm 1 (what the slow test
  test_kinematic.py::test_local_max_keeps_the_demand_balanced asserts as a distribution):
  max_i |D_i - mean D| (parts) of the planar a-bridge built by 10 + 10 robots with the CLI's
  defaults, per seed, with the mean and the 0.8 quantile, for both policies; and the same in
  connected order.
"""

from __future__ import annotations

import argparse

import numpy as np

import trussim
from trussim.machine import machine

N = 10


def deviations(policy: str, seeds: range, order: str = "auto") -> list[float]:
    return [trussim.build("a-bridge", assemblers=N, deliverers=N, policy=policy, order=order,
                          seed=s)["max_demand_deviation"] for s in seeds]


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
    m = machine()
    print(f"machine: {m['cpu']}, {m['cores']} cores, BLAS "
          f"{', '.join(b['core_type'] or '?' for b in m['blas'])}")
    partitions(seeds)
    for order, policy in (("auto", "local-max"), ("auto", "probabilistic"),
                          ("connected", "local-max"), ("connected", "probabilistic")):
        dev = deviations(policy, seeds, order)
        print(f"balance, order {order:9s} {policy:14s} seeds {seeds.start}-{seeds.stop - 1}: "
              f"mean {np.mean(dev):.2f}, 0.8 quantile {np.quantile(dev, 0.8):.2f}, "
              f"range {min(dev):.2f}-{max(dev):.2f}"
              f"  [{' '.join(f'{d:.2f}' for d in dev)}]")


if __name__ == "__main__":
    main()
