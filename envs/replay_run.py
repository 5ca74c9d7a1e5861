"""`trussim replay RUN`: re-simulate a physics run from its folder alone.

Only ``scene.mjb`` and ``states.npz`` are read: no structure file, no agents, no skills; MuJoCo
steps the recorded model from the recorded state with the logged controls and switches
(:func:`trussim.envs.states.replay`). On the machine that made the run, ``--check`` finds every
recorded frame bit for bit; elsewhere floating point may part ways, and the first differing
tick says when.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import mujoco

from trussim.envs.states import FILE as STATES
from trussim.envs.states import ReplayResult, check_model, read_states, replay
from trussim.errors import ConfigError

SCENE = "scene.mjb"


@dataclass(frozen=True)
class FolderReplay:
    result: ReplayResult
    simulated_s: float
    wall_s: float


def replay_run_folder(path: str | os.PathLike, check: bool = False) -> FolderReplay:
    folder = Path(path)
    if not folder.is_dir():
        raise ConfigError(f"run folder {folder} does not exist or is not a folder")
    for need in (SCENE, STATES):
        if not (folder / need).is_file():
            raise ConfigError(f"{folder}: no {need}; only physics run folders replay")
    try:
        model = mujoco.MjModel.from_binary_path(str(folder / SCENE))
    except Exception as exc:  # MuJoCo reports a bad file as ValueError or its own error
        raise ConfigError(f"{folder / SCENE}: not a readable MuJoCo model ({exc})") from None
    states = read_states(folder / STATES)
    check_model(states, model, folder / STATES)
    t0 = time.perf_counter()
    result = replay(model, states, check=check)
    wall = time.perf_counter() - t0
    simulated = result.ticks * states.substeps * float(model.opt.timestep)
    return FolderReplay(result, simulated, wall)
