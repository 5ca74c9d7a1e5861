"""How a physics build ends and what it hands back: the faults the world itself sees at each
tick (MuJoCo's warnings, a stall, the time limit), the recorded frames, and the result with
its summary."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from trussim.envs.coverage_run import CoverageRun
from trussim.envs.failures import failure_summary
from trussim.envs.summary import BuildFacts, reconfiguration_summary, shared_summary
from trussim.envs.trace import algorithm_row, trace_arrays
from trussim.envs.world import GO_ON, Step
from trussim.models.scene import Scene

if TYPE_CHECKING:
    from trussim.envs.physics.world import PhysicsWorld

BAD_STATE = "fault: MuJoCo reported a bad state (NaN or bad acceleration)"


@dataclass
class PhysicsResult:
    summary: dict
    events: list[dict]
    trace: dict[str, np.ndarray]
    states: dict[str, np.ndarray]
    """states.npz (:mod:`trussim.envs.states`)"""
    scene_mjb: bytes
    """The model as the first step saw it: the run folder's scene.mjb"""
    final_pose: dict
    timing: dict
    coverage: CoverageRun
    scene: Scene


class BuildEnd:
    """Watches one build for its end and records its frames (trace rows, states)."""

    def __init__(self, world: PhysicsWorld):
        self.world = world
        cfg = world.config
        self.record_every = max(1, round(1.0 / (cfg.record_rate * world.params.control.dt)))
        W = mujoco.mjtWarning
        d = world.data
        self.bad_state = [d.warning[w] for w in (W.mjWARN_BADQPOS, W.mjWARN_BADQVEL,
                                                 W.mjWARN_BADQACC)]
        self.rows: list[dict] = []
        self.prev_parts: np.ndarray | None = None
        self.max_part_speed = 0.0
        self.finished_at: float | None = None
        #: the standing parts' bodies, and their positions settle_delay after the last
        #: placement (a part just returned to the depot may still roll: not counted)
        self.settled: np.ndarray | None = None
        self.settle_start: np.ndarray | None = None

    def _row(self, data: mujoco.MjData) -> dict:
        w = self.world
        positions = np.array([[data.qpos[a[0]], data.qpos[a[1]]]
                              for a in (r.base_qpos_adr for r in w.scene.robot_indices)])
        masses, H = w.masses_now()
        return algorithm_row(float(data.time), positions, w.assembler_agents,
                             w.deliverer_agents, w.centres, masses, H, w.ledger)

    def record(self, tick: int) -> None:
        """Every record_every ticks: a trace row, a states frame, the parts' top speed."""
        if tick % self.record_every:
            return
        w = self.world
        parts_xyz = w.parts.positions()
        if self.prev_parts is not None:
            moving = np.linalg.norm(parts_xyz - self.prev_parts, axis=1).max()
            self.max_part_speed = max(self.max_part_speed, moving / (
                self.record_every * w.params.control.dt))
        self.prev_parts = parts_xyz
        self.rows.append(self._row(w.data))
        w.crew.recorder.frame(tick, w.data)

    def check(self, tick: int) -> Step:
        """After the tick's physics steps. MuJoCo flags a bad position, velocity or
        acceleration itself (and resets the state): checked every tick; any other warning
        and finiteness every second."""
        w = self.world
        d, cfg = w.data, w.config
        now = float(d.time)
        reason = None
        if any(x.number > 0 for x in self.bad_state):
            reason = BAD_STATE
        elif tick % 50 == 0:
            if not np.isfinite(d.qpos).all():
                reason = BAD_STATE
            for k in range(len(d.warning)):
                if d.warning[k].number > 0 and reason is None:
                    reason = f"fault: MuJoCo warning {mujoco.mjtWarning(k).name}"
        if reason is None and now - w.crew.journal.last_progress > cfg.stall_time:
            reason = f"stalled: nothing picked up, handed over or placed for " \
                     f"{cfg.stall_time:.0f} s"
        if reason is None and now > cfg.max_time:
            reason = f"max-time: {cfg.max_time} s of simulated time reached"
        if reason is not None:
            return Step(True, reason)
        if w.ledger.all_placed() and self.finished_at is None and w.pending is None:
            self.finished_at = now
        if (self.finished_at is not None and self.settle_start is None
                and now - self.finished_at >= w.params.placement.settle_delay):
            self.settled = w.parts.bodies[np.flatnonzero(w.ledger.slot != -1)]
            self.settle_start = w.data.xpos[self.settled].copy()
        if self.finished_at is not None and now - self.finished_at >= cfg.settle_time:
            return Step(True, None)
        return GO_ON

    def result(self, reason: str | None, tick: int) -> PhysicsResult:
        w = self.world
        faulted = any(x.number > 0 for x in self.bad_state)
        report = self._probe() if faulted else w.data
        self.rows.append(self._row(report))
        w.crew.recorder.frame(tick, report)
        wall = time.perf_counter() - w.wall0
        if not faulted:
            mujoco.mj_forward(w.model, w.data)
        final_pose, max_pos_err, max_ang_err = w.crew.structure.final_pose(report)
        settle_move = None
        if self.settle_start is not None:
            end = report.xpos[self.settled]
            settle_move = float(np.linalg.norm(end - self.settle_start, axis=1).max())
        summary = self._summary(reason, report, max_pos_err, max_ang_err, settle_move, tick)
        timing = {"wall_s": wall, "steps_per_s": summary["physics_steps"] / max(wall, 1e-9),
                  "realtime_factor": float(report.time) / max(wall, 1e-9),
                  "max_part_speed_seen": self.max_part_speed}
        crew = w.crew
        return PhysicsResult(summary, crew.journal.log.events,
                             trace_arrays(self.rows, w.coverage_run), crew.recorder.arrays(),
                             crew.recorder.scene_mjb, final_pose, timing, w.coverage_run,
                             w.scene)

    def _probe(self) -> mujoco.MjData:
        w = self.world
        probe = mujoco.MjData(w.model)
        qpos, t = w.crew.last_good
        probe.qpos[:] = qpos
        probe.time = t
        probe.eq_active[:] = w.data.eq_active
        mujoco.mj_kinematics(w.model, probe)
        return probe

    def _summary(self, reason: str | None, report: mujoco.MjData, max_pos_err: float,
                 max_ang_err: float, settle_move: float | None, tick: int) -> dict:
        w = self.world
        cfg = w.config
        now = float(report.time)
        completed = reason is None and w.ledger.all_placed()
        errors = w.crew.placing.tally.errors
        coverage = w.coverage_run
        facts = BuildFacts(
            "physics", w.truss.name, cfg.policy, w.rules.order, cfg.assemblers,
            cfg.deliverers, round((self.finished_at if self.finished_at else now), 6),
            coverage, coverage.final_cost, w.ledger, len(w.deviations), w.travel,
            w.initial_deviation, max(w.deviations) if w.deviations else None,
            float(w.density.weights.mean()), max(w.count_deviations, default=None))
        tally = w.crew.placing.tally
        return {
            **shared_summary(facts, completed, reason),
            "max_position_error_mm": round(1e3 * max_pos_err, 4),
            "max_angle_error_deg": round(max_ang_err, 4),
            "max_placement_gate_error_mm": round(1e3 * max((e[0] for e in errors),
                                                           default=0.0), 4),
            "settle_movement_mm": None if settle_move is None else round(1e3 * settle_move, 4),
            "reach_corrections": tally.reach_corrections,
            "stand_changes": tally.stand_changes,
            "placements_given_up": tally.given_up,
            "simulated_time": round(now, 6),
            "physics_steps": tick * w.params.control.substeps,
            **failure_summary(w.failures, self.rows, {i: at for i, at in w.failing.items()
                                                      if i < cfg.assemblers},
                              cfg.assemblers, w.ledger.spares),
            **({} if w.rebuild is None else {"reconfiguration": self._rebuild_summary()}),
        }

    def _rebuild_summary(self) -> dict:
        """A reconfiguration's parts, and how far its removals moved what stood."""
        w = self.world
        removal = w.crew.removing.tally
        drifts = removal.drifts
        return {**reconfiguration_summary(w.rebuild, w.ledger, w.config.alpha),
                **({} if w.first_build_time is None else {
                    "built_first": True, "first_build_time": round(w.first_build_time, 6)}),
                "removals": len(drifts),
                "max_removal_drift_mm": round(1e3 * max(drifts, default=0.0), 4),
                "removals_over_drift_limit": sum(
                    d > w.params.removal.drift_limit for d in drifts),
                "asleep_at_drift_check": removal.asleep, "removals_refused": removal.refused}


def owners(m: mujoco.MjModel, scene: Scene, slot_keys: list[str]
           ) -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    """Whose each qpos, qvel and control entry is (a robot, a part, or the scene), for the
    health check's reasons."""
    root_name = {}
    for r in scene.robot_indices:
        root_name[int(m.body_rootid[r.base_body_id])] = f"{r.kind}{r.index}"
    for key in slot_keys:
        root_name[int(m.body_rootid[scene.parts[key].body_id])] = f"part {key}"
    qpos = ["the scene"] * m.nq
    dof = ["the scene"] * m.nv
    joint = []
    for j in range(m.njnt):
        name = root_name.get(int(m.body_rootid[m.jnt_bodyid[j]]), "the scene")
        joint.append(name)
        q0 = int(m.jnt_qposadr[j])
        q1 = int(m.jnt_qposadr[j + 1]) if j + 1 < m.njnt else m.nq
        v0 = int(m.jnt_dofadr[j])
        v1 = int(m.jnt_dofadr[j + 1]) if j + 1 < m.njnt else m.nv
        qpos[q0:q1] = [name] * (q1 - q0)
        dof[v0:v1] = [name] * (v1 - v0)
    act = [joint[int(m.actuator_trnid[a, 0])] if m.actuator_trntype[a] == 0 else "the scene"
           for a in range(m.nu)]
    return tuple(qpos), tuple(dof), tuple(act)
