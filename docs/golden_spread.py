"""Measure how much the portal's final pose differs between BLAS kernels (a lower bound on
how much it differs between machines), for the golden test's tolerances:

    .venv/bin/python docs/golden_spread.py [--cores default,Prescott,Sandybridge,Nehalem,Zen]

Each kernel builds the regression portal (tests/physics_case.py) in a process of its own,
started with OPENBLAS_CORETYPE set (a one-off measurement: never set it in tests or CI).
Prints each build's time and the largest slot position and link axis difference from the
first, as tests/test_physics.py compares them.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from trussim.envs.final_pose import pose_spread

HERE = Path(__file__).resolve().parent
PORTAL = HERE.parent / "tests" / "data" / "portal.toml"


def build(core: str, out: Path) -> dict:
    env = dict(os.environ)
    env.pop("OPENBLAS_CORETYPE", None)
    if core != "default":
        env["OPENBLAS_CORETYPE"] = core
    cmd = [sys.executable, "-m", "trussim.cli", "build", str(PORTAL), "--world", "physics",
           "--assemblers", "2", "--deliverers", "2", "--seed", "0", "--max-time", "1500",
           "--out", str(out), "--json", "--quiet"]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if done.returncode not in (0, 1):
        raise SystemExit(f"{core}: {done.stderr.strip()}")
    return json.loads(done.stdout)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--cores", default="default,Prescott,Sandybridge,Nehalem,Zen")
    cores = parser.parse_args().cores.split(",")
    poses = []
    with tempfile.TemporaryDirectory() as tmp:
        for core in cores:
            out = Path(tmp) / core
            s = build(core, out)
            kernel = json.loads((out / "run.json").read_text())["machine"]["blas"]
            poses.append(json.loads((out / "final_pose.json").read_text()))
            bodies = sum(e.get("body") != poses[0][k].get("body") for k, e in poses[-1].items())
            print(f"{core:12s} (kernel {kernel[0]['core_type']}): completed {s['completed']}, "
                  f"{s['construction_time']:.1f} s, {bodies} slots hold another body "
                  "than the first build's")
    pos, ang = pose_spread(poses)
    print(f"spread over {len(cores)} kernels: position {1e3 * pos:.4f} mm, link axis "
          f"{ang:.5f} deg")


if __name__ == "__main__":
    main()
