"""Print the demand balance of Algorithm 1 over seeds (the README's figures, and what the slow
test tests_kinematic.py::test_local_max_keeps_the_demand_balanced asserts as a distribution):

    .venv/bin/python docs/balance.py [--seeds 10]

For each policy: max_i |D_i - mean D| (parts) of the planar a-bridge built by 10 + 10 robots
with the CLI's defaults, per seed, with the mean and the 0.8 quantile, and the machine.
"""

from __future__ import annotations

import argparse

import numpy as np

import trussim
from trussim.machine import machine

N = 10


def deviations(policy: str, seeds: range) -> list[float]:
    return [trussim.build("a-bridge", assemblers=N, deliverers=N, policy=policy,
                          seed=s)["max_demand_deviation"] for s in seeds]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", type=int, default=10)
    seeds = range(parser.parse_args().seeds)
    m = machine()
    print(f"machine: {m['cpu']}, {m['cores']} cores, BLAS "
          f"{', '.join(b['core_type'] or '?' for b in m['blas'])}")
    for policy in ("local-max", "probabilistic"):
        dev = deviations(policy, seeds)
        print(f"{policy:14s} seeds {seeds.start}-{seeds.stop - 1}: mean {np.mean(dev):.2f}, "
              f"0.8 quantile {np.quantile(dev, 0.8):.2f}, range {min(dev):.2f}-{max(dev):.2f}"
              f"  [{' '.join(f'{d:.2f}' for d in dev)}]")


if __name__ == "__main__":
    main()
