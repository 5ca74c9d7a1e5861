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

from trussim.errors import ConfigError, TrussimError
from trussim.models.truss import Truss, parse_structure

SUMMARY, RUN_INFO, TRACE, STATES, SCENE = (
    "summary.json", "run.json", "trace.npz", "states.npz", "scene.mjb")
PLACED = 3
"""Ledger code of a placed part (0 depot, 1 carried, 2 held, 3 placed, 4 lost)."""
EQ_KEYS = ("eq_active", "eq_obj1id", "eq_obj2id")
LOG_KEYS = ("weld_tick", "weld_id", "weld_data", "eq_data_initial")
STATE_KEYS = ("t", "qpos", "robot_states", "centres", "part_status", "parts_placed", "eq_data",
              "weld_kind", *EQ_KEYS, *LOG_KEYS)
TRACE_KEYS = ("t", "positions", "states", "centres", "part_status", "slot_placed", "demand",
              "masses", "depot", "coverage_positions", "coverage_masses", "coverage_cost")
CONTROL_RATE_HZ = 50.0
"""Control ticks per second of the physics world (run.json ``control_rate_hz``)."""


def read_npz(path: Path, keys: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
    """The arrays ``keys`` (all by default) of an .npz, read now: a truncated or corrupt file
    fails here, not halfway through a video. Arrays not asked for are never loaded."""
    try:
        with np.load(path, allow_pickle=False) as z:
            names = [k for k in z.files if keys is None or k in keys]
            return {k: np.asarray(z[k]) for k in names}
    except Exception as exc:  # zipfile, pickle, CRC and OS errors all mean the same here
        raise ConfigError(f"{path}: not a readable .npz file ({type(exc).__name__}: {exc})"
                          ) from None


def _read_json(path: Path) -> dict:
    try:
        obj = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: not a readable JSON file ({exc})") from None
    if not isinstance(obj, dict):
        raise ConfigError(f"{path}: expected a JSON object")
    return obj


class WeldRecord:
    """Weld state per recorded frame: switches and targets per frame; ``eq_data`` either per
    frame or as the physics world's log (initial rows plus one row per weld made)."""

    def __init__(self, active: np.ndarray, obj1: np.ndarray, obj2: np.ndarray,
                 data: np.ndarray | None = None, initial: np.ndarray | None = None,
                 log_frame: np.ndarray | None = None, log_id: np.ndarray | None = None,
                 log_data: np.ndarray | None = None):
        self.active, self.obj1, self.obj2 = active, obj1, obj2
        self.data, self.initial = data, initial
        self.log_frame, self.log_id, self.log_data = log_frame, log_id, log_data
        self._cur: np.ndarray | None = None
        self._frame = -1
        self._applied = 0

    @property
    def neq(self) -> int:
        return int(self.active.shape[1])

    def data_at(self, i: int) -> np.ndarray | None:
        """eq_data (neq, width) at frame i (None where the run did not record it)."""
        if self.data is not None:
            return self.data[i]
        if self.initial is None:
            return None
        if self._cur is None or i < self._frame:  # replays mostly go forward: apply the log
            self._cur, self._applied = self.initial.astype(float).copy(), 0
        if self.log_frame is not None:
            n = int(np.searchsorted(self.log_frame, i, side="right"))
            for k in range(self._applied, n):
                self._cur[self.log_id[k]] = self.log_data[k]
            self._applied = max(self._applied, n)
        self._frame = i
        return self._cur


@dataclass(frozen=True, eq=False)
class PhysicsStates:
    """The recorded states of a physics run (see the module docstring of replay)."""

    t: np.ndarray
    qpos: np.ndarray
    robot_states: np.ndarray | None
    centres: np.ndarray | None
    part_status: np.ndarray | None
    parts_placed: np.ndarray
    welds: WeldRecord | None

    def __len__(self) -> int:
        return len(self.t)


def _times(t: np.ndarray, where: Path) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or len(t) == 0:
        raise ConfigError(f"{where}: 't' must be a non-empty 1-D array, got shape {t.shape}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        raise ConfigError(f"{where}: 't' must be finite and non-decreasing")
    return t


def _rows(arrays: dict, key: str, n: int, where: Path, ndim: int) -> np.ndarray | None:
    if key not in arrays:
        return None
    a = arrays[key]
    if a.ndim != ndim or a.shape[0] != n:
        raise ConfigError(f"{where}: '{key}' has shape {a.shape}; expected {ndim} dimensions "
                          f"with {n} rows (one per recorded time)")
    return a


def _welds(arrays: dict, t: np.ndarray, where: Path, control_dt: float) -> WeldRecord | None:
    present = [k for k in EQ_KEYS if k in arrays]
    if not present:
        return None
    if len(present) != len(EQ_KEYS):
        raise ConfigError(f"{where}: weld arrays must come together ({', '.join(EQ_KEYS)}); "
                          f"has only {', '.join(present)}")
    n = len(t)
    active, obj1, obj2 = (_rows(arrays, k, n, where, 2) for k in EQ_KEYS)
    neq = active.shape[1]
    if obj1.shape[1] != neq or obj2.shape[1] != neq:
        raise ConfigError(f"{where}: weld arrays disagree on the number of welds")
    data = _rows(arrays, "eq_data", n, where, 3)
    if data is not None and data.shape[1] != neq:
        raise ConfigError(f"{where}: 'eq_data' has {data.shape[1]} welds, eq_active {neq}")
    rec = WeldRecord(active.astype(bool), obj1.astype(int), obj2.astype(int), data)
    if data is None and "eq_data_initial" in arrays:
        initial = arrays["eq_data_initial"]
        if initial.ndim != 2 or initial.shape[0] != neq:
            raise ConfigError(f"{where}: 'eq_data_initial' has shape {initial.shape}; expected "
                              f"({neq}, width)")
        rec.initial = initial
        if all(k in arrays for k in LOG_KEYS):
            ticks, ids, rows = (np.asarray(arrays[k]) for k in LOG_KEYS[:3])
            rows = rows.reshape(len(ids), -1) if len(ids) else np.zeros((0, initial.shape[1]))
            if (len(ticks) != len(ids) or len(rows) != len(ids)
                    or rows.shape[1] != initial.shape[1]):
                raise ConfigError(f"{where}: the weld log (weld_tick, weld_id, weld_data) is "
                                  "inconsistent")
            # entries that are not welds of this model (e.g. 'solidify' notes) change no eq_data
            keep = (ids >= 0) & (ids < neq)
            if "weld_kind" in arrays and len(arrays["weld_kind"]) == len(ids):
                keep &= np.asarray(arrays["weld_kind"]).astype(str) != "solidify"
            ticks, ids, rows = ticks[keep], ids[keep], rows[keep]
            times = t[0] + ticks.astype(float) * control_dt
            order = np.argsort(times, kind="stable")
            rec.log_frame = np.searchsorted(t, times[order] - 1e-9, side="left")
            rec.log_id, rec.log_data = ids[order].astype(int), rows[order]
    return rec


def check_states(arrays: dict[str, np.ndarray], where: Path,
                 control_dt: float = 1.0 / CONTROL_RATE_HZ) -> PhysicsStates:
    """Shapes checked against each other; a missing optional key turns its overlay off."""
    for key in ("t", "qpos"):
        if key not in arrays:
            raise ConfigError(f"{where}: missing array '{key}' (has: {', '.join(arrays) or '-'})")
    t = _times(arrays["t"], where)
    n = len(t)
    qpos = _rows(arrays, "qpos", n, where, 2)
    if not np.all(np.isfinite(qpos)):
        raise ConfigError(f"{where}: 'qpos' holds NaN or infinite values")
    part_status = _rows(arrays, "part_status", n, where, 2)
    placed = _rows(arrays, "parts_placed", n, where, 1)
    if placed is None:
        placed = (np.zeros(n, dtype=int) if part_status is None
                  else (part_status == PLACED).sum(axis=1))
    return PhysicsStates(t=t, qpos=qpos, robot_states=_rows(arrays, "robot_states", n, where, 2),
                         centres=_rows(arrays, "centres", n, where, 3),
                         part_status=part_status, parts_placed=np.asarray(placed),
                         welds=_welds(arrays, t, where, control_dt))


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
        if not path.exists():
            return None
        arrays = read_npz(path, TRACE_KEYS)
        for key in ("t", "positions", "states"):
            if key not in arrays:
                raise ConfigError(f"{path}: missing array '{key}'")
        n = len(_times(arrays["t"], path))
        for key in ("positions", "states", "centres", "part_status", "slot_placed", "demand",
                    "masses"):
            if key in arrays and arrays[key].shape[:1] != (n,):
                raise ConfigError(f"{path}: '{key}' has {arrays[key].shape[0]} rows, 't' {n}")
        return arrays

    def states(self) -> PhysicsStates:
        path = self.path / STATES
        if not path.exists():
            raise ConfigError(f"{self.path}: physics run folder without {STATES}")
        rate = float(self.info.get("control_rate_hz") or CONTROL_RATE_HZ)
        return check_states(read_npz(path, STATE_KEYS), path, 1.0 / rate)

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
