"""Print the a-bridge-3d physics build (`make demo`'s, 4 + 4 robots) over seeds, as ranges:

    .venv/bin/python docs/physics_seeds.py [--seeds 0-3] [--workers 2] [--team 4+4]
                                           [--keep DIR]

(`--team 6+6`: another team size; `--keep DIR`: keep the run folders there.)
Each seed runs in a process of its own (two at once on 2 cores). A build is chaotic: a seed's
figures hold for this machine only; the ranges are what to expect elsewhere.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from trussim.machine import machine_line


def folder_mb(folder: Path) -> float:
    return sum(p.stat().st_size for p in folder.iterdir()) / 1e6


def build(seed: int, root: Path, team: tuple[int, int]) -> tuple[dict, float, float]:
    out = root / f"{team[0]}+{team[1]}-s{seed}"
    t0 = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "trussim.cli", "build", "a-bridge-3d", "--world", "physics",
         "--assemblers", str(team[0]), "--deliverers", str(team[1]), "--seed", str(seed),
         "--max-time", "9000",
         "--out", str(out), "--json", "--quiet"], capture_output=True, text=True, check=False)
    if done.returncode not in (0, 1):
        raise SystemExit(f"seed {seed}: {done.stderr.strip()}")
    summary = json.loads(done.stdout)
    events = [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]
    summary["max_gate_angle_deg"] = max((e["angle_error_deg"] for e in events
                                         if e["event"] == "placed"), default=0.0)
    return summary, time.perf_counter() - t0, folder_mb(out)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", default="0-3", help="first-last")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--team", default="4+4", help="assemblers+deliverers")
    parser.add_argument("--keep", default=None, help="keep the run folders in this folder")
    args = parser.parse_args()
    team = tuple(int(x) for x in args.team.split("+"))
    first, last = (int(x) for x in args.seeds.split("-"))
    seeds = range(first, last + 1)
    print(machine_line())
    print(f"a-bridge-3d, {team[0]} + {team[1]} robots")
    with tempfile.TemporaryDirectory() as tmp, ThreadPoolExecutor(args.workers) as pool:
        root = Path(args.keep) if args.keep else Path(tmp)
        root.mkdir(parents=True, exist_ok=True)
        results = list(pool.map(lambda s: build(s, root, team), seeds))
    for seed, (s, wall, mb) in zip(seeds, results, strict=True):
        print(f"seed {seed}: {'completed' if s['completed'] else s['reason']}, "
              f"{s['parts_placed']}/{s['parts_required']} placed, {s['parts_lost']} lost, "
              f"{s['construction_time']:.1f} s simulated, {wall:.0f} s wall, "
              f"position error {s['max_position_error_mm']:.4f} mm, angle "
              f"{s['max_angle_error_deg']:.4f} deg, gates <= "
              f"{s['max_placement_gate_error_mm']:.2f} mm and {s['max_gate_angle_deg']:.2f} deg,"
              f" settle {s['settle_movement_mm']} mm,"
              f" folder {mb:.1f} MB ({mb / (s['simulated_time'] / 60):.2f} MB per simulated "
              "minute)")
    done = [s for s, _, _ in results if s["completed"]]
    times = [s["construction_time"] for s in done]
    print(f"{len(done)} of {len(results)} completed"
          + (f"; construction time {min(times):.0f}-{max(times):.0f} s" if times else ""))


if __name__ == "__main__":
    main()
