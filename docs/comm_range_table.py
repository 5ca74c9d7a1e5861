"""Print how the hearing range shapes a kinematic build (issue 14's table in the README):

    .venv/bin/python docs/comm_range_table.py [--ranges 3,4,5,6,7,10] [--seeds 0-9]

a-bridge, 10 assemblers + 10 deliverers, `local-max`, each range over the seeds: builds
completed, the partition's relative spread when the first coverage ends, the demand balance
(largest max_i |D_i - mean D| at a hand-over, in parts: mass units over the mean part
weight) and the construction time, as mean and 0.8 quantile (or spread). Two processes.
"""

from __future__ import annotations

import argparse
import multiprocessing

import numpy as np

from trussim.envs.kinematic import KinematicConfig, KinematicWorld
from trussim.machine import machine_line
from trussim.models.truss import load_structure


def build(job: tuple[float, int]) -> dict:
    comm_range, seed = job
    config = KinematicConfig(assemblers=10, deliverers=10, comm_range=comm_range)
    s = KinematicWorld(load_structure("a-bridge"), config, np.random.default_rng(seed)).run(
        ).summary
    return {"range": comm_range, "seed": seed, **{k: s[k] for k in (
        "completed", "relative_spread", "max_demand_deviation_parts", "construction_time",
        "coverage_time")}, "reason": s.get("reason")}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--ranges", default="3,4,5,6,7,10")
    parser.add_argument("--seeds", default="0-9", help="first-last")
    args = parser.parse_args()
    ranges = [float(r) for r in args.ranges.split(",")]
    first, last = (int(x) for x in args.seeds.split("-"))
    seeds = range(first, last + 1)
    print(machine_line())
    with multiprocessing.get_context("fork").Pool(2) as pool:
        rows = pool.map(build, [(r, s) for r in ranges for s in seeds], chunksize=1)
    print(f"a-bridge 10 + 10, local-max, seeds {first}-{last} (site 10.8 m x 8.8 m, "
          "diagonal 13.9 m)")
    print("| range (m) | completed | partition spread, mean / max | balance (parts), mean / "
          "q0.8 | construction time (s), mean / sd | first coverage (s), mean |")
    print("|---|---|---|---|---|---|")
    for r in ranges:
        mine = [x for x in rows if x["range"] == r]
        done = [x for x in mine if x["completed"]]
        spread = np.array([x["relative_spread"] for x in mine])
        dev = np.array([x["max_demand_deviation_parts"] for x in done])
        time = np.array([x["construction_time"] for x in done])
        cover = np.array([x["coverage_time"] for x in mine])
        cell = (f"{dev.mean():.2f} / {np.quantile(dev, 0.8):.2f}" if done else "-")
        tcell = (f"{time.mean():.1f} / {time.std():.1f}" if done else "-")
        print(f"| {r:g} | {len(done)}/{len(mine)} | {spread.mean():.3f} / {spread.max():.3f} "
              f"| {cell} | {tcell} | {cover.mean():.1f} |")
        for x in mine:
            if not x["completed"]:
                print(f"    seed {x['seed']}: {x['reason']}")


if __name__ == "__main__":
    main()
