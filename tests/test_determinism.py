"""Same seed, same machine: the same bytes, in two separate processes, in both worlds.

(Across machines floating point differs and a build is chaotic: those tests compare what is
physically meaningful instead; see test_physics.py's golden tolerance.)
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from physics_case import STRUCTURE as PORTAL

KINEMATIC = ["a-bridge", "--world", "kinematic", "--assemblers", "4", "--deliverers", "4",
             "--seed", "3"]
PHYSICS = [str(PORTAL), "--world", "physics", "--assemblers", "2", "--deliverers", "2",
           "--seed", "0", "--max-time", "1500"]


def build_twice(tmp_path: Path, args: list[str]) -> tuple[Path, Path]:
    """Two processes at once, each with a fresh interpreter and its own output folder."""
    outs = (tmp_path / "first", tmp_path / "second")
    env = dict(os.environ, PYTHONHASHSEED="random")
    procs = [subprocess.Popen([sys.executable, "-m", "trussim.cli", "build", *args, "--out",
                               str(out), "--quiet"], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for out in outs]
    for p in procs:
        _, stderr = p.communicate(timeout=600)
        assert p.returncode == 0, stderr
    return outs


def assert_same_bytes(a: Path, b: Path, names: tuple[str, ...]) -> None:
    for name in names:
        assert (a / name).read_bytes() == (b / name).read_bytes(), f"{name} differs"


def test_kinematic_build_is_byte_identical_across_processes(tmp_path):
    a, b = build_twice(tmp_path, KINEMATIC)
    assert_same_bytes(a, b, ("summary.json", "events.jsonl", "trace.npz"))


def test_physics_build_is_byte_identical_across_processes(tmp_path):
    a, b = build_twice(tmp_path, PHYSICS)
    assert_same_bytes(a, b, ("summary.json", "final_pose.json", "events.jsonl", "trace.npz",
                             "states.npz", "scene.mjb"))
