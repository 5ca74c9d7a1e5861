"""Reading run folders for pictures: checked once here, so a bad folder gives one clear error.

A run folder (:mod:`trussim.envs.runfolder`) is *kinematic* when it holds ``trace.npz`` and no
``scene.mjb``, *physics* when it holds ``scene.mjb`` and ``states.npz``. Nothing here steps a
simulation: replays only read what the run recorded.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from trussim.envs.runfolder import read_events
from trussim.envs.states import RecordedStates, read_states
from trussim.envs.trace import read_trace
from trussim.errors import ConfigError, TrussimError
from trussim.models.reconfig import Reconfiguration, reconfiguration
from trussim.models.truss import Truss, parse_structure

SUMMARY, RUN_INFO, TRACE, STATES, SCENE = (
    "summary.json", "run.json", "trace.npz", "states.npz", "scene.mjb")
PLACED = 3
"""Ledger code of a placed part (0 depot, 1 carried, 2 held, 3 placed, 4 lost)."""
def _read_json(path: Path) -> dict:
    try:
        obj = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: not a readable JSON file ({exc})") from None
    if not isinstance(obj, dict):
        raise ConfigError(f"{path}: expected a JSON object")
    return obj


@dataclass(frozen=True, eq=False)
class PhysicsStates:
    """What pictures need of a physics run, per recorded frame: poses from states.npz, what
    the robots were doing from trace.npz (one row per frame of states.npz)."""

    t: np.ndarray
    qpos: np.ndarray
    robot_states: np.ndarray | None
    centres: np.ndarray | None
    part_status: np.ndarray | None
    parts_placed: np.ndarray
    recorded: RecordedStates

    def __len__(self) -> int:
        return len(self.t)


def _rows(arrays: dict, key: str, n: int, where: Path, ndim: int) -> np.ndarray | None:
    if key not in arrays:
        return None
    a = arrays[key]
    if a.ndim != ndim or a.shape[0] != n:
        raise ConfigError(f"{where}: '{key}' has shape {a.shape}; expected {ndim} dimensions "
                          f"with {n} rows (one per recorded time)")
    return a


def physics_states(recorded: RecordedStates, trace: dict, where: Path) -> PhysicsStates:
    """Frames of states.npz joined with the rows of trace.npz, their shapes checked."""
    n = len(recorded)
    t = np.asarray(trace["t"], dtype=float)  # checked by read_trace
    if len(t) != n:
        raise ConfigError(f"{where}: {TRACE} has {len(t)} rows, {STATES} {n} frames")
    part_status = _rows(trace, "part_status", n, where / TRACE, 2)
    placed = _rows(trace, "slot_placed", n, where / TRACE, 2)
    placed = (placed.sum(axis=1) if placed is not None else np.zeros(n, dtype=int)
              if part_status is None else (part_status == PLACED).sum(axis=1))
    return PhysicsStates(t=t, qpos=recorded.qpos,
                         robot_states=_rows(trace, "states", n, where / TRACE, 2),
                         centres=_rows(trace, "centres", n, where / TRACE, 3),
                         part_status=part_status, parts_placed=np.asarray(placed),
                         recorded=recorded)


@dataclass(frozen=True, eq=False)
class Run:
    """One run folder, checked: its kind, summary and run.json."""

    path: Path
    kind: str
    """``"physics"`` or ``"kinematic"``."""
    summary: dict
    info: dict

    @cached_property
    def truss(self) -> Truss | None:
        """The structure from run.json (None where run.json has none)."""
        data = self.info.get("structure")
        if not isinstance(data, dict):
            return None
        try:
            return parse_structure(data, source=str(self.path / RUN_INFO))
        except TrussimError as exc:
            raise ConfigError(f"{self.path / RUN_INFO}: bad 'structure': {exc}") from None

    @cached_property
    def reconfiguration(self) -> Reconfiguration | None:
        """A reconfiguration run's two structures laid over its union (None for a build
        from nothing)."""
        data = self.info.get("reconfiguration")
        if not isinstance(data, dict):
            return None
        where = str(self.path / RUN_INFO)
        try:
            return reconfiguration(parse_structure(data.get("from"), source=where),
                                   parse_structure(data.get("to"), source=where))
        except TrussimError as exc:
            raise ConfigError(f"{where}: bad 'reconfiguration': {exc}") from None

    @property
    def name(self) -> str:
        return str(self.summary.get("structure") or self.info.get("structure_name")
                   or self.path.name)

    @property
    def dim(self) -> int:
        return int(self.info.get("config", {}).get("dim", 2))

    def trace(self) -> dict[str, np.ndarray] | None:
        """trace.npz, checked for the keys every picture needs (None if absent)."""
        path = self.path / TRACE
        return read_trace(path) if path.exists() else None

    def events(self) -> list[dict]:
        """events.jsonl ([] if absent)."""
        path = self.path / "events.jsonl"
        return read_events(path) if path.exists() else []

    def states(self) -> PhysicsStates:
        path = self.path / STATES
        if not path.exists():
            raise ConfigError(f"{self.path}: physics run folder without {STATES}")
        recorded = read_states(path)
        trace = self.trace()
        if trace is None:
            raise ConfigError(f"{self.path}: physics run folder without {TRACE}")
        return physics_states(recorded, trace, self.path)

    @property
    def scene_path(self) -> Path:
        return self.path / SCENE


def open_run(path: str | os.PathLike) -> Run:
    """Check that ``path`` is a run folder and say which kind; one ConfigError otherwise."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"run folder {path} does not exist")
    if not path.is_dir():
        raise ConfigError(f"run folder {path} is not a folder")
    if not (path / SUMMARY).exists():
        raise ConfigError(f"{path} is not a run folder (no {SUMMARY}); make one with "
                          "`trussim build STRUCTURE --out DIR`")
    summary = _read_json(path / SUMMARY)
    info = _read_json(path / RUN_INFO) if (path / RUN_INFO).exists() else {}
    if (path / SCENE).exists() or (path / STATES).exists():
        for need in (SCENE, STATES):
            if not (path / need).exists():
                raise ConfigError(f"{path}: physics run folder without {need}")
        kind = "physics"
    elif (path / TRACE).exists():
        kind = "kinematic"
    else:
        raise ConfigError(f"{path}: neither {TRACE} (kinematic run) nor {SCENE} + {STATES} "
                          "(physics run); nothing to draw")
    return Run(path=path, kind=kind, summary=summary, info=info)


def frame_times(t0: float, t1: float, fps: float, timelapse: float) -> np.ndarray:
    """Video frame k shows sim time t0 + k * timelapse / fps, up to t1 (frame 0 at t0)."""
    dt = timelapse / fps
    n = int(np.floor((t1 - t0) / dt + 1e-9)) + 1
    return t0 + dt * np.arange(max(n, 1))


AUTO_VIDEO_SECONDS = 20.0


def auto_timelapse(duration: float, seconds: float = AUTO_VIDEO_SECONDS) -> float:
    """Default timelapse: the whole run in about ``seconds`` of video, never slow motion."""
    return max(1.0, float(duration) / seconds)
