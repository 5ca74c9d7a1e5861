"""Arm IK: reach every link and connector pose of a two-plane truss from outside its footprint.

Structure: vertical truss planes at y = 0 and y = 0.5 spanning x in [0, 3], z in [0, 2];
links of 0.5 m along x or z, diagonals of 0.707 m in x-z, cross links along y; hubs at nodes.
The base must stay outside the box x in [-0.1, 3.1], y in [-0.1, 0.6].
"""

from __future__ import annotations

import math
import time

import mujoco
import numpy as np
import pytest

from trussim.controllers.ik import IK_JOINTS, ArmIK, Footprint, IKRequest, IKSolution
from trussim.errors import SceneError
from trussim.models.robots import ASSEMBLER, BASE_RADIUS, robots_only_model

FOOTPRINT = Footprint(-0.1, 3.1, -0.1, 0.6)
S2 = 1 / math.sqrt(2)


def structure_targets() -> list[tuple[str, tuple[float, float, float], tuple | None]]:
    """~30 grasp targets: (kind, grasp position = part centre, link axis or None)."""
    targets = []
    for y in (0.0, 0.5):
        for x, z in [(0.25, 0.0), (2.75, 0.0), (1.25, 2.0), (0.25, 1.0), (2.75, 2.0)]:
            targets.append(("side-x", (x, y, z), (1.0, 0.0, 0.0)))
        for x, z in [(0.0, 0.25), (3.0, 1.75), (1.5, 1.25)]:
            targets.append(("side-z", (x, y, z), (0.0, 0.0, 1.0)))
        for x, z, axis in [
            (0.25, 0.25, (S2, 0, S2)),
            (2.75, 1.75, (-S2, 0, S2)),
            (1.25, 1.25, (S2, 0, -S2)),
        ]:
            targets.append(("diagonal", (x, y, z), axis))
    for x, z in [(0.0, 0.0), (1.5, 1.0), (3.0, 2.0), (2.0, 0.5)]:
        targets.append(("cross-y", (x, 0.25, z), (0.0, 1.0, 0.0)))
    for x, y, z in [
        (0.0, 0.0, 0.0),
        (3.0, 0.5, 2.0),
        (1.5, 0.5, 0.0),
        (1.0, 0.0, 2.0),
        (2.5, 0.5, 1.0),
        (3.0, 0.0, 0.5),
    ]:
        targets.append(("connector", (x, y, z), None))
    return targets


TARGETS = structure_targets()


@pytest.fixture(scope="module")
def ik() -> ArmIK:
    return ArmIK(1)


@pytest.fixture(scope="module")
def approaches(ik: ArmIK) -> list:
    out = []
    start = time.perf_counter()
    for _, pos, axis in TARGETS:
        out.append(ik.approach_base_pose(pos, axis, FOOTPRINT))
    per_target = (time.perf_counter() - start) / len(TARGETS)
    print(f"\napproach_base_pose + IK: {1000 * per_target:.2f} ms per target")
    return out


def arm_limits(ik: ArmIK) -> tuple[np.ndarray, np.ndarray]:
    ids = [ik.model.joint(j).id for j in ik.names.assemblers[0].arm_joints]
    return ik.model.jnt_range[ids, 0], ik.model.jnt_range[ids, 1]


def axis_errors(rotation: np.ndarray, axis: tuple | None) -> tuple[float, float]:
    """(site x vs link axis, 90 deg - angle(approach z, link axis)), degrees, sign-free."""
    if axis is None:
        return 0.0, 0.0
    a = np.asarray(axis) / np.linalg.norm(axis)
    along = math.degrees(math.acos(min(1.0, abs(rotation[:, 0] @ a))))
    perpendicular = math.degrees(math.asin(min(1.0, abs(rotation[:, 2] @ a))))
    return along, perpendicular


def test_structure_has_about_thirty_targets() -> None:
    kinds = {kind for kind, _, _ in TARGETS}
    assert kinds == {"side-x", "side-z", "diagonal", "cross-y", "connector"}
    assert 28 <= len(TARGETS) <= 36
    heights = [pos[2] for _, pos, _ in TARGETS]
    assert min(heights) == 0.0 and max(heights) == 2.0


@pytest.mark.parametrize("index", range(len(TARGETS)), ids=[f"{k}{p}" for k, p, _ in TARGETS])
def test_ik_reaches_target_from_outside_footprint(ik: ArmIK, approaches, index: int) -> None:
    _, pos, axis = TARGETS[index]
    approach = approaches[index]
    x, y, _ = approach.base_pose
    dx = max(FOOTPRINT.xmin - x, 0.0, x - FOOTPRINT.xmax)
    dy = max(FOOTPRINT.ymin - y, 0.0, y - FOOTPRINT.ymax)
    assert math.hypot(dx, dy) >= BASE_RADIUS, "chassis overlaps the structure footprint"
    solution = approach.solution
    assert solution.converged
    assert solution.position_error < 0.002
    site_pos, rotation = ik.grasp_pose(np.concatenate([approach.base_pose, solution.q_targets]))
    assert np.linalg.norm(site_pos - pos) < 0.002
    along, perpendicular = axis_errors(rotation, axis)
    assert along < 2.0 and perpendicular < 2.0
    assert solution.axis_error_deg == pytest.approx(along, abs=1e-3)
    lo, hi = arm_limits(ik)
    assert np.all(solution.q_targets >= lo - 1e-9) and np.all(solution.q_targets <= hi + 1e-9)


def test_physics_tracks_ik_targets(approaches) -> None:
    """Start at home, command the IK targets, hold the base pose: site within 5 mm in 2 s.

    The controller layer holds the base with a position loop on the velocity actuators; the
    test does the same (without it the arm's swing shifts the base by up to ~9 mm).
    """
    worst = 0.0
    report = []
    for (kind, pos, axis), approach in zip(TARGETS, approaches, strict=True):
        model, names = robots_only_model(1, 0, [approach.base_pose])
        robot = names.assemblers[0]
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, model.key(names.home_key).id)
        for actuator, q in zip(robot.arm_actuators, approach.solution.q_targets, strict=True):
            data.ctrl[model.actuator(actuator).id] = q
        base_qadr = [model.joint(j).qposadr[0] for j in robot.base_joints]
        base_act = [model.actuator(a).id for a in robot.base_actuators]
        for _ in range(round(2.0 / model.opt.timestep)):
            data.ctrl[base_act] = np.clip(
                5.0 * (np.array(approach.base_pose) - data.qpos[base_qadr]), -1.0, 1.0
            )
            mujoco.mj_step(model, data)
        site = data.site(robot.grasp_site)
        error = float(np.linalg.norm(site.xpos - pos))
        along, perpendicular = axis_errors(site.xmat.reshape(3, 3), axis)
        worst = max(worst, error)
        report.append(f"{kind} {pos}: {1000 * error:.2f} mm, axis {along:.2f} deg")
        assert all(data.warning[i].number == 0 for i in range(len(data.warning)))
        assert error < 0.005, report[-1]
        assert along < 2.0 and perpendicular < 2.0, report[-1]
    print("\n" + "\n".join(report) + f"\nworst physics error {1000 * worst:.2f} mm")


def test_ik_converges_from_random_starts(ik: ArmIK, approaches) -> None:
    rng = np.random.default_rng(7)
    lo, hi = arm_limits(ik)
    costs, iterations = [], []
    for trial in range(40):
        index = int(rng.integers(len(TARGETS)))
        _, pos, axis = TARGETS[index]
        q = np.concatenate([approaches[index].base_pose, rng.uniform(lo, hi)])
        solution = ik.solve(pos, axis, q, 200)
        costs.append(ik.last_solve_seconds)
        iterations.append(solution.iterations)
        assert solution.converged, (trial, pos, q)
    print(
        f"\nrandom starts: {1000 * np.mean(costs):.2f} ms mean, {1000 * np.max(costs):.2f} ms"
        f" max per solve, {np.mean(iterations):.1f} iterations mean"
    )


def test_solve_cost_from_home(ik: ArmIK, approaches) -> None:
    costs = []
    for (_, pos, axis), approach in zip(TARGETS, approaches, strict=True):
        q = np.concatenate([approach.base_pose, ASSEMBLER.home_arm_qpos])
        ik.solve(pos, axis, q, 200)
        costs.append(ik.last_solve_seconds)
    print(f"\nsolve from home: {1000 * np.mean(costs):.2f} ms mean per solve")


def test_solution_unpacks_and_leaves_base_alone(ik: ArmIK, approaches) -> None:
    _, pos, axis = TARGETS[0]
    q = np.concatenate([approaches[0].base_pose, ASSEMBLER.home_arm_qpos])
    solution = ik.solve(pos, axis, q)
    q_targets, error, converged = solution
    assert isinstance(solution, IKSolution)
    assert q_targets.shape == (len(ASSEMBLER.arm_joints),)
    assert converged and error == solution.position_error
    config_q = ik.configuration.q
    base = [
        ik.model.joint(ik.names.assemblers[0].prefix + j).qposadr[0] for j in ASSEMBLER.base_joints
    ]
    np.testing.assert_allclose(config_q[base], approaches[0].base_pose)


def test_solve_many_matches_single_solves(approaches) -> None:
    ik4 = ArmIK(4)
    picks = [0, 7, 22, 27]
    requests = []
    for robot, index in enumerate(picks):
        _, pos, axis = TARGETS[index]
        requests.append(
            IKRequest(
                robot,
                np.array(pos),
                None if axis is None else np.array(axis),
                np.concatenate([approaches[index].base_pose, ASSEMBLER.home_arm_qpos]),
            )
        )
    solutions = ik4.solve_many(requests)
    print(f"\nsolve_many, 4 robots in one QP: {1000 * ik4.last_solve_seconds:.2f} ms")
    for robot, (index, solution) in enumerate(zip(picks, solutions, strict=True)):
        assert solution.converged
        q = np.concatenate([approaches[index].base_pose, solution.q_targets])
        pos, _ = ik4.grasp_pose(q, robot=robot)
        assert np.linalg.norm(pos - TARGETS[index][1]) < 0.002


def test_reaches_deliverer_carry_site() -> None:
    """An assembler parked beside a deliverer picks a link off its cradle."""
    model, names = robots_only_model(1, 1, [(0.0, -0.85, math.pi / 2), (0.0, 0.0, 0.0)])
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(names.home_key).id)
    mujoco.mj_forward(model, data)
    carry = data.site(names.deliverers[0].carry_site)
    target, link_axis = carry.xpos.copy(), carry.xmat.reshape(3, 3)[:, 0].copy()
    ik = ArmIK(1)
    q = np.concatenate([[0.0, -0.85, math.pi / 2], ASSEMBLER.home_arm_qpos])
    q_targets, error, converged = ik.solve(target, link_axis, q)
    assert converged and error < 0.002
    robot = names.assemblers[0]
    for actuator, value in zip(robot.arm_actuators, q_targets, strict=True):
        data.ctrl[model.actuator(actuator).id] = value
    mujoco.mj_step(model, data, nstep=1000)
    assert np.linalg.norm(data.site(robot.grasp_site).xpos - target) < 0.005


def test_unreachable_and_bad_requests() -> None:
    ik = ArmIK(1)
    q = np.concatenate([[0.0, -1.0, math.pi / 2], ASSEMBLER.home_arm_qpos])
    far = ik.solve((0.0, 0.0, 4.0), None, q, 100)
    assert not far.converged and far.position_error > 0.5
    with pytest.raises(SceneError):
        ik.approach_base_pose((1.0, 0.25, 4.0), None, FOOTPRINT, max_iters=60)
    with pytest.raises(SceneError):
        ik.solve((0.0, 0.0, 1.0), None, q, robot=1)
    with pytest.raises(SceneError):
        ik.solve((0.0, 0.0, 1.0), None, q[:5])
    with pytest.raises(SceneError):
        ik.solve((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), q)
    assert len(IK_JOINTS) == 9
