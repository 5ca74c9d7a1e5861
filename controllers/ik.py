"""Arm inverse kinematics for the assemblers, on mink (the only controllers module on mujoco).

The IK runs on a robots-only model (assemblers, no parts), so one solve costs a fraction of a
millisecond per iteration whatever the world holds. Only the lift and arm joints are solved:
the base joints (driven by the controller layer through velocity commands) and the fingers are
frozen with equality constraints.

Targets: a grasp-site position plus either a link axis (grasping a round link: the site's x
axis must lie along the link, so the approach axis z is perpendicular to it, and the roll about
the link is free) or nothing (grasping a connector hub: position only). A soft approach
preference (default: from the robot's side, from above near the ground) picks the roll; it is
dropped for the final iterations so it never biases the converged pose.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import mink
import numpy as np

from trussim.errors import SceneError
from trussim.models.robots import (
    ASSEMBLER,
    BASE_RADIUS,
    AssemblerNames,
    robots_only_spec,
)

IK_JOINTS = ASSEMBLER.base_joints + ASSEMBLER.arm_joints
"""Order of ``q_current`` per robot: base (x, y, yaw) then the arm joints."""

_STALL_ITERS = 12

LOW_TARGET_HEIGHT = 0.35
"""Below this height (m) the default approach is from above."""

_MAX_STEP = {  # per-iteration step limits (m or rad): keep Newton steps in the linear regime
    "lift": 0.25,
    "shoulder_yaw": 0.5,
    "shoulder_pitch": 0.4,
    "elbow": 0.5,
    "wrist_pitch": 0.6,
    "wrist_roll": 0.8,
}


@dataclass(frozen=True)
class Footprint:
    """Axis-aligned box (world x/y, m) a robot base must stay out of, e.g. a structure."""

    xmin: float
    xmax: float
    ymin: float
    ymax: float


@dataclass(frozen=True)
class IKRequest:
    """One assembler's target for :meth:`ArmIK.solve_many`."""

    robot: int
    target_pos: np.ndarray
    link_axis: np.ndarray | None
    q_current: np.ndarray
    """Joint positions in :data:`IK_JOINTS` order (9 values)."""
    approach: np.ndarray | None = None
    """Preferred approach direction (world, soft); None picks a default."""
    site_axis: np.ndarray | None = None
    """The axis, in the grasp site's frame, to lay along ``link_axis`` (default: site x).
    For a part already in the hand: its own axis as the hand holds it."""


@dataclass(frozen=True)
class IKSolution:
    """Arm targets and the residual errors; unpacks as ``(q_targets, position_error, ok)``."""

    q_targets: np.ndarray
    """Lift + arm joint targets in ``AssemblerNames.arm_joints`` order, within limits."""
    position_error: float
    """Grasp-site distance to the target (m)."""
    axis_error_deg: float
    """Angle between the site x axis and the link axis, sign-free (0 for connectors)."""
    converged: bool
    iterations: int

    def __iter__(self) -> Iterator:
        return iter((self.q_targets, self.position_error, self.converged))


@dataclass(frozen=True)
class Approach:
    """A base pose outside a footprint and the IK solution from it."""

    base_pose: tuple[float, float, float]
    solution: IKSolution


@dataclass
class _RobotIK:
    names: AssemblerNames
    qadr: np.ndarray
    """qpos addresses of the 9 IK joints."""
    arm_dofs: list[int]
    frozen_dofs: list[int]
    frame_task: mink.FrameTask
    axis_task: mink.AxisAlignTask
    approach_task: mink.AxisAlignTask


class ArmIK:
    """Iterated differential IK (mink + daqp) for the lift and arm of ``n_assemblers`` robots.

    Robots are indexed 0..n-1 like ``assembler<i>/`` in the world. Tolerances are the
    convergence thresholds of :meth:`solve`.
    """

    def __init__(
        self,
        n_assemblers: int = 1,
        *,
        position_tolerance: float = 5e-4,
        axis_tolerance_deg: float = 0.5,
        solver: str = "daqp",
        settle_step: float = 2e-3,
    ) -> None:
        if n_assemblers < 1:
            raise SceneError("ArmIK needs at least one assembler")
        spec, names = robots_only_spec(n_assemblers, 0, _ik_spawn_poses(n_assemblers))
        for eq in list(spec.equalities):  # finger coupling: not needed, and slows mink
            spec.delete(eq)
        self.model = spec.compile()
        self.names = names
        self.position_tolerance = position_tolerance
        self.axis_tolerance_deg = axis_tolerance_deg
        self.solver = solver
        self.settle_step = settle_step
        self.configuration = mink.Configuration(self.model)
        self._limits = [
            mink.ConfigurationLimit(self.model, gain=0.95),
            mink.VelocityLimit(
                self.model,
                {
                    robot.prefix + short: step
                    for robot in names.assemblers
                    for short, step in _MAX_STEP.items()
                },
            ),
        ]
        self._robots = [self._make_robot(robot) for robot in names.assemblers]
        self._posture = mink.PostureTask(self.model, cost=0.0)
        self.last_solve_seconds = 0.0

    def _make_robot(self, names: AssemblerNames) -> _RobotIK:
        model = self.model
        joints = names.base_joints + names.arm_joints
        qadr = np.array([model.jnt_qposadr[model.joint(j).id] for j in joints])
        arm_dofs = [int(model.jnt_dofadr[model.joint(j).id]) for j in names.arm_joints]
        frozen = [
            int(model.jnt_dofadr[model.joint(j).id])
            for j in names.base_joints + names.finger_joints
        ]
        frame_task = mink.FrameTask(
            names.grasp_site, "site", position_cost=1.0, orientation_cost=0.0, lm_damping=1e-3
        )
        axis_task = mink.AxisAlignTask(names.grasp_site, "site", axis=(1.0, 0.0, 0.0), cost=0.5)
        approach_task = mink.AxisAlignTask(
            names.grasp_site, "site", axis=(0.0, 0.0, 1.0), cost=0.05
        )
        return _RobotIK(names, qadr, arm_dofs, frozen, frame_task, axis_task, approach_task)

    # ------------------------------------------------------------------ kinematics helpers

    def grasp_pose(self, q: Sequence[float], robot: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """World position and rotation matrix of ``robot``'s grasp site at joints ``q`` (9)."""
        r = self._robots[robot]
        qpos = self.model.qpos0.copy()
        qpos[r.qadr] = np.asarray(q, dtype=float)
        self.configuration.update(qpos)
        site = self.configuration.data.site(r.names.grasp_site)
        return site.xpos.copy(), site.xmat.reshape(3, 3).copy()

    @staticmethod
    def default_approach(
        target_pos: np.ndarray, link_axis: np.ndarray | None, base_xy: np.ndarray
    ) -> np.ndarray | None:
        """Approach from the robot's side, slightly down; straight down near the ground.

        Near the ground the finger tips (which end at the grasp site) then stay above it.
        """
        horizontal = np.asarray(target_pos[:2], dtype=float) - np.asarray(base_xy, dtype=float)
        norm = np.linalg.norm(horizontal)
        h = np.append(horizontal / norm, 0.0) if norm > 1e-6 else np.zeros(3)
        low = target_pos[2] < LOW_TARGET_HEIGHT
        candidates = [np.array([0.0, 0.0, -1.0]), h] if low else [h + np.array([0.0, 0.0, -0.3])]
        for preferred in candidates:
            if link_axis is not None:
                axis = _unit(link_axis)
                preferred = preferred - preferred.dot(axis) * axis
            n = np.linalg.norm(preferred)
            if n > 0.1:
                return preferred / n
        return None

    # ------------------------------------------------------------------------------ solves

    def solve(
        self,
        target_pos: Sequence[float],
        link_axis: Sequence[float] | None,
        q_current: Sequence[float],
        max_iters: int = 200,
        *,
        robot: int = 0,
        approach: Sequence[float] | None = None,
        site_axis: Sequence[float] | None = None,
    ) -> IKSolution:
        """Joint targets that put ``robot``'s grasp site on the target (see module doc)."""
        request = IKRequest(
            robot,
            np.asarray(target_pos, dtype=float),
            None if link_axis is None else np.asarray(link_axis, dtype=float),
            np.asarray(q_current, dtype=float),
            None if approach is None else np.asarray(approach, dtype=float),
            None if site_axis is None else np.asarray(site_axis, dtype=float),
        )
        return self.solve_many([request], max_iters)[0]

    def solve_many(self, requests: Sequence[IKRequest], max_iters: int = 200) -> list[IKSolution]:
        """Solve several robots' targets in one QP per iteration (robots are independent).

        Each robot starts from its ``q_current``; a robot that does not converge (a local
        minimum, a joint limit in the way) is retried from a few canonical seeds facing the
        target. ``max_iters`` bounds each attempt. Robots without a request are frozen.
        """
        start = time.perf_counter()
        if len({r.robot for r in requests}) != len(requests):
            raise SceneError("at most one IK request per robot")
        for req in requests:
            if not 0 <= req.robot < len(self._robots):
                raise SceneError(f"no assembler {req.robot} in this IK (has {len(self._robots)})")
            if np.shape(req.q_current) != (len(IK_JOINTS),):
                raise SceneError(f"q_current needs {len(IK_JOINTS)} values in {IK_JOINTS}")
        best = self._iterate(requests, max_iters)
        seeds = {req.robot: self._seeds(req) for req in requests}
        for attempt in range(max(len(s) for s in seeds.values()) if seeds else 0):
            retry = [
                dataclasses.replace(req, q_current=seeds[req.robot][attempt])
                for req, sol in zip(requests, best, strict=True)
                if not sol.converged and attempt < len(seeds[req.robot])
            ]
            if not retry:
                break
            again = {
                req.robot: sol
                for req, sol in zip(retry, self._iterate(retry, max_iters), strict=True)
            }
            for i, req in enumerate(requests):
                sol = again.get(req.robot)
                if sol is not None and _better(sol, best[i]):
                    best[i] = dataclasses.replace(
                        sol, iterations=sol.iterations + best[i].iterations
                    )
        self.last_solve_seconds = time.perf_counter() - start
        return best

    def _seeds(self, req: IKRequest) -> list[np.ndarray]:
        """Restart postures: shoulder facing the target, lift near its height, two rolls."""
        names = self._robots[req.robot].names
        x, y, yaw = (float(v) for v in req.q_current[:3])
        c, s = math.cos(yaw), math.sin(yaw)
        d = np.asarray(req.target_pos[:2], dtype=float) - (x, y)
        local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
        sx, _, sz = names.shoulder_offset
        yaw_t = float(np.clip(math.atan2(local[1], local[0] - sx), -2.9, 2.9))
        lift_t = float(np.clip(req.target_pos[2] - sz + 0.1, *names.lift_range))
        arms = [
            (lift_t, yaw_t, -0.6, 1.6, 0.6, 0.0),
            (lift_t, yaw_t, -0.6, 1.6, 0.6, math.pi / 2),
            (*names.home_arm_qpos[:1], yaw_t, *names.home_arm_qpos[2:]),
        ]
        return [np.concatenate([req.q_current[:3], arm]) for arm in arms]

    def _iterate(self, requests: Sequence[IKRequest], max_iters: int) -> list[IKSolution]:
        """One attempt: iterate from each request's ``q_current`` (see :meth:`solve_many`)."""
        qpos = self.model.qpos0.copy()
        for req in requests:
            qpos[self._robots[req.robot].qadr] = np.asarray(req.q_current, dtype=float)
        qpos = self._clip(qpos)
        config = self.configuration
        config.update(qpos)

        active: dict[int, IKRequest] = {req.robot: req for req in requests}
        axis_dir = self._set_targets(active, qpos)

        iterations = dict.fromkeys(active, 0)
        done: set[int] = set()
        # Shaping (approach preference, posture damping) until the step settles, then the
        # primary tasks alone until the tolerances are met.
        shaping = set(active)
        progress: dict[int, tuple[float, int]] = {}
        shaping_cap = max(1, max_iters // 3)
        for it in range(max_iters):
            todo = [i for i in active if i not in done]
            if not todo:
                break
            tasks: list = []
            frozen: list[int] = []
            posture_cost = np.zeros(self.model.nv)
            for index, r in enumerate(self._robots):
                if index not in todo:
                    frozen += r.frozen_dofs + r.arm_dofs
                    continue
                frozen += r.frozen_dofs
                tasks.append(r.frame_task)
                if axis_dir[index] is not None:
                    tasks.append(r.axis_task)
                if index in shaping and r.approach_task.cost[0] > 0:
                    tasks.append(r.approach_task)
                posture_cost[r.arm_dofs] = 1e-3 if index in shaping else 1e-4
            # Posture towards the current q: pure damping (no bias at the fixed point).
            self._posture.set_cost(posture_cost)
            self._posture.set_target(config.q)
            tasks.append(self._posture)
            constraints = [mink.DofFreezingTask(self.model, dof_indices=frozen)]
            v = mink.solve_ik(
                config,
                tasks,
                dt=1.0,
                solver=self.solver,
                damping=1e-6,
                limits=self._limits,
                constraints=constraints,
            )
            config.integrate_inplace(v, 1.0)
            for index in todo:
                iterations[index] = it + 1
                if index in shaping:
                    step = float(np.linalg.norm(v[self._robots[index].arm_dofs]))
                    if step < self.settle_step or it + 1 >= shaping_cap:
                        shaping.discard(index)
                    continue
                pos_err, ax_err = self._errors(index, active[index], axis_dir[index])
                if pos_err < self.position_tolerance and ax_err < self.axis_tolerance_deg:
                    done.add(index)
                    continue
                # Give up on a robot whose error has not dropped 10 % in _STALL_ITERS.
                metric = pos_err + 0.1 * math.radians(ax_err)
                best_metric, best_it = progress.get(index, (math.inf, it))
                if metric < 0.9 * best_metric:
                    progress[index] = (metric, it)
                elif it - best_it > _STALL_ITERS:
                    done.add(index)

        solutions = []
        for req in requests:
            r = self._robots[req.robot]
            pos_err, ax_err = self._errors(req.robot, req, axis_dir[req.robot])
            q_arm = config.q[r.qadr[3:]].copy()
            solutions.append(
                IKSolution(
                    q_arm,
                    pos_err,
                    ax_err,
                    pos_err < self.position_tolerance and ax_err < self.axis_tolerance_deg,
                    iterations[req.robot],
                )
            )
        return solutions

    def _set_targets(self, active: dict[int, IKRequest], qpos: np.ndarray
                     ) -> dict[int, np.ndarray | None]:
        """Each robot's frame, axis and approach tasks for its request; the link axis each
        aims at (signed to the side its grasp site already faces), None for a point."""
        config = self.configuration
        axis_dir: dict[int, np.ndarray | None] = {}
        for index, req in active.items():
            r = self._robots[index]
            r.frame_task.set_target(mink.SE3.from_translation(req.target_pos))
            local = np.array([1.0, 0.0, 0.0]) if req.site_axis is None else _unit(req.site_axis)
            r.axis_task.set_axis(local)
            site_x = config.data.site(r.names.grasp_site).xmat.reshape(3, 3) @ local
            if req.link_axis is not None:
                axis = _unit(req.link_axis)
                axis = axis if site_x.dot(axis) >= 0 else -axis
                r.axis_task.set_target(axis)
                axis_dir[index] = axis
            else:
                axis_dir[index] = None
            approach = req.approach
            if approach is None:
                base_xy = qpos[r.qadr[:2]]
                approach = self.default_approach(req.target_pos, req.link_axis, base_xy)
            if approach is not None:
                r.approach_task.set_target(approach)
            r.approach_task.set_cost(0.0 if approach is None else 0.05)
        return axis_dir

    def _errors(self, index: int, req: IKRequest, axis: np.ndarray | None) -> tuple[float, float]:
        site = self.configuration.data.site(self._robots[index].names.grasp_site)
        pos_err = float(np.linalg.norm(site.xpos - req.target_pos))
        if axis is None:
            return pos_err, 0.0
        local = np.array([1.0, 0.0, 0.0]) if req.site_axis is None else _unit(req.site_axis)
        cos = abs(float((site.xmat.reshape(3, 3) @ local).dot(axis)))
        return pos_err, math.degrees(math.acos(min(1.0, cos)))

    def _clip(self, qpos: np.ndarray) -> np.ndarray:
        """Clamp limited joints into range (physics may overshoot a limit slightly)."""
        model = self.model
        out = qpos.copy()
        limited = np.nonzero(model.jnt_limited)[0]
        adr = model.jnt_qposadr[limited]
        out[adr] = np.clip(out[adr], model.jnt_range[limited, 0], model.jnt_range[limited, 1])
        return out

    # ----------------------------------------------------------------------- base approach

    def approach_base_pose(
        self,
        target_pos: Sequence[float],
        link_axis: Sequence[float] | None,
        footprint: Footprint,
        *,
        robot: int = 0,
        q_arm: Sequence[float] | None = None,
        clearance: float = 0.05,
        standoff: float = 0.85,
        max_iters: int = 200,
    ) -> Approach:
        """A base pose (x, y, yaw) outside ``footprint`` from which the arm reaches the target.

        Candidates: the target pushed straight out through each side of the footprint (nearest
        side first) to ``standoff`` from the target, or just far enough to keep the chassis
        ``clearance`` off the box; the base faces the target. Each is checked with the IK from
        ``q_arm`` (default: home); the first that converges wins.
        """
        target = np.asarray(target_pos, dtype=float)
        names = self._robots[robot].names
        arm = np.asarray(names.home_arm_qpos if q_arm is None else q_arm, dtype=float)
        sides = [  # (outward normal, plane offset)
            (np.array([-1.0, 0.0]), -footprint.xmin),
            (np.array([1.0, 0.0]), footprint.xmax),
            (np.array([0.0, -1.0]), -footprint.ymin),
            (np.array([0.0, 1.0]), footprint.ymax),
        ]
        min_out = BASE_RADIUS + clearance
        candidates = []
        for normal, offset in sides:
            outside = float(normal.dot(target[:2]) - offset)  # < 0 inside the box
            needed = min_out - outside
            for dist in dict.fromkeys(
                (max(needed, standoff), max(needed, standoff - 0.2), max(needed, standoff + 0.2))
            ):
                candidates.append((needed, dist, normal))
        candidates.sort(key=lambda c: (round(c[0], 6), abs(c[1] - max(c[0], standoff))))
        best: Approach | None = None
        for _, dist, normal in candidates:
            xy = target[:2] + normal * dist
            if _inside(xy, footprint, min_out - 1e-9):
                continue
            yaw = math.atan2(target[1] - xy[1], target[0] - xy[0])
            q = np.concatenate([[xy[0], xy[1], yaw], arm])
            solution = self.solve(target, link_axis, q, max_iters, robot=robot)
            candidate = Approach((float(xy[0]), float(xy[1]), yaw), solution)
            if solution.converged:
                return candidate
            if best is None or solution.position_error < best.solution.position_error:
                best = candidate
        raise SceneError(
            f"no base pose outside {footprint} reaches {target.tolist()}"
            + (f" (best error {best.solution.position_error:.4f} m)" if best else "")
        )


def _ik_spawn_poses(n: int) -> tuple[tuple[float, float, float], ...]:
    return tuple((2.0 * i, 0.0, 0.0) for i in range(n))


def _better(a: IKSolution, b: IKSolution) -> bool:
    """Converged beats not converged; then the smaller position error wins."""
    if a.converged != b.converged:
        return a.converged
    return a.position_error < b.position_error


def _unit(v: Sequence[float]) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    n = np.linalg.norm(v)
    if n < 1e-9:
        raise SceneError("axis must be non-zero")
    return v / n


def _inside(xy: np.ndarray, box: Footprint, margin: float) -> bool:
    """Whether a disc of radius ``margin`` at ``xy`` overlaps the box."""
    dx = max(box.xmin - xy[0], 0.0, xy[0] - box.xmax)
    dy = max(box.ymin - xy[1], 0.0, xy[1] - box.ymax)
    return math.hypot(dx, dy) < margin
