"""Reconfiguration (Sec. IV-C, Fig. 9) in the kinematic world: A to M and M to A with 4 + 4
robots, the time against building the new structure from nothing, the parts reused, the
demanding masses for assembly and disassembly across the robots, and A to M with one
assembler failing mid-way. Every run is checked as the tests check one: the final structure
is the new one, every part conserved, no common slot removed, no removal cutting a part off
the ground. Prints the README's table:
    python docs/reconfig_figures.py [--seeds 10] [--pictures DIR]
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

import trussim
from trussim.controllers.construction import BuildRules, grounded_parts
from trussim.envs.kinematic import KinematicConfig, KinematicWorld
from trussim.machine import machine_line
from trussim.models.reconfig import SlotKind, reconfiguration
from trussim.models.truss import load_structure

TEAM = 4


def checked(rb, result, switched: bool = False) -> list[str]:
    """What is wrong with a finished reconfiguration (nothing, for a good one); `switched`:
    its target was given during the build (a removal may only take out what stands and the
    new structure does not hold)."""
    rules = BuildRules(rb.union, "auto", start=rb.start, removed=rb.start - rb.goal)
    index = {s.key: k for k, s in enumerate(rb.union.slots)}
    standing, wrong = set(rb.start), []
    for e in result.events:
        if e["event"] == "placed":
            standing.add(index[e["slot"]])
        elif e["event"] == "removed":
            k = index[e["slot"]]
            if (k in rb.goal) if switched else rb.kinds[k] is not SlotKind.REMOVED:
                wrong.append(f"common slot {e['slot']} removed")
            before = grounded_parts(rules, standing) - {k}
            standing.discard(k)
            if not before <= grounded_parts(rules, standing):
                wrong.append(f"removing {e['slot']} cut parts off the ground")
    if result.summary["completed"] and standing != set(rb.goal):
        wrong.append("the final structure is not the target")
    r = result.summary.get("reconfiguration", {})
    stood = r.get("standing_at_switch", len(rb.start))
    if result.summary["completed"] and (
            r["kept"] + r["moved"] + r["returned"] + result.summary["parts_lost"] < stood
            or r["kept"] + r["moved"] + r["from_depot"] != len(rb.goal)):
        wrong.append("parts not conserved")
    return wrong


def balance(trace: dict, start: float) -> dict:
    """Per frame after the first coverage: max_i |x_i - mean x| of Delta M^a, Delta M^d and
    their sum, over the build (mean over frames and worst)."""
    after = trace["t"] > start + 1e-9
    out = {}
    for key, x in (("a", trace["demand"]), ("d", trace["removal_demand"]),
                   ("ad", trace["demand"] + trace["removal_demand"])):
        dev = np.abs(x[after] - x[after].mean(axis=1, keepdims=True)).max(axis=1)
        out[f"dev_{key}_mean"], out[f"dev_{key}_max"] = float(dev.mean()), float(dev.max())
    return out


def one(job: tuple[str, str | None, int, tuple[str, ...], float | None]) -> dict:
    target, source, seed, failures, switch_at = job
    cfg = KinematicConfig(assemblers=TEAM, deliverers=TEAM, failures=tuple(
        trussim.envs.failures.parse_failure(f) for f in failures), spares=1 if failures else 0,
        switch_at=switch_at, **({} if source else {"order": "grounded"}))
    if switch_at is not None:  # (source first, from nothing; target given at switch_at)
        rb = reconfiguration(load_structure(source), load_structure(target))
        result = KinematicWorld(rb.union, cfg, np.random.default_rng(seed), switch=rb).run()
        s = result.summary
        r = s.get("reconfiguration", {})
        return {"seed": seed, "completed": s["completed"], "time": s["construction_time"],
                "wrong": checked(rb.at(frozenset()), result, switched=True), **r,
                **balance(result.trace, float(switch_at)), "lost": s["parts_lost"]}
    if source is None:
        result = KinematicWorld(load_structure(target), cfg, np.random.default_rng(seed)).run()
        return {"seed": seed, "completed": result.summary["completed"],
                "time": result.summary["construction_time"], "wrong": []}
    rb = reconfiguration(load_structure(source), load_structure(target))
    result = KinematicWorld(rb.union, cfg, np.random.default_rng(seed), rebuild=rb).run()
    s = result.summary
    return {"seed": seed, "completed": s["completed"], "time": s["construction_time"],
            "wrong": checked(rb, result), **s["reconfiguration"],
            **balance(result.trace, s["coverage_time"]),
            "lost": s["parts_lost"], "mass_dev": s["max_demand_deviation"]}


def table(name: str, rows: list[dict]) -> None:
    done = [r for r in rows if r["completed"]]
    t = np.array([r["time"] for r in done])
    line = (f"| {name} | {len(done)}/{len(rows)} | {t.mean():.1f} / {t.std():.1f} |")
    if "moved" in rows[0]:
        for key in ("kept", "moved", "returned", "from_depot"):
            x = np.array([r[key] for r in done])
            line += f" {x.mean():.1f} ({x.min()}-{x.max()}) |"
        for key in ("dev_a", "dev_d", "dev_ad"):
            m = np.array([r[f"{key}_mean"] for r in done])
            w = np.array([r[f"{key}_max"] for r in done])
            line += f" {m.mean():.2f} / {w.mean():.2f} |"
    else:
        line += " | | | |" + " | | |"
    print(line)
    for r in rows:
        if r["wrong"] or not r["completed"]:
            print(f"   seed {r['seed']}: {r['wrong'] or 'did not complete'}")


def pictures(folder: Path) -> None:
    """Fig. 9's snapshots and the demanding masses over time, for seed 0 of A to M."""
    import shutil
    import tempfile

    from trussim.render.plots import plot_run
    from trussim.render.topdown import snapshot

    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "a-to-m"
        trussim.build("m-bridge", rebuild_from="a-bridge", assemblers=TEAM, deliverers=TEAM,
                      seed=0, out=run)
        for t, name in ((0.0, "start"), (60.0, "60s"), (150.0, "150s"), (None, "end")):
            snapshot(run, folder / f"reconfig-a-to-m-{name}.png", t=t, size=(800, 600))
        plot_run(run, Path(tmp) / "plots")
        shutil.copy(Path(tmp) / "plots" / "demand.png", folder / "reconfig-demand-a-to-m.png")
        shutil.copy(Path(tmp) / "plots" / "difference.png",
                    folder / "reconfig-difference-a-to-m.png")
        switched = Path(tmp) / "switch"
        trussim.build("a-bridge", switch_to="m-bridge", switch_at=300.0, assemblers=TEAM,
                      deliverers=TEAM, seed=0, out=switched)
        for t in (299.0, 301.0):
            snapshot(switched, folder / f"reconfig-switch-{int(t)}s.png", t=t, size=(800, 600))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--pictures", type=Path, default=None)
    args = ap.parse_args()
    print(machine_line())
    seeds = range(args.seeds)
    cases = [("A to M", "m-bridge", "a-bridge", (), None),
             ("M to A", "a-bridge", "m-bridge", (), None),
             ("M from nothing", "m-bridge", None, (), None),
             ("A from nothing", "a-bridge", None, (), None),
             ("A to M, assembler 1 fails at 100 s, 1 spare", "m-bridge", "a-bridge",
              ("assembler:1@100",), None),
             ("A from nothing, M given at 300 s", "m-bridge", "a-bridge", (), 300.0)]
    print("| case | completed | time (s) mean / sd | kept | moved | returned | from depot | "
          "dev Delta M^a mean / worst | dev Delta M^d | dev sum |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    with ProcessPoolExecutor(2) as pool:
        for name, target, source, failures, switch_at in cases:
            rows = list(pool.map(one, [(target, source, s, failures, switch_at)
                                       for s in seeds]))
            table(name, rows)
    if args.pictures is not None:
        pictures(args.pictures)


if __name__ == "__main__":
    main()
