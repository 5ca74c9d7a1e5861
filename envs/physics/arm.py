"""An assembler's arm as a skill: joint targets through mink IK, moved at a bounded rate.

The IK (:class:`trussim.controllers.ik.ArmIK`, one per assembler: each solve is a QP over one
robot's joints) gives joint targets; the arm's command walks toward them at the joint and
lift rates, and the arm is `ready` when it has got there, or as near as it gets.
"""

from __future__ import annotations

import mujoco
import numpy as np

from trussim.controllers.ik import ArmIK
from trussim.envs.physics.bodies import ArmState
from trussim.envs.physics.params import PhysicsParams
from trussim.models.parts import Pose
from trussim.models.scene import RobotIndex


class Arm:
    """One assembler's arm: its IK and its rate-limited command."""

    def __init__(self, robot: RobotIndex, data: mujoco.MjData, params: PhysicsParams):
        self.robot = robot
        self.data = data
        self.params = params.ik
        self.ik = ArmIK(1)
        rates = np.array([self.params.lift_rate] + [self.params.joint_rate] * 5)
        self.max_step = rates * params.control.dt
        q = self.q()
        self.state = ArmState(np.array(robot.names.home_arm_qpos, dtype=float), q, q.copy())

    def q(self) -> np.ndarray:
        """The arm's joint positions (lift and five joints) now."""
        return np.array([self.data.qpos[a] for a in self.robot.qpos_adr[3:9]])

    def aim(self, targets: np.ndarray) -> None:
        self.state.goal = targets

    def home(self) -> None:
        self.state.goal = self.state.home

    def ready(self, t: float) -> bool:
        """The arm has done its move: at its goal, or as near as it gets (held by the floor,
        say) for `settle_timeout`; the gates judge the result. (Taking an arm at rest short
        of its goal as done made placements slower: corrections from a still-creeping arm
        overshoot.)"""
        s = self.state
        if s.done_at is None or np.abs(s.command - s.goal).max() >= 1e-9:
            return False
        return (bool(np.abs(self.q() - s.goal).max() < self.params.settle_tol)
                or t - s.done_at > self.params.settle_timeout)

    def step(self, t: float) -> np.ndarray:
        """This tick's command: a bounded step toward the goal."""
        s = self.state
        s.command = s.command + np.clip(s.goal - s.command, -self.max_step, self.max_step)
        if np.abs(s.command - s.goal).max() >= 1e-9:
            s.done_at = None
        elif s.done_at is None:
            s.done_at = t
        return s.command

    def reach(self, target: np.ndarray, axis: np.ndarray | None, q9: np.ndarray,
              held_body: int | None = None, warm: np.ndarray | None = None
              ) -> tuple[np.ndarray, float]:
        """Arm targets that bring the held part's axis along `axis` at `target`, and the IK's
        position error (m): the IK aligns the part's own axis as the hand holds it (a grasp
        is gated on position only). With `warm` (the last targets), a short solve from there
        first, the full one from q9 only if that does not converge."""
        p = self.params
        site_axis = None
        if axis is not None and held_body is not None:
            site = Pose.of_site(self.data, self.robot.holder_site_id)
            site_axis = site.mat.T @ Pose.of_body(self.data, held_body).axis(0)
        if warm is not None:
            sol = self.ik.solve(target, axis, warm, p.correction_iters, site_axis=site_axis)
            # near enough for a correction (the gate is 5 mm, 3 deg): a full solve from
            # scratch, with its restarts, costs tens of times more
            if sol.converged or (sol.position_error < p.correction_pos_tol
                                 and sol.axis_error_deg < p.correction_axis_tol_deg):
                return sol.q_targets, sol.position_error
        sol = self.ik.solve(target, axis, q9, site_axis=site_axis)
        return sol.q_targets, sol.position_error
