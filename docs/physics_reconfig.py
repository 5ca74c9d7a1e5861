"""Physics reconfigurations, run and checked: the README's table for issue 18.

    python docs/physics_reconfig.py --from RUN_DIR --to m-bridge-3d --seeds 0 1 2 --root DIR
        [--fail assembler:1@150] [--workers 2]

Each seed is `trussim build --from RUN_DIR --to STRUCTURE --world physics` (4 + 4) into
DIR/<name>-s<seed>; a run folder already there is checked, not run again. Every run is
checked against the design, not another build: every slot of the target holds a part of its
type within the placement gate (5 mm, 3 degrees) of its designed pose, and no other slot; no
part lost or made; no slot both structures hold was emptied; no removal moved a standing part
more than 1 mm (measured on awake parts).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from trussim.machine import machine
from trussim.models.reconfig import SlotKind
from trussim.render.runs import open_run


def run_one(source: str, target: str, seed: int, folder: Path, fail: list[str]) -> Path:
    if (folder / "summary.json").exists():
        return folder
    cmd = [sys.executable, "-m", "trussim.cli", "build", "--from", source, "--to", target,
           "--world", "physics", "--assemblers", "4", "--deliverers", "4", "--seed", str(seed),
           "--max-time", "6000", "--out", str(folder), "--quiet"]
    for f in fail:
        cmd += ["--fail", f]
    subprocess.run(cmd, check=False)
    return folder


def check(folder: Path) -> dict:
    """What the run did, and each check's verdict."""
    run = open_run(folder)
    s, rb = run.summary, run.reconfiguration
    r = s.get("reconfiguration") or {}
    pose = json.loads((folder / "final_pose.json").read_text())
    goal_keys = {rb.union.slots[k].key for k in rb.goal}
    in_gate = all(e["placed"] and e["position_error_m"] <= 0.005 and e["angle_error_deg"] <= 3.0
                  for e in pose.values())
    kept = {rb.union.slots[k].key for k in rb.mask(SlotKind.KEPT).nonzero()[0]}
    removed = [e["slot"] for e in run.events() if e["event"] == "removed"]
    stood = len(rb.start)
    lost = s.get("parts_lost", 0)
    # (every part that stood is kept, moved or back in the depot, or was lost with a robot;
    # every slot of the target holds exactly one part, kept, moved or from the depot)
    conserved = (r.get("kept", -1) + r.get("moved", 0) + r.get("returned", 0) + lost == stood
                 and r.get("kept", 0) + r.get("moved", 0) + r.get("from_depot", 0)
                 == len(rb.goal))
    return {"run": folder.name, "completed": bool(s.get("completed")),
            "reason": s.get("reason"), "time_s": s.get("construction_time"),
            "slots_ok": in_gate and set(pose) == goal_keys,
            "max_position_error_mm": s.get("max_position_error_mm"),
            "max_angle_error_deg": s.get("max_angle_error_deg"),
            "conserved": conserved, "common_slot_removed": bool(kept & set(removed)),
            "removals": r.get("removals"), "max_drift_mm": r.get("max_removal_drift_mm"),
            "over_1mm": r.get("removals_over_drift_limit"),
            "asleep_at_check": r.get("asleep_at_drift_check"),
            "kept": r.get("kept"), "moved": r.get("moved"), "returned": r.get("returned"),
            "from_depot": r.get("from_depot"), "lost": s.get("parts_lost"),
            "failures": [f["robot"] + "@" + str(f["at"]) for f in s.get("failures") or []],
            "wall_s": json.loads((folder / "timing.json").read_text()).get("wall_s")}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--from", dest="source", required=True)
    ap.add_argument("--to", dest="target", required=True)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--root", type=Path, required=True)
    ap.add_argument("--fail", action="append", default=[])
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    name = Path(args.target).stem + ("-fail" if args.fail else "")
    folders = [args.root / f"{name}-s{seed}" for seed in args.seeds]
    with ThreadPoolExecutor(args.workers) as pool:
        done = list(pool.map(lambda sf: run_one(args.source, args.target, sf[0], sf[1],
                                                args.fail), zip(args.seeds, folders,
                                                                strict=True)))
    m = machine()
    print(f"# --from {args.source} --to {args.target} {' '.join('--fail ' + f for f in args.fail)}"
          f" (4 + 4, physics; {m.get('cpu', m)})")
    rows = [check(f) for f in done]
    keys = list(rows[0])
    print("| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for row in rows:
        print("| " + " | ".join(str(row[k]) for k in keys) + " |")
    return 0 if all(r["completed"] and r["slots_ok"] and r["conserved"]
                    and not r["common_slot_removed"] and r["over_1mm"] == 0 for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
