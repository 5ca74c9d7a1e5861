"""The scripted physics build that the regression tests compare against a golden pose."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

import trussim

HERE = Path(__file__).resolve().parent
STRUCTURE = HERE / "data" / "portal.toml"
GOLDEN = HERE / "golden" / "portal_final_pose.json"
SEED = 0


def run_case(out: Path, seed: int = SEED) -> tuple[dict, dict]:
    """Build the portal (29 parts) with 2 + 2 robots; the summary and the final pose."""
    summary = trussim.build(STRUCTURE, world="physics", assemblers=2, deliverers=2, seed=seed,
                            max_time=1500.0, out=out)
    return summary, json.loads((Path(out) / "final_pose.json").read_text())


BRIDGE_SEEDS = (0, 1)
BRIDGE = pytest.StashKey()
"""Where conftest.py keeps the BridgeBuilds it started."""


class BridgeBuilds:
    """`make demo`'s whole a-bridge-3d build for BRIDGE_SEEDS, each in a process of its own,
    started as soon as the suite knows it will need them (conftest.py), so that they run on
    the second core while the rest of the suite runs on the first."""

    def __init__(self, root: Path):
        self.root = root
        self.procs = {seed: subprocess.Popen(
            [sys.executable, "-m", "trussim.cli", "build", "a-bridge-3d", "--world", "physics",
             "--assemblers", "4", "--deliverers", "4", "--seed", str(seed), "--max-time",
             "9000", "--out", str(root / f"s{seed}"), "--json", "--quiet"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for seed in BRIDGE_SEEDS}
        self._results: dict | None = None

    def results(self) -> dict[int, tuple[dict, dict, list[dict]]]:
        """(summary, final pose, events) per seed, once both builds have ended."""
        if self._results is None:
            out = {}
            for seed, p in self.procs.items():
                stdout, stderr = p.communicate(timeout=1800)
                assert p.returncode in (0, 1), stderr
                folder = self.root / f"s{seed}"
                events = [json.loads(x)
                          for x in (folder / "events.jsonl").read_text().splitlines()]
                out[seed] = (json.loads(stdout),
                             json.loads((folder / "final_pose.json").read_text()), events)
            self._results = out
        return self._results

    def stop(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
