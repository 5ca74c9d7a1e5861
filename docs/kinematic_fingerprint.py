"""Fingerprints of kinematic builds, to hold a speed-up to "bit for bit": the summary and a hash
of the events and of every trace.npz array of each Fig. 4 build (brains shared by team size,
as in a sweep), of two builds with failures, and of builds the sweep has none of: one in order,
a reconfiguration, a new target mid-build, one by the travel-weighing policy and one
whose assemblies outlast a deliverer's patience.

    .venv/bin/python docs/kinematic_fingerprint.py OUT.json [--seeds 0,1]
    .venv/bin/python docs/kinematic_fingerprint.py --compare BEFORE.json AFTER.json

Run it on the code before a change and after, on the same machine, and compare.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time
from pathlib import Path

import numpy as np

from trussim.envs.failures import parse_failure
from trussim.envs.kinematic import KinematicConfig, KinematicWorld
from trussim.envs.sweep import fig4_grid
from trussim.models.reconfig import reconfiguration
from trussim.models.truss import load_structure

FAILURES = ((4, 4, 20.0, ("assembler:1@230", "assembler:2@400", "deliverer:0@200")),
            (10, 10, 5.0, ("assembler:3@100",)))


def _print(r) -> list[str]:
    h = hashlib.sha256()
    for k in sorted(r.trace):
        h.update(k.encode())
        h.update(np.ascontiguousarray(r.trace[k]).tobytes())
    h.update(json.dumps(r.events, sort_keys=True, default=str).encode())
    return [json.dumps(r.summary, sort_keys=True, default=str), h.hexdigest()]


def others(seed: int) -> dict[str, list[str]]:
    """Construction in order, A to M, A then M from 300 s, local-travel (4 + 4), and 2 + 8
    with T_a = 150 s."""
    rng = np.random.default_rng
    team = {"assemblers": 4, "deliverers": 4}
    a, m = load_structure("a-bridge"), load_structure("m-bridge")
    rb = reconfiguration(a, m)
    worlds = {
        "ordered": KinematicWorld(a, KinematicConfig(**team, order="connected"), rng(seed)),
        "a-to-m": KinematicWorld(rb.union, KinematicConfig(**team), rng(seed), rebuild=rb),
        "switch": KinematicWorld(rb.union, KinematicConfig(**team, switch_at=300.0),
                                 rng(seed), switch=rb),
        "local-travel": KinematicWorld(a, KinematicConfig(**team, policy="local-travel",
                                                          assembly_time=5.0), rng(seed)),
        # (assemblies longer than a deliverer's patience)
        "patience": KinematicWorld(a, KinematicConfig(assemblers=2, deliverers=8,
                                                      assembly_time=150.0), rng(seed)),
    }
    return {f"{seed}-{name}": _print(w.run()) for name, w in worlds.items()}


def fingerprints(seeds: list[int]) -> dict[str, list[str]]:
    truss = load_structure("a-bridge")
    cases = [(na, nd, ta, ()) for na, nd, ta in fig4_grid()] + list(FAILURES)
    out = {}
    for seed in seeds:
        brain, team = None, None
        for na, nd, ta, fails in cases:
            if na != team:
                brain, team = None, na
            kw = {"assemblers": na, "deliverers": nd, "assembly_time": ta}
            if fails:
                kw.update(spares=1, failures=tuple(parse_failure(f) for f in fails))
            world = KinematicWorld(truss, KinematicConfig(**kw), np.random.default_rng(seed),
                                   coverage=brain)
            out[f"{seed}-{na}-{nd}-{ta}-{len(fails)}"] = _print(world.run())
            brain = world.coverage
        out.update(others(seed))
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("out", nargs="?")
    parser.add_argument("--seeds", default="0")
    parser.add_argument("--compare", nargs=2, metavar=("BEFORE", "AFTER"))
    args = parser.parse_args()
    if args.compare:
        a, b = (json.loads(Path(f).read_text(encoding="utf-8")) for f in args.compare)
        bad = [k for k in a if a[k] != b.get(k)]
        print(f"{len(a) - len(bad)}/{len(a)} identical" + (f"; differ: {bad}" if bad else ""))
        raise SystemExit(1 if bad or a.keys() != b.keys() else 0)
    if not args.out:
        parser.error("give OUT.json, or --compare BEFORE AFTER")
    t = time.perf_counter()
    prints = fingerprints([int(s) for s in args.seeds.split(",")])
    Path(args.out).write_text(json.dumps(prints, indent=0), encoding="utf-8")
    print(f"{len(prints)} builds in {time.perf_counter() - t:.1f} s -> {args.out}")


if __name__ == "__main__":
    main()
