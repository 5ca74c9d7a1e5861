"""Runtime weld management over a pool of declared welds, and the proximity gates.

A scene declares every weld it may need as ``active="false"`` generic welds
(:mod:`trussim.models.scene`); a :class:`WeldPool` repoints one (``model.eq_obj1id``,
``eq_obj2id``, ``eq_data``) and switches it on (``data.eq_active``) without recompiling.
A pool entry is free exactly when it is inactive, so the pool keeps no state of its own and
stays right across resets and replays. Weld targets live in the *model*: give each parallel
simulation its own model copy (``copy.copy(model)``), and log :meth:`WeldPool.trace` rather
than saving a model mid-run.

Weld ``eq_data`` (body semantic, MuJoCo 4.0.1): ``[0:3]`` anchor in body2's frame, ``[3:6]``
the same point in body1's frame, ``[6:10]`` body2's orientation in body1's frame, ``[10]``
torquescale, ``[11]`` 1 to take the relative pose from qpos0 (always written 0 here). The
anchor is body2's origin: a part welded anchored at itself holds to hundredths of a mm, one
anchored at the world origin sags.

Sleep: MuJoCo wakes a sleeping tree welded to an awake one, not one welded to the world, and a
part released at rest would fall asleep in mid-air; so attaching and releasing wake both
bodies' trees through MuJoCo's own wake-up path (:func:`wake_body`). Nothing here writes a
part's qpos or qvel.

Grasping a part from a support (depot, cradle): prefer :meth:`WeldPool.attach_at_site`, which
welds the part's centre onto the holder site (a 2 mm lift out of a depot dispenser);
:meth:`WeldPool.attach_current` keeps the resting contact penetration, and the support then
drags on the part (about 130 N of friction on a deliverer pulling a link out) until it is
clear.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np

from trussim.errors import SceneError
from trussim.models.parts import Pose, quat_conj, quat_mul, quat_to_mat

TORQUESCALE = 1.0
_AWAKE = -(1 + mujoco.mjMINAWAKE)
"""``tree_asleep`` of a freshly woken tree: it may sleep after mjMINAWAKE quiet steps."""


# ---------------------------------------------------------------------------------------------
# Gates


class GateResult(NamedTuple):
    """Outcome of a proximity gate: unpacks as ``ok, position_error, angle_error``."""

    ok: bool
    position_error: float
    """Metres."""
    angle_error: float
    """Degrees."""


def axis_angle_deg(a: Pose, b: Pose) -> float:
    """Angle between the x axes of two frames, ignoring roll about x and end-for-end flips."""
    xa, xb = a.axis(0), b.axis(0)
    return math.degrees(math.atan2(np.linalg.norm(np.cross(xa, xb)), abs(float(xa @ xb))))


def rotation_angle_deg(a: Pose, b: Pose) -> float:
    """Angle of the rotation taking frame a to frame b (q and -q alike)."""
    q = quat_mul(quat_conj(a.quat), b.quat)
    return math.degrees(2.0 * math.atan2(np.linalg.norm(q[1:]), abs(q[0])))


def grasp_gate(site_pose: Pose, part_grasp_pose: Pose, max_dist: float = 0.01) -> GateResult:
    """May a gripper/cradle site weld this part? Only distance gates; the angle (x axes,
    flips ignored) is reported for traces."""
    dist = float(np.linalg.norm(site_pose.pos - part_grasp_pose.pos))
    return GateResult(dist <= max_dist, dist, axis_angle_deg(site_pose, part_grasp_pose))


def placement_gate(
    part_pose: Pose,
    designed_pose: Pose,
    is_link: bool,
    max_dist: float = 0.005,
    max_angle_deg: float = 3.0,
) -> GateResult:
    """Is a held part close enough to its designed pose to be welded into the structure?

    A link's angle is its axis's (roll about the axis and end-for-end flips do not matter);
    a connector's is the whole rotation.
    """
    dist = float(np.linalg.norm(part_pose.pos - designed_pose.pos))
    if is_link:
        angle = axis_angle_deg(part_pose, designed_pose)
    else:
        angle = rotation_angle_deg(part_pose, designed_pose)
    return GateResult(dist <= max_dist and angle <= max_angle_deg, dist, angle)


# ---------------------------------------------------------------------------------------------
# Welds


@dataclass(frozen=True, eq=False)
class WeldTrace:
    """Copies of the pool's weld state, for traces and replays (rows in ``ids`` order)."""

    time: float
    ids: np.ndarray
    active: np.ndarray
    obj1: np.ndarray
    obj2: np.ndarray
    data: np.ndarray


def wake_body(model: mujoco.MjModel, data: mujoco.MjData, body: int) -> None:
    """Keep the tree holding ``body`` awake for at least the next mjMINAWAKE steps.

    A sleeping tree is marked awake in ``tree_awake`` while ``tree_asleep`` still holds its
    sleep cycle: MuJoCo's ``mj_wake`` takes that mismatch for a user perturbation and wakes
    the whole island at the start of the next step (writing ``tree_asleep`` directly would
    leave a half-awake tree). An awake tree gets its countdown reset, as MuJoCo's own wake-up
    does: a part released at rest would otherwise fall asleep in mid-air on the next step.
    No-op for static bodies.
    """
    tree = int(model.body_treeid[body])
    if tree < 0:
        return
    if data.tree_asleep[tree] >= 0:
        data.tree_awake[tree] = 1
    else:
        data.tree_asleep[tree] = min(int(data.tree_asleep[tree]), _AWAKE)


class WeldPool:
    """Runtime welds over a fixed set of declared weld equalities of one model."""

    def __init__(self, model: mujoco.MjModel, eq_ids: Iterable[int]) -> None:
        self.model = model
        self.ids = tuple(int(i) for i in eq_ids)
        if len(set(self.ids)) != len(self.ids):
            raise SceneError("a weld pool lists an equality twice")
        for i in self.ids:
            if not 0 <= i < model.neq:
                raise SceneError(f"equality {i} is out of range (0..{model.neq - 1})")
            if model.eq_type[i] != mujoco.mjtEq.mjEQ_WELD:
                raise SceneError(f"equality {i} is not a weld")
            if model.eq_objtype[i] != mujoco.mjtObj.mjOBJ_BODY:
                raise SceneError(f"weld {i} does not join bodies")
        self._members = frozenset(self.ids)

    def _check(self, eq_id: int) -> int:
        if eq_id not in self._members:
            raise SceneError(f"equality {eq_id} is not in this weld pool")
        return eq_id

    def _body(self, body: int | str) -> int:
        if isinstance(body, str):
            return self.model.body(body).id
        if not 0 <= body < self.model.nbody:
            raise SceneError(f"body {body} is out of range (0..{self.model.nbody - 1})")
        return int(body)

    # -- state -----------------------------------------------------------------------------

    def is_active(self, data: mujoco.MjData, eq_id: int) -> bool:
        return bool(data.eq_active[self._check(eq_id)])

    def free_ids(self, data: mujoco.MjData) -> tuple[int, ...]:
        return tuple(i for i in self.ids if not data.eq_active[i])

    def active_ids(self, data: mujoco.MjData) -> tuple[int, ...]:
        return tuple(i for i in self.ids if data.eq_active[i])

    def welds_of(self, data: mujoco.MjData, body: int | str) -> tuple[int, ...]:
        """Active pool welds with ``body`` on either side."""
        b = self._body(body)
        model = self.model
        return tuple(
            i for i in self.active_ids(data) if b in (model.eq_obj1id[i], model.eq_obj2id[i])
        )

    def acquire(self, data: mujoco.MjData) -> int:
        """The first free weld of the pool."""
        for i in self.ids:
            if not data.eq_active[i]:
                return i
        raise SceneError(f"weld pool exhausted: all {len(self.ids)} welds are active")

    def trace(self, data: mujoco.MjData) -> WeldTrace:
        ids = np.array(self.ids, dtype=int)
        m = self.model
        return WeldTrace(
            time=float(data.time),
            ids=ids,
            active=data.eq_active[ids].astype(bool).copy(),
            obj1=m.eq_obj1id[ids].copy(),
            obj2=m.eq_obj2id[ids].copy(),
            data=m.eq_data[ids].copy(),
        )

    # -- changes ---------------------------------------------------------------------------

    def _set(
        self,
        data: mujoco.MjData,
        eq_id: int | None,
        body1: int,
        body2: int,
        relpos: Sequence[float],
        relquat: Sequence[float],
    ) -> int:
        if body1 == body2:
            raise SceneError(f"cannot weld body {body1} to itself")
        i = self.acquire(data) if eq_id is None else self._check(eq_id)
        m = self.model
        m.eq_obj1id[i] = body1
        m.eq_obj2id[i] = body2
        row = m.eq_data[i]
        row[:] = 0.0
        row[3:6] = relpos
        q = np.asarray(relquat, dtype=float)
        row[6:10] = q / np.linalg.norm(q)
        row[10] = TORQUESCALE
        row[11] = 0.0
        wake_body(m, data, body1)
        wake_body(m, data, body2)
        data.eq_active[i] = 1
        return i

    def restore(self, data: mujoco.MjData, eq_id: int, body1: int, body2: int,
                row: Sequence[float]) -> int:
        """Re-make a logged weld exactly: its ``eq_data`` row as it was (a replay; normalising
        the quaternion again could change its last bit, and a long run then drifts apart)."""
        i = self._check(eq_id)
        m = self.model
        m.eq_obj1id[i] = body1
        m.eq_obj2id[i] = body2
        m.eq_data[i] = row
        wake_body(m, data, body1)
        wake_body(m, data, body2)
        data.eq_active[i] = 1
        return i

    def attach_current(
        self,
        data: mujoco.MjData,
        body1: int | str,
        body2: int | str,
        eq_id: int | None = None,
    ) -> int:
        """Weld body2 to body1 where it is now (anchored at body2's origin); the weld id.

        Runs ``mj_kinematics`` first: after ``mj_step`` the body poses are those before the
        integration, and a moving part would jump by v * dt.
        """
        b1, b2 = self._body(body1), self._body(body2)
        mujoco.mj_kinematics(self.model, data)
        rel = Pose.of_body(data, b2).relative_to(Pose.of_body(data, b1))
        return self._set(data, eq_id, b1, b2, rel.pos, rel.quat)

    def attach_designed(
        self,
        data: mujoco.MjData,
        body1: int | str,
        body2: int | str,
        relpos: Sequence[float],
        relquat: Sequence[float],
        eq_id: int | None = None,
    ) -> int:
        """Weld body2 to body1 at a given pose of body2 in body1's frame; the weld id.

        The weld pulls body2 there: use it once a gate has passed, not across a gap.
        """
        return self._set(data, eq_id, self._body(body1), self._body(body2), relpos, relquat)

    def attach_at_site(
        self,
        data: mujoco.MjData,
        site: int | str,
        body2: int | str,
        eq_id: int | None = None,
    ) -> int:
        """Weld body2's origin onto a holder site (grasp_site, carry_site), keeping its
        current orientation relative to the site's body; the weld id.

        The part's centre snaps by its gate distance onto the site, so a part lifted off a
        support does not stay pressed into it (a weld at the resting pose keeps the contact
        penetration and drags the support's friction along).
        """
        model = self.model
        site_id = model.site(site).id if isinstance(site, str) else int(site)
        b1, b2 = int(model.site_bodyid[site_id]), self._body(body2)
        mujoco.mj_kinematics(model, data)
        frame1 = Pose.of_body(data, b1)
        site_pos = Pose.of_site(data, site_id).relative_to(frame1).pos
        rel = Pose.of_body(data, b2).relative_to(frame1)
        return self._set(data, eq_id, b1, b2, site_pos, rel.quat)

    def release(self, data: mujoco.MjData, eq_id: int) -> None:
        """Switch a weld off (its targets stay as they are until it is reused)."""
        i = self._check(eq_id)
        if data.eq_active[i]:
            wake_body(self.model, data, int(self.model.eq_obj1id[i]))
            wake_body(self.model, data, int(self.model.eq_obj2id[i]))
        data.eq_active[i] = 0

    def release_all(self, data: mujoco.MjData) -> None:
        for i in self.active_ids(data):
            self.release(data, i)


def relative_pose(data: mujoco.MjData, body1: int, body2: int) -> Pose:
    """Pose of body2 in body1's frame, from the current kinematics."""
    return Pose.of_body(data, body2).relative_to(Pose.of_body(data, body1))


def weld_error(model: mujoco.MjModel, data: mujoco.MjData, eq_id: int) -> tuple[float, float]:
    """How far an active weld is from its target: (metres at the anchor, degrees)."""
    b1, b2 = int(model.eq_obj1id[eq_id]), int(model.eq_obj2id[eq_id])
    row = model.eq_data[eq_id]
    frame1 = Pose.of_body(data, b1)
    anchor1 = frame1.pos + quat_to_mat(frame1.quat) @ row[3:6]
    frame2 = Pose.of_body(data, b2)
    anchor2 = frame2.pos + quat_to_mat(frame2.quat) @ row[0:3]
    target = Pose(anchor1, quat_mul(frame1.quat, row[6:10]))
    return float(np.linalg.norm(anchor2 - anchor1)), rotation_angle_deg(target, frame2)
