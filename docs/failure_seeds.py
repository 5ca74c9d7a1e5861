"""Random assembler failures over many seeds (kinematic world): does every build complete,
how long does the team take to re-balance, and what does a failure cost in time?

    python docs/failure_seeds.py [--structure a-bridge] [--team 4+4] [--seeds 10] [--fail 1]
"""

from __future__ import annotations

import argparse

import numpy as np

from trussim.envs.kinematic import KinematicConfig, KinematicWorld
from trussim.models.truss import load_structure


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--structure", default="a-bridge")
    ap.add_argument("--team", default="4+4")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--fail", type=int, default=1, help="assemblers failing at random")
    ap.add_argument("--spares", type=int, default=1)
    args = ap.parse_args()
    na, nd = (int(x) for x in args.team.split("+"))
    truss = load_structure(args.structure)
    rows = []
    for seed in range(args.seeds):
        cfg = dict(assemblers=na, deliverers=nd)
        plain = KinematicWorld(truss, KinematicConfig(**cfg), np.random.default_rng(seed)).run()
        hurt = KinematicWorld(truss, KinematicConfig(**cfg, fail_random=args.fail,
                                                     spares=args.spares),
                              np.random.default_rng(seed)).run().summary
        rec = [f["recovery_time"] for f in hurt["failures"]]
        print(f"seed {seed}: completed {hurt['completed']}, failures at "
              f"{[round(f['at'], 1) for f in hurt['failures']]} s, detected after "
              f"{[round(f['detected_at'] - f['at'], 2) for f in hurt['failures']]} s, "
              f"recovered in {[None if r is None else round(r, 2) for r in rec]} s, "
              f"lost {hurt['parts_lost']}, build {hurt['construction_time']:.1f} s "
              f"(without failure {plain.summary['construction_time']:.1f} s)")
        rows.append((hurt["completed"], rec, hurt["construction_time"],
                     plain.summary["construction_time"]))
    done = sum(r[0] for r in rows)
    rec = np.array([x for r in rows for x in r[1] if x is not None], dtype=float)
    extra = np.array([r[2] - r[3] for r in rows])
    print(f"{args.structure} {args.team}, {args.fail} random assembler failure(s), "
          f"{args.spares} spare(s): {done}/{len(rows)} completed; recovery time mean "
          f"{rec.mean():.2f} s, worst {rec.max():.2f} s ({rec.size} recoveries); extra "
          f"construction time mean {extra.mean():.1f} s, worst {extra.max():.1f} s")


if __name__ == "__main__":
    main()
