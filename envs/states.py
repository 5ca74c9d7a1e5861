"""states.npz: a physics run's own record, from which the run replays by itself.

A run changes MuJoCo in three ways only: ``mj_step``, the controls it writes before each
control tick, and switches of the model outside the solver (a weld made or released, a
placed part's geom made solid for robot bases). So the run folder keeps the model as the
first step saw it (``scene.mjb``), the state the first step started from, the controls of
every tick and a log of every switch, and a replay that applies them reproduces the run bit
for bit on the same machine. Per recorded frame (10 Hz) it also keeps ``qpos`` at float32 for
pictures, and a digest of the float64 ``qpos`` and ``qvel`` for exact checks.

What the algorithm did (robot states, centres, part status) is not here: it is in
``trace.npz`` (:mod:`trussim.envs.trace`), which has one row per frame of this file.

This module owns the format: the recorder that writes it, the reader, and the replay.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

import mujoco
import numpy as np

from trussim.envs.npzfile import write_npz
from trussim.envs.welds import wake_body
from trussim.errors import ConfigError

FILE = "states.npz"
FORMAT_VERSION = 2
STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION
"""Everything mj_step reads from mjData besides the model: time, qpos, qvel, act, warm
start, controls, applied forces, equality switches, mocap, plugin and user data."""


class Switch(Enum):
    """What one switch log row does. For a weld (``CRADLE``, ``HAND``, ``STRUCTURE``: what it
    joins) the row holds the weld id, its two bodies and its ``eq_data`` row; ``RELEASE``
    switches a weld off; ``SOLIDIFY`` sets geom ``id``'s ``conaffinity`` to ``obj1``."""

    CRADLE = "cradle"
    HAND = "hand"
    STRUCTURE = "structure"
    RELEASE = "release"
    SOLIDIFY = "solidify"


WELDS = frozenset({Switch.CRADLE, Switch.HAND, Switch.STRUCTURE})
SWITCH_KEYS = ("weld_tick", "weld_kind", "weld_id", "weld_obj1", "weld_obj2", "weld_data")
FRAME_KEYS = ("tick", "qpos", "qpos_digest", "qvel_digest")
KEYS = ("format_version", "substeps", "initial_state", "ctrl", *FRAME_KEYS, *SWITCH_KEYS)


def digest(values: np.ndarray) -> int:
    """64 bits that change with any bit of a float64 array."""
    raw = np.ascontiguousarray(values, dtype=np.float64).tobytes()
    return int.from_bytes(hashlib.blake2b(raw, digest_size=8).digest(), "little")


def model_bytes(model: mujoco.MjModel) -> bytes:
    """The model as an .mjb, exactly as it is now."""
    buf = np.empty(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buf)
    return buf.tobytes()


class StateRecorder:
    """Collects states.npz during a run; made just before the run's first control tick."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, substeps: int):
        self.model = model
        self.substeps = int(substeps)
        self.scene_mjb = model_bytes(model)
        self.initial_state = np.empty(mujoco.mj_stateSize(model, STATE_SPEC))
        mujoco.mj_getState(model, data, self.initial_state, STATE_SPEC)
        self._ctrl: list[np.ndarray] = []
        self._switches: list[tuple] = []
        self._frames: list[tuple] = []

    def control(self, ctrl: np.ndarray) -> None:
        """The controls of the next tick (call once per tick, before its step)."""
        self._ctrl.append(ctrl.copy())

    @property
    def ticks(self) -> int:
        return len(self._ctrl)

    def weld(self, tick: int, kind: Switch, eq: int) -> None:
        """Weld `eq` as the model holds it now: made (a kind of WELDS) or released."""
        m = self.model
        self._switches.append((tick, kind.value, eq, int(m.eq_obj1id[eq]), int(m.eq_obj2id[eq]),
                               m.eq_data[eq].copy()))

    def solidify(self, tick: int, geom: int) -> None:
        self._switches.append((tick, Switch.SOLIDIFY.value, geom,
                               int(self.model.geom_conaffinity[geom]), -1,
                               np.zeros(self.model.eq_data.shape[1])))

    def frame(self, tick: int, data: mujoco.MjData) -> None:
        """A recorded frame: the state at the start of `tick` (after its switches)."""
        self._frames.append((tick, data.qpos.astype(np.float32), digest(data.qpos),
                             digest(data.qvel)))

    def arrays(self) -> dict[str, np.ndarray]:
        m = self.model
        sw = self._switches
        return {
            "format_version": np.array(FORMAT_VERSION),
            "substeps": np.array(self.substeps),
            "initial_state": self.initial_state,
            "ctrl": np.array(self._ctrl, dtype=np.float64).reshape(len(self._ctrl), m.nu),
            "tick": np.array([f[0] for f in self._frames], dtype=np.int64),
            "qpos": np.array([f[1] for f in self._frames], dtype=np.float32).reshape(
                len(self._frames), m.nq),
            "qpos_digest": np.array([f[2] for f in self._frames], dtype=np.uint64),
            "qvel_digest": np.array([f[3] for f in self._frames], dtype=np.uint64),
            "weld_tick": np.array([s[0] for s in sw], dtype=np.int64),
            "weld_kind": np.array([s[1] for s in sw], dtype="<U9"),
            "weld_id": np.array([s[2] for s in sw], dtype=np.int64),
            "weld_obj1": np.array([s[3] for s in sw], dtype=np.int64),
            "weld_obj2": np.array([s[4] for s in sw], dtype=np.int64),
            "weld_data": np.array([s[5] for s in sw], dtype=np.float64).reshape(
                len(sw), m.eq_data.shape[1]),
        }


PLANED = ("ctrl", "qpos")
"""Stored as byte planes (see `to_planes`): a third of the size compressed."""


def to_planes(a: np.ndarray) -> np.ndarray:
    """(rows, cols) floats as (bytes per value, cols, rows) uint8: each column's history
    together and the bytes of equal significance together, so the slowly changing high bytes
    and the repeats of a value held still compress well (zlib alone keeps 3x more). Exact."""
    a = np.ascontiguousarray(a)
    width = a.dtype.itemsize
    return np.ascontiguousarray(
        a.T.copy().view(np.uint8).reshape(a.shape[1], a.shape[0], width).transpose(2, 0, 1))


def from_planes(p: np.ndarray, dtype) -> np.ndarray:
    width, cols, rows = p.shape
    if np.dtype(dtype).itemsize != width:
        raise ValueError(f"byte planes of width {width} are not {np.dtype(dtype)}")
    return np.ascontiguousarray(
        np.ascontiguousarray(p.transpose(1, 2, 0)).view(dtype).reshape(cols, rows).T)


def write_states(arrays: dict[str, np.ndarray], path: Path) -> None:
    """Compressed, in a fixed entry order, so equal runs give equal bytes."""
    out = {k: np.asarray(arrays[k]) for k in KEYS}
    for k in PLANED:
        out[k] = to_planes(out[k])
    write_npz(path, out)


@dataclass(frozen=True, eq=False)
class SwitchLog:
    tick: np.ndarray
    kind: tuple[Switch, ...]
    id: np.ndarray
    obj1: np.ndarray
    obj2: np.ndarray
    data: np.ndarray

    def __len__(self) -> int:
        return len(self.tick)


@dataclass(frozen=True, eq=False)
class RecordedStates:
    """states.npz, read and checked (see the module docstring)."""

    substeps: int
    initial_state: np.ndarray
    ctrl: np.ndarray
    tick: np.ndarray
    qpos: np.ndarray
    qpos_digest: np.ndarray
    qvel_digest: np.ndarray
    switches: SwitchLog

    def __len__(self) -> int:
        return len(self.tick)


def read_states(path: Path) -> RecordedStates:
    """One ConfigError naming the file for anything unreadable or inconsistent."""
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in KEYS if k not in z.files]
            if missing:
                raise ConfigError(f"{path}: missing {', '.join(missing)} (a run folder made by "
                                  "an older trussim? build it again)")
            a = {k: np.asarray(z[k]) for k in KEYS}
            for k, dtype in zip(PLANED, (np.float64, np.float32), strict=True):
                a[k] = from_planes(a[k], dtype)
    except ConfigError:
        raise
    except Exception as exc:  # zipfile, CRC and OS errors all mean the same here
        raise ConfigError(f"{path}: not a readable .npz file ({type(exc).__name__}: {exc})"
                          ) from None
    return parse_states(a, path)


def parse_states(a: dict[str, np.ndarray], path: Path | str) -> RecordedStates:
    """The arrays of a states.npz (as written or as recorded), checked against each other."""
    if int(a["format_version"]) != FORMAT_VERSION:
        raise ConfigError(f"{path}: format {int(a['format_version'])}, this trussim reads "
                          f"{FORMAT_VERSION}")
    n = len(a["tick"])
    if n == 0 or any(len(a[k]) != n for k in FRAME_KEYS) or a["qpos"].ndim != 2:
        raise ConfigError(f"{path}: frame arrays ({', '.join(FRAME_KEYS)}) disagree in length")
    if np.any(np.diff(a["tick"]) < 0) or a["tick"][0] < 0 or a["tick"][-1] > len(a["ctrl"]):
        raise ConfigError(f"{path}: frame ticks must rise within the {len(a['ctrl'])} "
                          "recorded control ticks")
    if not np.all(np.isfinite(a["qpos"])):
        raise ConfigError(f"{path}: 'qpos' holds NaN or infinite values")
    ns = len(a["weld_tick"])
    if any(len(a[k]) != ns for k in SWITCH_KEYS) or np.any(np.diff(a["weld_tick"]) < 0):
        raise ConfigError(f"{path}: the switch log ({', '.join(SWITCH_KEYS)}) is inconsistent")
    valid = {s.value for s in Switch}
    bad = sorted(set(a["weld_kind"].astype(str).tolist()) - valid)
    if bad:
        raise ConfigError(f"{path}: unknown switch kinds {bad}; known: {', '.join(sorted(valid))}")
    log = SwitchLog(a["weld_tick"], tuple(Switch(k) for k in a["weld_kind"].astype(str)),
                    a["weld_id"], a["weld_obj1"], a["weld_obj2"], a["weld_data"])
    return RecordedStates(int(a["substeps"]), a["initial_state"], a["ctrl"], a["tick"],
                          a["qpos"], a["qpos_digest"], a["qvel_digest"], log)


def check_model(states: RecordedStates, model: mujoco.MjModel, where: Path) -> None:
    """The record fits this model (shapes and ids), or one ConfigError."""
    sw = states.switches
    problems = []
    if states.qpos.shape[1] != model.nq:
        problems.append(f"qpos has {states.qpos.shape[1]} columns, the model nq = {model.nq}")
    if states.ctrl.shape[1:] != (model.nu,):
        problems.append(f"ctrl has shape {states.ctrl.shape}, the model nu = {model.nu}")
    if len(states.initial_state) != mujoco.mj_stateSize(model, STATE_SPEC):
        problems.append("initial_state does not fit the model")
    welds = np.array([k in WELDS or k is Switch.RELEASE for k in sw.kind], dtype=bool)
    if len(sw) and (np.any(sw.id[welds] >= model.neq) or np.any(sw.id[~welds] >= model.ngeom)
                    or np.any(sw.id < 0) or sw.data.shape[1:] != model.eq_data.shape[1:]):
        problems.append("the switch log names welds or geoms the model does not have")
    if problems:
        raise ConfigError(f"{where}: " + "; ".join(problems))


def apply_switch(model: mujoco.MjModel, data: mujoco.MjData, log: SwitchLog, k: int) -> None:
    """Row k of the log, done as the run did it (the bodies a weld joins are woken)."""
    kind, i = log.kind[k], int(log.id[k])
    if kind is Switch.SOLIDIFY:
        model.geom_conaffinity[i] = int(log.obj1[k])
    elif kind is Switch.RELEASE:
        if data.eq_active[i]:
            wake_body(model, data, int(model.eq_obj1id[i]))
            wake_body(model, data, int(model.eq_obj2id[i]))
        data.eq_active[i] = 0
    else:
        model.eq_obj1id[i] = int(log.obj1[k])
        model.eq_obj2id[i] = int(log.obj2[k])
        model.eq_data[i] = log.data[k]
        wake_body(model, data, int(log.obj1[k]))
        wake_body(model, data, int(log.obj2[k]))
        data.eq_active[i] = 1


def initial_data(model: mujoco.MjModel, states: RecordedStates) -> mujoco.MjData:
    data = mujoco.MjData(model)
    mujoco.mj_setState(model, data, states.initial_state, STATE_SPEC)
    return data


@dataclass(frozen=True)
class ReplayResult:
    ticks: int
    frames_checked: int
    first_mismatch: int | None
    """The first recorded frame's tick whose qpos or qvel differs (None: all equal)."""
    what: str = ""


def replay(model: mujoco.MjModel, states: RecordedStates, check: bool = True) -> ReplayResult:
    """Step `model` from the recorded start with the logged controls and switches only.
    With `check`, compare every recorded frame (float32 qpos and the float64 digests) and
    stop at the first that differs."""
    data = initial_data(model, states)
    log = states.switches
    frames = iter(range(len(states)))
    f = next(frames, None)
    k = checked = 0
    n_ticks = len(states.ctrl)
    for tick in range(n_ticks + 1):
        while k < len(log) and log.tick[k] == tick:
            apply_switch(model, data, log, k)
            k += 1
        while f is not None and states.tick[f] == tick:
            if check:
                what = _frame_differs(states, f, data)
                if what:
                    return ReplayResult(tick, checked, tick, what)
                checked += 1
            f = next(frames, None)
        if tick == n_ticks:
            break
        data.ctrl[:] = states.ctrl[tick]
        mujoco.mj_step(model, data, nstep=states.substeps)
    return ReplayResult(n_ticks, checked, None)


def _frame_differs(states: RecordedStates, f: int, data: mujoco.MjData) -> str:
    if not np.array_equal(data.qpos.astype(np.float32), states.qpos[f]):
        return "qpos"
    if digest(data.qpos) != int(states.qpos_digest[f]):
        return "qpos (float64 digest)"
    if digest(data.qvel) != int(states.qvel_digest[f]):
        return "qvel (float64 digest)"
    return ""


class WeldState:
    """The weld switches, ends and targets at recorded frame i, from the initial model and
    state and the switch log; mostly asked in order, so the log is applied forward."""

    def __init__(self, model: mujoco.MjModel, states: RecordedStates):
        scratch = initial_data(model, states)
        self._initial = (scratch.eq_active.astype(bool).copy(), model.eq_obj1id.copy(),
                         model.eq_obj2id.copy(), model.eq_data.copy())
        self._states = states
        self._frame = -1
        self._applied = 0
        self._cur = tuple(a.copy() for a in self._initial)

    @property
    def neq(self) -> int:
        return len(self._initial[0])

    def at(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(eq_active, eq_obj1id, eq_obj2id, eq_data) at frame i; do not modify them."""
        log, tick = self._states.switches, int(self._states.tick[i])
        if i < self._frame:
            self._cur, self._applied = tuple(a.copy() for a in self._initial), 0
        active, obj1, obj2, data = self._cur
        k = self._applied
        while k < len(log) and log.tick[k] <= tick:
            kind, j = log.kind[k], int(log.id[k])
            if kind is Switch.RELEASE:
                active[j] = False
            elif kind in WELDS:
                active[j] = True
                obj1[j], obj2[j], data[j] = log.obj1[k], log.obj2[k], log.data[k]
            k += 1
        self._applied, self._frame = k, i
        return self._cur


def model_from_bytes(raw: bytes) -> mujoco.MjModel:
    """An .mjb held in memory as a model (via a temporary file: MuJoCo reads files)."""
    import tempfile

    with tempfile.NamedTemporaryFile(suffix=".mjb") as fh:
        fh.write(raw)
        fh.flush()
        return mujoco.MjModel.from_binary_path(fh.name)
