"""The physics world: mobile manipulators build the structure in MuJoCo.

The same assembler and deliverer agents as the kinematic world decide, from the same
Observations, at the control rate (50 Hz, 5 physics steps of 4 ms). This module is the
robots' bodies: it turns each Command into motion (bases driven by velocity actuators along a
path around the structure and the depot, arms moved through mink IK, rate-limited), and
carries out the physical side of each action. Parts move only through physics: they rest in
the depot, ride a weld to a cradle or a hand, or are welded into the structure.

Attachments are welds behind proximity gates:
- pick-up at the depot and the hand-over grasp: a weld is made only when the carry site or
  the grasp site is within 1 cm of the part's grasp frame;
- hand-over: the part is welded to the assembler's hand, then the cradle lets go;
- placement: only when the part is within 5 mm and 3 degrees of its designed pose (the error,
  measured before the weld, goes in the `placed` event); then it is welded at its designed
  relative pose to every placed neighbour (links to their placed hubs, hubs to their placed
  links; loops must close, a weld tree alone sags), grounded hubs also to the world.

Arms do not touch parts (arm and part geoms are filtered; the IK plans no path around the
structure); bases touch each other, the ground, the depot and the parts.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import mujoco
import numpy as np

from trussim.controllers.assembler import AssemblerAgent
from trussim.controllers.construction import BuildRules
from trussim.controllers.coverage import CoverageParams, EqualMassCoverage, cost
from trussim.controllers.deliverer import POLICIES, DelivererAgent
from trussim.controllers.ik import ArmIK, Footprint
from trussim.controllers.messages import (
    AssemblerObservation,
    Command,
    DelivererObservation,
)
from trussim.controllers.navigation import Box, DriveParams, drive_command, plan_path, wrap
from trussim.envs import runner
from trussim.envs.coverage_run import CoverageRun, initial_deployment, run_coverage
from trussim.envs.ledger import DEPOT, PartLedger
from trussim.envs.runner import Interrupt
from trussim.envs.states import StateRecorder, Switch
from trussim.envs.summary import BuildFacts, EventLog, shared_summary
from trussim.envs.trace import algorithm_row, demand_deviation, trace_arrays
from trussim.envs.welds import WeldPool, grasp_gate, placement_gate
from trussim.envs.world import GO_ON, Progress, Quantity, Step, SteppedByClosures
from trussim.errors import ConfigError, InternalError
from trussim.models.density import target_density
from trussim.models.parts import Pose, align_x_axis
from trussim.models.robots import (
    ASSEMBLER,
    BASE_RADIUS,
    BIT_GROUND,
    BIT_PARTS,
    BIT_ROBOT,
    DELIVERER,
    TIMESTEP,
)
from trussim.models.scene import Scene, build_scene
from trussim.models.truss import Truss

CONTROL_DT = 0.02  # s: skills (bases, arms, gates) run at 50 Hz ...
DECIDE_EVERY = 5  # ... and the agents decide every 5th tick (10 Hz)
PHYSICS_SUBSTEPS = round(CONTROL_DT / TIMESTEP)  # physics steps per control tick
ARRIVE_TOL = 0.03  # m, base at its navigation goal
ARRIVE_YAW_TOL = math.radians(4.0)
DOCK_TOL = 0.006  # m: staging and dock poses at the depot are reached this precisely
DOCK_YAW_TOL = math.radians(0.7)
DOCK_SPEED = 0.3  # m/s at the depot
POSITION_GAIN = 4.0  # 1/s: a base's position loop on its last leg (a 3 cm stop in 0.8 s)
YAW_GAIN = 5.0  # 1/s
STAGING_PASS = 0.25  # m: a deliverer passes by its staging pose this close, then lines up ...
LINE_UP_TOL = 0.02  # m ... to this, and to LINE_UP_YAW_TOL, before it docks precisely
LINE_UP_YAW_TOL = math.radians(2.0)
BACKED_OUT = 0.5  # m out of a dock: the deliverer is clear of the depot and goes on
POINT_TOL = 0.25  # m: a deliverer at a sampled target t asks there; no need to stop on it
DEPOT_REACH = 1.5  # m around the depot's walls: a deliverer here is at the depot, ...
DEPOT_POINT_REACH = 2.0  # m ... as it is this near the depot point (its waiting places)
DRIVE_MARGIN = 0.9  # of a base's top speed and yaw rate that navigation uses
JOINT_RATE = 1.5  # rad/s, arm joint targets move at most this fast
LIFT_RATE = 0.4  # m/s
#: A bound on any end effector or carrier speed: the fastest base at its top speed, turning
#: at the highest yaw rate with the part 1.5 m from its axis, plus the lift and five arm joints
#: at their rates with the hand at most 1.2 m from each axis. Trace tests use it.
TOP_PART_SPEED = (max(DELIVERER.max_base_speed, ASSEMBLER.max_base_speed)
                  + max(DELIVERER.max_base_yaw_rate, ASSEMBLER.max_base_yaw_rate) * 1.5
                  + LIFT_RATE + 5 * JOINT_RATE * 1.2)
GRASP_GATE = 0.01  # m
PLACE_GATE = 0.005  # m
PLACE_ANGLE_GATE = 3.0  # degrees
SETTLE_DELAY = 1.0  # s after the last placement (its weld draws it the last mm to its
#                     design) before the structure's settle movement is measured
SETTLE_TOL = 0.03  # rad or m between an arm's joints and their targets at rest
ARM_SETTLE_TIMEOUT = 3.0  # s after its command arrived: an arm short of its targets is done
ROBOT_CLEARANCE = 0.75  # m between the base centres of a working assembler and any other
PARKED = 0.15  # m: a robot this close to its parking pose reports that pose as its position
PARKED_RANGE = 4.0  # m: assemblers nearer than this are obstacles for a path being planned
DELIVERER_LANE = 2.3  # m from the structure's footprint
CORRECTION_IK_ITERS = 40  # per IK attempt for a correction of a few mm from a warm start
CORRECTION_POS_TOL = 0.0015  # m, and ...
CORRECTION_AXIS_TOL = 1.0  # deg: a correction's IK result good enough to use
SCREEN_IK_ITERS = 60  # per IK attempt when screening a place to stand for reach
PLACE_TRIES = 12  # corrections of a reach before the assembler works from another place
# Correcting a reach by the measured miss, unbounded, ran away by metres for a part out of
# reach (12 tries of seconds each, each failing warm IK falling back to a full solve); at 3 cm
# a hub pressed in among its links late in the build ran out of places to stand (42 mm).
MISS_LIMIT = 0.10  # m: a part this far from its slot after a reach is out of reach from here
CORRECTION_MAX = 0.05  # m: the farthest a corrected target moves from the designed pose
IK_REACH_LIMIT = 0.03  # m: an IK that cannot get the hand nearer its target: out of reach
STAND_TRIES = 5  # places an assembler tries before the placement is a fault
DOCK_RETRIES = 3  # docks into one dispenser before a deliverer asks for another part
SHUN_TIME = 60.0  # s a part is left alone after a dock into its dispenser failed
STUCK_TIME = 6.0  # s without 5 cm of progress before a base steps aside
SIDE_STEP = 0.8  # m: how far a stuck base steps aside, times the steps in a row ...
SIDE_STEP_GROWTH = 4  # ... up to this many
DEPOT_DEPTH = 0.5  # m from a depot wall's mid-plane to the outer edge of its resting parts
DOCK_SEPARATION = 0.9  # m between the docks of two deliverers at the depot at once
DOCK_TIMEOUT = 6.0  # s for the last 0.7 m into a dock before backing out and retrying
HANDOVER_OFFSET = 0.85  # m between an assembler and the deliverer that meets it
HANDOVER_REACH = HANDOVER_OFFSET + 0.2  # m: farther apart, no hand-over is tried
MEET_ANGLES = tuple(math.radians(a) for a in (0.0, 50.0, -50.0, 95.0, -95.0))
STRUCTURE_CLEARANCE = 0.15  # m kept between a base and the structure's footprint


@dataclass(frozen=True)
class PhysicsConfig:
    assemblers: int = 4
    deliverers: int = 4
    policy: str = "local-max"
    order: str = "connected"
    comm_range: float = 10.0
    max_time: float = 3600.0  # s of simulated time
    stall_time: float = 240.0  # s without a pick-up, hand-over or placement: a fault
    settle_time: float = 10.0  # s simulated after the last placement: the structure must stand
    record_rate: float = 10.0  # Hz of states.npz
    coverage_steps: int = 3000
    max_retries: int = 3

    def __post_init__(self) -> None:
        if self.assemblers < 1 or self.deliverers < 1:
            raise ConfigError("the physics world needs at least one assembler and one "
                              f"deliverer, got {self.assemblers} + {self.deliverers}")
        if self.policy not in POLICIES:
            raise ConfigError(f"unknown policy {self.policy!r}; choose one of "
                              f"{', '.join(POLICIES)}")
        for name in ("max_time", "stall_time", "record_rate", "comm_range"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be positive, got {getattr(self, name)}")
        if self.settle_time < 0:
            raise ConfigError(f"settle_time must be >= 0, got {self.settle_time}")
        if self.order not in ("auto", "connected"):
            raise ConfigError(f"the physics world builds in connected order only (a part is "
                              f"welded to the parts already built), got order {self.order!r}; "
                              "choose auto or connected")


@dataclass
class _Nav:
    """A base's navigation: the agent goal it serves and the path to the matching pose."""

    key: tuple | None = None
    pose: np.ndarray | None = None  # (x, y, yaw or nan)
    path: list = field(default_factory=list)
    precise: bool = False  # dock-style final approach: slow, tight
    tol: float | None = None  # arrival tolerances other than the defaults of its kind
    yaw_tol: float | None = None

    def done(self, base: np.ndarray) -> bool:
        if self.pose is None:
            return True
        tol, yaw_tol = (DOCK_TOL, DOCK_YAW_TOL) if self.precise else (ARRIVE_TOL, ARRIVE_YAW_TOL)
        tol = tol if self.tol is None else self.tol
        yaw_tol = yaw_tol if self.yaw_tol is None else self.yaw_tol
        if math.hypot(base[0] - self.pose[0], base[1] - self.pose[1]) > tol:
            return False
        return math.isnan(self.pose[2]) or abs(wrap(base[2] - self.pose[2])) < yaw_tol


@dataclass
class _Procedure:
    """A physical action in progress (pick-up, return, hand-over grasp, placement)."""

    kind: str
    stage: str
    part: int = -1  # ledger part id
    slot: int = -1
    other: int = -1  # the robot on the other side of a hand-over
    started: float = 0.0
    target: np.ndarray | None = None  # IK target of the grasp site
    tries: int = 0
    stands: int = 0  # places an assembler has already worked from, for this placement
    blocked: int = 0  # ... of which it could not get to (another robot stood there)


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


class PhysicsWorld(SteppedByClosures):
    """One physics build of `truss`, deterministic given the Generator."""

    def __init__(self, truss: Truss, config: PhysicsConfig, rng: np.random.Generator,
                 progress=None):
        self.truss = truss
        self.config = config
        self.rng = rng
        self.on_progress = progress  # fraction placed, 0..1, now and then
        self.density = target_density(truss, 2)
        self.coverage = EqualMassCoverage(self.density, config.assemblers, CoverageParams())
        self.rules = BuildRules(truss, "connected")
        self.types = truss.part_types
        self.scene = build_scene(truss, config.assemblers, config.deliverers)
        self.model = self.scene.model
        self._filter_arm_part_contacts()
        self.data = self.scene.make_data()
        self.welds = WeldPool(self.model, self.scene.welds.all)
        self.ledger = PartLedger(truss, self.types)
        self.slot_keys = [s.key for s in truss.slots]
        #: one IK per assembler: each solve is a QP over one robot's joints (a shared model of
        #: all assemblers solved one robot at a time costs about 3x more)
        self.ik = tuple(ArmIK(1) for _ in range(config.assemblers))
        lo = truss.nodes[:, :2].min(axis=0)
        hi = truss.nodes[:, :2].max(axis=0)
        self.footprint = Footprint(float(lo[0]) - 0.05, float(hi[0]) + 0.05,
                                   float(lo[1]) - 0.05, float(hi[1]) + 0.05)
        margin = BASE_RADIUS + STRUCTURE_CLEARANCE - 0.02  # approach poses sit on the margin
        self.obstacles = [Box(self.footprint.xmin, self.footprint.xmax, self.footprint.ymin,
                              self.footprint.ymax).inflated(margin)]
        #: where assemblers stand to work: no robot is pushed aside by others in here
        self.work_band = self.obstacles[0].inflated(0.1)
        for spine in self.scene.depot.spines:  # a wall and the parts resting on both faces
            self.obstacles.append(Box(spine.x_min, spine.x_max, spine.y - DEPOT_DEPTH,
                                      spine.y + DEPOT_DEPTH).inflated(BASE_RADIUS + 0.05))
        #: deliverers wait for their targets on the edge of this box, outside the assemblers'
        #: working band around the structure
        self.lane = Box(self.footprint.xmin, self.footprint.xmax, self.footprint.ymin,
                        self.footprint.ymax).inflated(DELIVERER_LANE)
        spines = self.scene.depot.spines
        first = spines[0]
        #: the point the deliverers know as "the depot": in front of its first wall, where
        #: they wait when no part can be had ...
        self.depot_point = np.array([first.x_min - 1.4, first.y + 1.3])
        #: ... but the depot is the whole station: a deliverer anywhere near its walls is at
        #: it (hears its stock, may ask for a part) and drives straight to a dispenser
        self.depot_area = Box(min(sp.x_min for sp in spines), max(sp.x_max for sp in spines),
                              min(sp.y for sp in spines) - DEPOT_DEPTH,
                              max(sp.y for sp in spines) + DEPOT_DEPTH).inflated(DEPOT_REACH)
        #: drive limits per robot kind, a little under what the base actuators can do
        self.drive = {kind: DriveParams(max_speed=DRIVE_MARGIN * names.max_base_speed,
                                        max_yaw_rate=DRIVE_MARGIN * names.max_base_yaw_rate,
                                        gain=POSITION_GAIN, yaw_gain=YAW_GAIN)
                      for kind, names in (("assembler", ASSEMBLER), ("deliverer", DELIVERER))}
        self.dock_drive = DriveParams(max_speed=DOCK_SPEED, give_way=0.0, gain=POSITION_GAIN,
                                      yaw_gain=YAW_GAIN)
        self._welded: dict[int, Pose] = {}
        #: each part's dispenser (by ledger part id, whose resting place it is)
        self._dispensers = [self.scene.depot.for_slot(key) for key in self.slot_keys]
        self.debug = None  # a callable given the loop's locals every debug_every ticks ...
        self.debug_every = 250  # ... (for diagnosis)

    # -- set-up ----------------------------------------------------------------------------
    def _filter_arm_part_contacts(self) -> None:
        """The collision matrix of the build: arms touch only the ground; a part in the depot
        or in transit touches only the ground and the depot (a docking fork cannot push its
        neighbours along their rails); a placed part also touches robot chassis
        (`_solidify`), so bases collide with the structure and with each other."""
        m = self.model
        part_geoms = {p.geom_id for p in self.scene.parts.values()}
        arm_bodies = set()
        for r in self.scene.assemblers:
            for name in r.names.bodies:
                if not name.endswith("/base"):
                    arm_bodies.add(m.body(name).id)
        robot_bodies = set(arm_bodies)
        for r in self.scene.robot_indices:
            robot_bodies.add(r.base_body_id)
            robot_bodies.add(r.holder_body_id)
        for g in range(m.ngeom):
            body = int(m.geom_bodyid[g])
            if body in arm_bodies and m.geom_contype[g]:
                m.geom_conaffinity[g] = BIT_GROUND
            elif m.geom_contype[g] & BIT_ROBOT:
                m.geom_conaffinity[g] &= ~BIT_PARTS
            if g in part_geoms:
                m.geom_conaffinity[g] = BIT_GROUND

    def _solidify(self, part: int) -> None:
        """A placed part becomes an obstacle for robot bases."""
        self.model.geom_conaffinity[self.scene.parts[self.slot_keys[part]].geom_id] = (
            BIT_GROUND | BIT_ROBOT)

    # -- sensing -----------------------------------------------------------------------------
    def base_pose(self, robot) -> np.ndarray:
        a = robot.base_qpos_adr
        return np.array([self.data.qpos[a[0]], self.data.qpos[a[1]], self.data.qpos[a[2]]])

    def arm_q(self, r) -> np.ndarray:
        return np.array([self.data.qpos[a] for a in r.qpos_adr[3:9]])

    def part_body(self, part: int) -> int:
        return self.scene.parts[self.slot_keys[part]].body_id

    def part_pose(self, part: int) -> Pose:
        return Pose.of_body(self.data, self.part_body(part))

    # -- the build ----------------------------------------------------------------------------
    #: the world's name in its summary
    name = "physics"
    #: control ticks between the runner's health checks (1 s: a whole MuJoCo state is
    #: checked; MuJoCo flags a bad position or acceleration itself at every step)
    health_every = 50
    #: simulated seconds without a placement, while robots work, that are a livelock (a
    #: placement that needs many reaches and several places to stand takes minutes)
    livelock_time = 900.0

    def run(self, *, interrupt: Interrupt | None = None,
            progress: Callable[[Progress], None] | None = None) -> PhysicsResult:
        """The whole build, driven by the runner."""
        if progress is None and self.on_progress is not None:
            fraction = self.on_progress

            def progress(p: Progress) -> None:
                fraction(p.placed / p.required)
        return runner.run(self, interrupt=interrupt, progress=progress)

    def begin(self) -> Step:
        """Coverage, agents and bodies at rest; the control ticks are `step`'s. (The build's
        state lives in this method's closures, as it did in the one loop it came from; the
        physics skills are split out of it in a later step.)"""
        wall0 = time.perf_counter()
        cfg = self.config
        na, nd = cfg.assemblers, cfg.deliverers
        sc, m, d = self.scene, self.model, self.data
        start = initial_deployment(self.density.site, np.array([self.depot_point[0],
                                   self.density.site.lower[1]]), na, self.rng)
        coverage = run_coverage(self.coverage, start, comm_range=cfg.comm_range,
                                max_steps=cfg.coverage_steps)
        centres = coverage.final_positions.copy()
        seeds = self.rng.spawn(nd)
        assemblers = [AssemblerAgent(i, self.truss, self.rules, self.coverage, centres[i])
                      for i in range(na)]
        deliverers = [DelivererAgent(j, self.density, self.types, self.depot_point,
                                     cfg.policy, seeds[j], cfg.max_retries) for j in range(nd)]
        A, D = sc.assemblers, sc.deliverers
        robots = (*A, *D)
        nav = [_Nav() for _ in robots]
        hold = [self.base_pose(r) for r in robots]
        proc: list[_Procedure | None] = [None] * len(robots)
        arm_goal = [self.arm_q(r) for r in A]
        arm_cmd = [self.arm_q(r) for r in A]
        cmd_done_at: list[float | None] = [0.0] * na  # when each arm command reached its goal
        home_arm = [np.array(r.names.home_arm_qpos, dtype=float) for r in A]
        a_goal: list = [None] * na
        a_goal_slot: list[int | None] = [None] * na  # the slot an approach goal is for
        d_goal: list = [None] * nd
        a_held: list = [None] * na
        a_received: list = [None] * na
        a_placed: list = [None] * na
        inbox: list[list] = [[] for _ in range(na)]
        broadcasts = {i: a.broadcast(self.base_pose(A[i])[:2]) for i, a in enumerate(assemblers)}
        held_part = [-1] * na
        a_cmds_last: list[Command] = []
        last_good: list = [d.qpos.copy(), float(d.time)]  # the state before each step
        stuck_since = [0.0] * len(robots)
        side_steps = [0] * len(robots)  # steps aside in a row without reaching the goal
        stuck_at = [self.base_pose(r)[:2] for r in robots]
        jam_rng = self.rng.spawn(1)[0]
        d_cmds_last: list[Command] = []
        face: list[float | None] = [None] * na  # a yaw an assembler turns to for a grasp
        approach_skip = [0] * na  # places to pass over: the first ones were blocked
        shunned: dict[int, float] = {}  # depot part -> until when deliverers leave it be
        carried_part = [-1] * nd
        hand_weld = [r.weld_id for r in A]
        cradle_weld = [r.weld_id for r in D]
        reserved: set[int] = set()
        spare = list(sc.welds.spares)
        log = EventLog(6)
        events = log.events
        rows: list[dict] = []
        deviations: list[float] = []
        placement_errors: list[tuple[float, float]] = []
        last_progress = 0.0
        reason = None
        tally = {"reach_corrections": 0, "stand_changes": 0}  # how placements went
        finished_at = None
        settle_start = None  # every part's position SETTLE_DELAY after the last placement
        record_every = max(1, round(1.0 / (cfg.record_rate * CONTROL_DT)))
        tick = 0
        H = cost(coverage.final_masses)
        initial_deviation = None
        max_ee_speed = 0.0
        prev_parts = None

        def now() -> float:
            return float(d.time)

        def ready(i: int) -> bool:
            """Assembler i's arm has done its move: at its goal, or as near as it gets (held
            by the floor, say) for ARM_SETTLE_TIMEOUT; the gates judge the result. (Taking an
            arm at rest short of its goal as done made the placements slower: corrections
            from a still-creeping arm overshoot.)"""
            if cmd_done_at[i] is None or np.abs(arm_cmd[i] - arm_goal[i]).max() >= 1e-9:
                return False
            return (_settled(arm_cmd[i], arm_goal[i], self.arm_q(A[i]))
                    or now() - cmd_done_at[i] > ARM_SETTLE_TIMEOUT)

        def event(kind: str, **info) -> None:
            nonlocal last_progress
            self.ledger.check()
            last_progress = now()
            log.add(now(), kind, **info)

        def deviation() -> float:
            return demand_deviation(assemblers)

        def weld(kind: str, eq: int) -> None:
            recorder.weld(tick, Switch(kind), eq)

        def set_nav(k: int, key: tuple, pose, precise: bool = False, tol: float | None = None,
                    yaw_tol: float | None = None) -> None:
            """Point robot k at a navigation pose (a callable is evaluated only if new)."""
            if nav[k].key == key:
                return
            pose = pose() if callable(pose) else pose
            base = self.base_pose(robots[k])
            # a dock is inside the depot's keep-out margin by design: go straight there
            path = [pose[:2].copy()] if precise else plan_path(base[:2], pose[:2],
                                                               self.obstacles + parked(k))
            nav[k] = _Nav(key, pose, path, precise, tol, yaw_tol)

        def parked(k: int) -> list[Box]:
            """The other assemblers near robot k, as boxes its path goes round: they stand
            still most of the time, often where a path along the structure would pass, and
            one that waits there does not step aside."""
            here = self.base_pose(robots[k])[:2]
            out = []
            for o in range(na):
                xy = self.base_pose(A[o])[:2]
                if o != k and np.linalg.norm(xy - here) < PARKED_RANGE:
                    out.append(Box(xy[0], xy[0], xy[1], xy[1]).inflated(2 * BASE_RADIUS + 0.05))
            return out

        def approach_pose(i: int, slot: int, skip: int = 0) -> np.ndarray:
            """Where assembler i stands to work on a slot: a base pose outside the footprint
            from which the IK reaches it, clear of where the other robots are or are going
            (the `skip` first such places excluded: they did not work)."""
            target, axis = self.slot_target(slot)
            taken = [bases[k][:2] for k in range(len(robots)) if k != i]
            taken += [nav[k].pose[:2] for k in range(na) if k != i and nav[k].pose is not None]
            best = None
            for xy in self._stand_candidates(target):
                if any(np.linalg.norm(xy - q) < ROBOT_CLEARANCE for q in taken):
                    continue
                yaw = math.atan2(target[1] - xy[1], target[0] - xy[0])
                q9 = np.concatenate([[xy[0], xy[1], yaw], home_arm[i]])
                if self.ik[i].solve(target, axis, q9, SCREEN_IK_ITERS).converged:
                    if skip:
                        skip -= 1
                        continue
                    best = np.array([xy[0], xy[1], yaw])
                    break
            if best is None:
                ap = self.ik[i].approach_base_pose(target, axis, self.footprint,
                                                   clearance=STRUCTURE_CLEARANCE)
                best = np.array(ap.base_pose)
            return best

        def other_stand(i: int, p, miss: float, angle: float | None) -> str | None:
            """Assembler i cannot bring its part into the gate from here: lift the arm clear
            and work from the next place (the floor or the structure may be in the way);
            after STAND_TRIES places, the fault that ends the run."""
            if p.stands - p.blocked + 1 >= STAND_TRIES:
                how = f"{1e3 * miss:.1f} mm" + ("" if angle is None else f", {angle:.1f} deg")
                return (f"placement failed: assembler{i} could not bring "
                        f"{self.slot_keys[p.slot]} within the gate ({how}) from "
                        f"{STAND_TRIES} places")
            p.stands += 1
            tally["stand_changes"] += 1
            arm_goal[i] = home_arm[i]
            p.stage = "restand"
            return None

        def leave_part(k: int, p) -> None:
            """Deliverer k gives up picking up p's part: the part is left alone for a while
            and the deliverer asks the depot for another of the same type."""
            reserved.discard(p.part)
            shunned[p.part] = now() + SHUN_TIME
            proc[k] = None

        def aim(i: int, p, designed: Pose, is_link: bool, q9: np.ndarray,
                warm: np.ndarray | None = None) -> str | None:
            """Point assembler i's arm at p.target; an IK that cannot get there sends it to
            its next place (see other_stand, whose fault it returns)."""
            arm_goal[i], ik_err = self._reach(i, p.target, designed, is_link, q9, p.part, warm)
            return other_stand(i, p, ik_err, None) if ik_err > IK_REACH_LIMIT else None

        def meet_pose(j: int, i: int) -> np.ndarray:
            """Where deliverer j waits for assembler i: on the side away from the structure,
            at the first of a fan of places that no other deliverer is heading for."""
            a = self.base_pose(A[i])[:2]
            out = self._outward(a)
            out = np.array([0, -1.0]) if out is None else out
            # places other deliverers are heading for, and robots standing about (a place a
            # robot stands on can only be had by pushing it away)
            taken = [nav[na + o].pose[:2] for o in range(nd)
                     if o != j and nav[na + o].pose is not None]
            taken += [bases[o][:2] for o in range(len(robots)) if o not in (i, na + j)]
            # the fan at arm's reach first, then rings further out: a queue in which every
            # deliverer has a place of its own (sharing one, they pushed each other about
            # and none ever arrived)
            for ring in range(5):
                for angle in MEET_ANGLES:
                    c, s_ = math.cos(angle), math.sin(angle)
                    direction = np.array([c * out[0] - s_ * out[1], s_ * out[0] + c * out[1]])
                    p = a + (HANDOVER_OFFSET + ring * ROBOT_CLEARANCE) * direction
                    inside = any(box.contains(p) for box in self.obstacles)
                    if not inside and all(np.linalg.norm(p - q) > ROBOT_CLEARANCE
                                          for q in taken):
                        return np.array([p[0], p[1], 0.0])  # cradle (link axis) along x
            p = a + (HANDOVER_OFFSET + ROBOT_CLEARANCE) * out
            return np.array([p[0], p[1], 0.0])

        def close_to(k: int, i: int) -> bool:
            """Robot k's base is within hand-over reach of assembler i's."""
            return bool(np.linalg.norm(bases[k][:2] - bases[i][:2]) < HANDOVER_REACH)

        def outside(p: np.ndarray) -> np.ndarray:
            q = np.asarray(p, dtype=float)[:2]
            for box in self.obstacles:
                q = box.push_out(q)
            return q

        def clear_spot(k: int, p: np.ndarray) -> np.ndarray:
            """p, or the nearest place around it (rings of 0.8 m) that no other robot is
            heading for or parked at, and that is outside the keep-out boxes."""
            taken = [nav[o].pose[:2] for o in range(len(robots))
                     if o != k and nav[o].pose is not None]
            taken += [bases[o][:2] for o in range(len(robots)) if o != k]
            for radius in (0.0, 0.8, 1.6, 2.4):
                for angle in (np.arange(8) * math.pi / 4 if radius else (0.0,)):
                    q = p + radius * np.array([math.cos(angle), math.sin(angle)])
                    if any(box.contains(q) for box in self.obstacles):
                        continue
                    if all(np.linalg.norm(q - t_) > ROBOT_CLEARANCE for t_ in taken):
                        return q
            return p

        def depot_spot(j: int) -> np.ndarray:
            # waiting places at the depot: a column west of the first wall, off the staging
            # lines, one per deliverer
            first = self.scene.depot.spines[0]
            return np.array([first.x_min - 1.0 - 0.8 * (j % 2), first.y + 1.3 - 0.8 * (j // 2),
                             math.nan])

        travel = np.zeros(nd)  # metres driven by each deliverer
        base_adr = np.array([r.base_qpos_adr[:3] for r in robots])
        part_bodies = np.array([self.part_body(p) for p in range(self.ledger.total)])
        arm_step = np.array([LIFT_RATE] + [JOINT_RATE] * 5) * CONTROL_DT
        hold_rev = [0] * na  # bumped whenever an assembler's holding pose changes
        W = mujoco.mjtWarning
        bad_state = [d.warning[w] for w in (W.mjWARN_BADQPOS, W.mjWARN_BADQVEL, W.mjWARN_BADQACC)]
        last_xy = np.array([self.base_pose(r)[:2] for r in D])
        # the model and state the first step sees: a run folder replays from them alone
        recorder = StateRecorder(m, d, PHYSICS_SUBSTEPS)
        bases: list = []
        a_xy = d_xy = hears_a = hears_d = None
        t = 0.0
        decide = True
        a_cmds: list[Command] = []
        d_cmds: list[Command] = []

        def observe_assemblers() -> list[AssemblerObservation | None]:
            """The tick's sensing; on a decision tick, what each assembler senses and hears
            in range (None on the other ticks: the last commands stand)."""
            nonlocal t, bases, travel, last_xy, decide, a_xy, d_xy, hears_a, hears_d
            t = now()
            base_array = d.qpos[base_adr]
            bases = list(base_array)
            d_now = base_array[na:, :2]
            travel += np.linalg.norm(d_now - last_xy, axis=1)
            last_xy = d_now
            decide = tick % DECIDE_EVERY == 0
            if decide:
                # where each robot says it is: its parking pose once it has arrived there (so
                # a robot waiting in place is not a moving target), else its measured pose
                said = [nav[k].pose[:2].copy() if nav[k].pose is not None
                        and np.linalg.norm(nav[k].pose[:2] - bases[k][:2]) < PARKED
                        else bases[k][:2].copy() for k in range(len(robots))]
                a_xy = np.array(said[:na])
                d_xy = np.array(said[na:])
                r2 = cfg.comm_range
                hears_a = np.linalg.norm(a_xy[:, None] - a_xy[None], axis=2) <= r2
                hears_d = np.linalg.norm(d_xy[:, None] - a_xy[None], axis=2) <= r2
            if not decide:
                return [None] * na
            out: list[AssemblerObservation | None] = []
            for i in range(na):
                near = [broadcasts[j] for j in np.flatnonzero(hears_a[i]) if j != i]
                busy = proc[i] is not None
                # arrived at the place to stand for this very goal: until the world has
                # pointed the base there (not while a grasp still retracts), the pose it
                # holds is an older one (a part was once placed from the waiting pose,
                # facing away, and the assembler had to go round to another place). No
                # navigation at all (its place was blocked) lets the placement find one.
                serving = nav[i].key is None or nav[i].key[:2] == ("slot", a_goal_slot[i])
                arrived = a_goal[i] is None or (serving and nav[i].done(bases[i]) and not busy)
                obs = AssemblerObservation(
                    id=i, time=t, position=a_xy[i].copy(), goal=a_goal[i], arrived=arrived,
                    held=a_held[i], received_from=a_received[i], placed_slot=a_placed[i],
                    inbox=tuple(inbox[i]), heard=tuple(near))
                inbox[i], a_received[i], a_placed[i] = [], None, None
                out.append(obs)
            return out

        def command_assemblers(cmds: list[Command | None]) -> None:
            nonlocal a_cmds, initial_deviation
            a_cmds = a_cmds_last if not decide else list(cmds)
            for i, c in enumerate(a_cmds):
                broadcasts[i] = c.broadcast
            if initial_deviation is None:
                initial_deviation = deviation()

        def observe_deliverers() -> list[DelivererObservation | None]:
            if not decide:
                return [None] * nd
            out: list[DelivererObservation | None] = []
            for j in range(nd):
                k = na + j
                near = [broadcasts[i] for i in np.flatnonzero(hears_d[j])]
                at_depot = self.depot_area.contains(d_xy[j]) or bool(
                    np.linalg.norm(d_xy[j] - self.depot_point) < DEPOT_POINT_REACH)
                busy = proc[k] is not None
                arrived = d_goal[j] is None or (not busy and (
                    nav[k].done(bases[k]) or (nav[k].key == ("depot",) and at_depot)))
                obs = DelivererObservation(
                    id=j, time=t, position=d_xy[j].copy(), goal=d_goal[j], arrived=arrived,
                    carrying=self.ledger.carried_type(j), at_depot=at_depot,
                    depot_stock=self.ledger.stock() if at_depot else None, heard=tuple(near))
                out.append(obs)
            return out

        def command_deliverers(cmds: list[Command | None]) -> None:
            nonlocal d_cmds, a_cmds_last, d_cmds_last
            d_cmds = d_cmds_last if not decide else list(cmds)
            for c in d_cmds if decide else ():
                for to, msg in c.messages:
                    inbox[to].append(msg)
            a_cmds_last, d_cmds_last = a_cmds, d_cmds

        def advance() -> Step:
            """Commands to bodies, skills, actuation, the physics steps, then the faults
            and the end that the world itself sees."""
            nonlocal finished_at, max_ee_speed, prev_parts, reason, settle_start, tick

            # -- commands to bodies ---------------------------------------------------------------
            for i, c in enumerate(a_cmds):
                a_goal[i] = None if c.goal is None else np.asarray(c.goal, dtype=float)
                a_goal_slot[i] = int(c.target) if c.action == "approach" else None
                if proc[i] is not None:
                    continue
                if c.action == "approach":
                    slot = int(c.target)
                    skip = approach_skip[i] % STAND_TRIES
                    set_nav(i, ("slot", slot, skip),
                            lambda i=i, slot=slot, skip=skip: approach_pose(i, slot, skip))
                elif c.action == "place" and held_part[i] >= 0 and nav[i].done(bases[i]):
                    proc[i] = _Procedure("place", "reach", part=held_part[i],
                                         slot=int(c.target), started=t)
                    event("assembling", robot=f"assembler{i}", part=held_part[i],
                          slot=self.slot_keys[int(c.target)],
                          base=[round(float(v), 4) for v in bases[i]])
                elif c.goal is None:
                    set_nav(i, ("hold", hold_rev[i]), hold[i])
            for j, c in enumerate(d_cmds):
                k = na + j
                d_goal[j] = None if c.goal is None else np.asarray(c.goal, dtype=float)
                if proc[k] is not None:
                    continue
                if c.action == "pickup" and self.ledger.carried_type(j) is None:
                    busy_docks = self._busy_docks(proc)
                    part = self._next_part(c.target, reserved | {q for q, until in
                                                                 shunned.items() if until > t},
                                           busy_docks, bases[k][:2])
                    if part is not None:
                        reserved.add(part)
                        proc[k] = _Procedure("pickup", "staging", part=part, started=t)
                elif c.action == "return" and carried_part[j] >= 0:
                    if self._dock_clear(carried_part[j], self._busy_docks(proc)):
                        proc[k] = _Procedure("return", "staging", part=carried_part[j],
                                             started=t)
                elif c.action == "handover" and close_to(k, int(c.target)):
                    i = int(c.target)
                    ac = a_cmds[i]
                    part_type = self.ledger.carried_type(j)
                    if (ac.action == "accept" and part_type in (ac.target or ())
                            and proc[i] is None and a_held[i] is None
                            and nav[k].done(bases[k])):
                        proc[i] = _Procedure("grasp", "turn", part=carried_part[j], other=j,
                                             started=t)
                        proc[k] = _Procedure("handover", "wait", part=carried_part[j],
                                             other=i, started=t)
                elif c.action in ("approach", "handover"):
                    # (a hand-over asked from beyond reach: the agent's goal and the
                    # assembler's position agree, but it arrived at a target t next to the
                    # assembler; it goes to the assembler first)
                    i = int(c.target)
                    # a deliverer queued beyond arm's reach looks again for a free place
                    # near the assembler every few seconds
                    far = not close_to(k, i)
                    again = int(t // 5.0) if far and nav[k].done(bases[k]) else 0
                    set_nav(k, ("meet", i, tuple(np.round(bases[i][:2], 3)), again),
                            lambda j=j, i=i: meet_pose(j, i))
                elif c.goal is not None:
                    g = np.asarray(c.goal, dtype=float)
                    if abs(g[0] - self.depot_point[0]) + abs(g[1] - self.depot_point[1]) < 1e-9:
                        set_nav(k, ("depot",), depot_spot(j))
                    else:
                        # a target t is where the deliverer asks t's owner: it goes to the
                        # nearest point of its lane, clear of where the assemblers work
                        # (keyed to a 0.25 m cell: a deliverer holding where it is sends
                        # its own, slightly drifting, position as its goal)
                        set_nav(k, ("point", tuple(np.round(g * 4.0))),
                                lambda k=k, g=g: np.array([*clear_spot(
                                    k, self.lane.push_out(outside(g))), math.nan]),
                                tol=POINT_TOL)

            # -- procedures: the physical side of each action -------------------------------------
            for j in range(nd):
                k = na + j
                p = proc[k]
                if p is None:
                    continue
                disp = self._dispenser(p.part)
                if p.kind in ("pickup", "return"):
                    staging = np.array(disp.staging)
                    dock = np.array(disp.dock)
                    if p.kind == "pickup":
                        # dock under the part where it is (a hub can roll along its rails)
                        actual = d.xpos[self.part_body(p.part)]
                        shift = actual[:2] - np.asarray(disp.rest.pos[:2])
                        inward = np.asarray(disp.inward)
                        shift -= shift.dot(inward) * inward  # along the rails only
                        if np.linalg.norm(shift) < 0.5:
                            dock[:2] += shift
                            staging[:2] += shift
                    if p.stage == "staging":
                        # drive to the dispenser, and line up squarely in front of it
                        # before going in
                        set_nav(k, ("staging", p.part, p.kind, p.tries), staging,
                                tol=STAGING_PASS, yaw_tol=math.pi)
                        if nav[k].done(bases[k]):
                            p.stage = "line-up"
                    if p.stage == "line-up":
                        set_nav(k, ("line-up", p.part, p.kind, p.tries), staging, precise=True,
                                tol=LINE_UP_TOL, yaw_tol=LINE_UP_YAW_TOL)
                        if np.linalg.norm(bases[k][:2] - staging[:2]) > STAGING_PASS + 0.15:
                            p.tries += 1  # pushed off: go round to the staging pose again
                            p.stage = "staging"
                            if p.kind == "pickup" and p.tries > DOCK_RETRIES:
                                # kept off its dispenser (two deliverers once stood each on
                                # the other's staging pose, 22 tries each): another part
                                leave_part(k, p)
                                continue
                        elif nav[k].done(bases[k]):
                            p.stage = "dock"
                            p.started = now()
                    elif p.stage == "dock":
                        set_nav(k, ("dock", p.part, p.kind, p.tries), dock, precise=True)
                        if now() - p.started > DOCK_TIMEOUT:
                            p.tries += 1  # blocked: back out to staging and come in again
                            p.stage = "staging"
                            nav[k] = _Nav()
                            if p.kind == "pickup" and p.tries > DOCK_RETRIES:
                                # this dispenser will not let it in
                                leave_part(k, p)
                            # nothing more this tick: the cleared navigation would read as
                            # "arrived", and a return would let go of its part where it is
                            continue
                        if p.kind == "pickup":
                            docked = nav[k].done(bases[k])  # the gate only once docked
                            gate = docked and grasp_gate(Pose.of_site(d, D[j].holder_site_id),
                                                         self.part_pose(p.part), GRASP_GATE)
                            if gate and gate.ok:
                                eq = self.welds.attach_at_site(d, D[j].holder_site_id,
                                                               self.part_body(p.part),
                                                               eq_id=cradle_weld[j])
                                weld("cradle", eq)
                                self.ledger.dispense_part(p.part, j)
                                carried_part[j] = p.part
                                reserved.discard(p.part)
                                event("pickup", robot=f"deliverer{j}", part=p.part,
                                      type=self.types[self.ledger.part_type[p.part]],
                                      gate_mm=round(1e3 * gate.position_error, 3))
                                p.stage = "back"
                        elif nav[k].done(bases[k]):
                            self.welds.release(d, cradle_weld[j])
                            weld("release", cradle_weld[j])
                            self.ledger.restock(j)
                            carried_part[j] = -1
                            back = np.linalg.norm(self.part_pose(p.part).pos[:2]
                                                  - np.asarray(disp.rest.pos[:2]))
                            event("return", robot=f"deliverer{j}", part=p.part,
                                  offset_mm=round(1e3 * float(back), 3))
                            p.stage = "back"
                    elif p.stage == "back":
                        set_nav(k, ("back", p.part, p.kind), staging)
                        if np.linalg.norm(bases[k][:2] - dock[:2]) > BACKED_OUT:
                            proc[k] = None
                elif p.kind == "handover" and (proc[p.other] is None
                                               or proc[p.other].stage == "retract"):
                    # the hand holds the part (or gave up): the deliverer may go while the
                    # arm draws back (a part in a hand touches no robot)
                    proc[k] = None

            for i in range(na):
                p = proc[i]
                if p is None:
                    continue
                r = A[i]
                q9 = np.concatenate([bases[i], self.arm_q(r)])
                if p.kind == "grasp":
                    pose = self.part_pose(p.part)
                    axis = pose.axis(0) if self.ledger.part_type[p.part] != 0 else None
                    if p.stage == "turn":
                        # face the deliverer first, so the arm reaches forward
                        to = pose.pos[:2] - bases[i][:2]
                        face[i] = math.atan2(to[1], to[0])
                        if abs(wrap(bases[i][2] - face[i])) < ARRIVE_YAW_TOL:
                            q9 = np.concatenate([bases[i], self.arm_q(r)])
                            p.stage = "reach"
                    if p.stage == "reach":
                        sol = self.ik[i].solve(pose.pos, axis, q9)
                        arm_goal[i] = sol.q_targets
                        p.stage = "grasp"
                    elif p.stage == "grasp":
                        gate = grasp_gate(Pose.of_site(d, r.holder_site_id), pose, GRASP_GATE)
                        if gate.ok and ready(i):
                            j = p.other
                            eq = self.welds.attach_current(d, r.holder_body_id,
                                                           self.part_body(p.part),
                                                           eq_id=hand_weld[i])
                            weld("hand", eq)
                            self.welds.release(d, cradle_weld[j])
                            weld("release", cradle_weld[j])
                            self.ledger.hand_over(j, i)
                            held_part[i], carried_part[j] = p.part, -1
                            a_held[i] = self.types[self.ledger.part_type[p.part]]
                            a_received[i] = j
                            event("handover", robot=f"deliverer{j}", to=f"assembler{i}",
                                  part=p.part, type=a_held[i],
                                  gate_mm=round(1e3 * gate.position_error, 3))
                            deviations.append(deviation())
                            arm_goal[i] = home_arm[i]
                            p.stage = "retract"
                        elif ready(i):
                            p.tries += 1  # refine the reach from where the arm is now
                            sol = self.ik[i].solve(pose.pos, axis, q9)
                            arm_goal[i] = sol.q_targets
                            if p.tries > 5:
                                arm_goal[i] = home_arm[i]
                                p.stage = "retract"
                    elif p.stage == "retract" and ready(i):
                        face[i] = None
                        proc[i] = None
                elif p.kind == "place":
                    designed = self.scene.designed_pose(self.slot_keys[p.slot])
                    is_link = len(self.truss.slots[p.slot].nodes) == 2
                    if p.stage == "reach":
                        p.target = designed.pos.copy()
                        p.stage = "align"
                        reason = reason or aim(i, p, designed, is_link, q9)
                    elif p.stage == "align" and ready(i):
                        now_pose = self.part_pose(p.part)
                        gate = self._gate(now_pose, designed, is_link)
                        if gate.ok:
                            self._weld_into_structure(p.part, p.slot, spare, weld)
                            self.welds.release(d, hand_weld[i])
                            weld("release", hand_weld[i])
                            self.ledger.place(i, p.slot)
                            self._solidify(p.part)
                            recorder.solidify(
                                tick, self.scene.parts[self.slot_keys[p.part]].geom_id)
                            placement_errors.append((gate.position_error, gate.angle_error))
                            event("placed", robot=f"assembler{i}", part=p.part,
                                  slot=self.slot_keys[p.slot],
                                  type=self.types[self.ledger.part_type[p.part]],
                                  position_error_mm=round(1e3 * gate.position_error, 4),
                                  angle_error_deg=round(gate.angle_error, 4))
                            a_placed[i] = p.slot
                            approach_skip[i] = 0
                            a_held[i] = None
                            held_part[i] = -1
                            arm_goal[i] = home_arm[i]
                            p.stage = "retract"
                        else:
                            p.tries += 1
                            miss = float(np.linalg.norm(designed.pos - now_pose.pos))
                            if (miss > MISS_LIMIT
                                    or p.tries > PLACE_TRIES * (1 + p.stands - p.blocked)):
                                reason = reason or other_stand(i, p, gate.position_error,
                                                               gate.angle_error)
                            else:
                                # correct the reach by the measured error of the part, from
                                # the joint targets that gave it (a warm start a few mm
                                # away: a few IK iterations, and the arm's sag under the
                                # load stays the same offset, so corrections converge)
                                corrected = p.target + (designed.pos - now_pose.pos)
                                offset = corrected - designed.pos
                                norm = float(np.linalg.norm(offset))
                                if norm > CORRECTION_MAX:
                                    offset *= CORRECTION_MAX / norm
                                p.target = designed.pos + offset
                                tally["reach_corrections"] += 1
                                warm = np.concatenate([bases[i], arm_goal[i]])
                                reason = reason or aim(i, p, designed, is_link, q9, warm)
                    elif p.stage == "restand":
                        if ready(i):
                            skip = p.stands % STAND_TRIES
                            set_nav(i, ("restand", p.slot, skip),
                                    lambda i=i, slot=p.slot, skip=skip: approach_pose(
                                        i, slot, skip))
                            if nav[i].done(bases[i]):
                                p.stage = "reach"
                    elif p.stage == "retract" and ready(i):
                        # wait facing away from the structure, where deliverers come from
                        hold[i] = self.base_pose(r)
                        hold[i][:2] = outside(hold[i][:2])  # (a base pushed in goes out)
                        hold[i][2] = self._outward_yaw(hold[i][:2])
                        hold_rev[i] += 1
                        proc[i] = None

            # -- actuation ---------------------------------------------------------------------
            # a base that has not moved for a while short of its goal steps aside, then
            # replans (robots that block each other break the tie; seeded, deterministic)
            for k in range(len(robots)):
                n = nav[k]
                restanding = (k < na and proc[k] is not None and proc[k].kind == "place"
                              and proc[k].stage == "restand")
                holding = k < na and (n.key is None or n.key[0] == "hold"
                                      or (proc[k] is not None and not restanding))
                if n.pose is None or n.done(bases[k]) or n.precise or holding:
                    stuck_since[k], stuck_at[k] = t, bases[k][:2].copy()
                    side_steps[k] = 0
                    continue
                if np.linalg.norm(bases[k][:2] - stuck_at[k]) > 0.05:
                    stuck_since[k], stuck_at[k] = t, bases[k][:2].copy()
                elif t - stuck_since[k] > STUCK_TIME and k < na and (
                        restanding or n.key[0] == "slot"):
                    # an assembler that cannot get to its place (another robot stands there)
                    # works from the next one
                    if restanding:
                        # round the places again if need be: robots in the way move on, and
                        # a placement that never gets done ends as a stall
                        proc[k].stands += 1
                        proc[k].blocked += 1
                    else:
                        approach_skip[k] += 1
                        nav[k] = _Nav()
                    stuck_since[k], stuck_at[k] = t, bases[k][:2].copy()
                elif t - stuck_since[k] > STUCK_TIME:
                    # farther each time in a row: in a knot of robots a short step lands
                    # in the knot again (three deliverers and a waiting assembler once
                    # stayed jammed behind the bridge until the stall timeout)
                    side_steps[k] += 1
                    reach = SIDE_STEP * min(side_steps[k], SIDE_STEP_GROWTH)
                    angle = float(jam_rng.uniform(0.0, 2.0 * math.pi))
                    side = bases[k][:2] + reach * np.array([math.cos(angle), math.sin(angle)])
                    for box in self.obstacles:
                        side = box.push_out(side)
                    n.path = [side, *plan_path(side, n.pose[:2], self.obstacles)]
                    stuck_since[k], stuck_at[k] = t, bases[k][:2].copy()
            others_xy = [b[:2] for b in bases]
            for k, rob in enumerate(robots):
                n = nav[k]
                working = k < na and proc[k] is not None and proc[k].stage != "restand"
                if n.pose is None or working:
                    target = hold[k] if n.pose is None else n.pose
                    n_final = True
                    wp = target[:2]
                else:
                    while len(n.path) > 1 and np.linalg.norm(n.path[0] - bases[k][:2]) < 0.15:
                        n.path.pop(0)
                    wp = n.path[0] if n.path else n.pose[:2]
                    n_final = len(n.path) <= 1
                    target = n.pose
                yaw_goal = None if math.isnan(target[2]) else float(target[2])
                if k < na and face[k] is not None:
                    yaw_goal = face[k]
                if n_final and yaw_goal is None:
                    yaw_goal = float(bases[k][2])
                near = [others_xy[o] for o in range(len(robots)) if o != k]
                params = self.drive[rob.kind]
                if n.precise:
                    params = self.dock_drive
                v = drive_command(bases[k], wp, n_final, yaw_goal, near, params,
                                  keep_out=self.work_band)
                for a_id, val in zip(rob.actuator_ids[:3], v, strict=True):
                    d.ctrl[a_id] = val
                if nav[k].done(bases[k]) and k >= na and proc[k] is None:
                    hold[k] = bases[k]
            for i, r in enumerate(A):
                arm_cmd[i] = arm_cmd[i] + np.clip(arm_goal[i] - arm_cmd[i], -arm_step, arm_step)
                if np.abs(arm_cmd[i] - arm_goal[i]).max() >= 1e-9:
                    cmd_done_at[i] = None
                elif cmd_done_at[i] is None:
                    cmd_done_at[i] = now()
                for a_id, val in zip(r.actuator_ids[3:9], arm_cmd[i], strict=True):
                    d.ctrl[a_id] = val
            recorder.control(d.ctrl)

            if tick % record_every == 0:
                parts_xyz = d.xpos[part_bodies]
                if prev_parts is not None:
                    moving = np.linalg.norm(parts_xyz - prev_parts, axis=1).max()
                    max_ee_speed = max(max_ee_speed, moving / (record_every * CONTROL_DT))
                prev_parts = parts_xyz
                rows.append(self._row(assemblers, deliverers, centres, H))
                recorder.frame(tick, d)
            # the state before the tick is kept: after a bad acceleration MuJoCo resets it
            np.copyto(last_good[0], d.qpos)
            last_good[1] = d.time
            mujoco.mj_step(m, d, nstep=PHYSICS_SUBSTEPS)
            tick += 1
            if self.debug is not None and tick % self.debug_every == 0:
                self.debug(locals())

            # -- faults and the end ----------------------------------------------------------
            # MuJoCo flags a bad position, velocity or acceleration itself (and resets the
            # state): checked every tick; any other warning and finiteness every second
            if any(w.number > 0 for w in bad_state):
                reason = "fault: MuJoCo reported a bad state (NaN or bad acceleration)"
            elif tick % 50 == 0:
                if not np.isfinite(d.qpos).all():
                    reason = "fault: MuJoCo reported a bad state (NaN or bad acceleration)"
                for w in range(len(d.warning)):
                    if d.warning[w].number > 0 and reason is None:
                        reason = f"fault: MuJoCo warning {mujoco.mjtWarning(w).name}"
            if reason is None and now() - last_progress > cfg.stall_time:
                reason = f"stalled: nothing picked up, handed over or placed for " \
                         f"{cfg.stall_time:.0f} s"
            if reason is None and now() > cfg.max_time:
                reason = f"max-time: {cfg.max_time} s of simulated time reached"
            if reason is not None:
                return Step(True, reason)
            if self.ledger.all_placed() and finished_at is None:
                finished_at = now()
            if (finished_at is not None and settle_start is None
                    and now() - finished_at >= SETTLE_DELAY):
                settle_start = d.xpos[part_bodies]
            if finished_at is not None and now() - finished_at >= cfg.settle_time:
                return Step(True, None)
            return GO_ON

        def finish(given: str | None) -> PhysicsResult:
            nonlocal d, reason
            reason = given
            faulted = any(w.number > 0 for w in bad_state)
            if faulted:
                # after an unstable step MuJoCo resets the data; report (and record) the state
                # just before it from a separate MjData, leaving the simulation's own untouched
                probe = mujoco.MjData(m)
                probe.qpos[:] = last_good[0]
                probe.time = last_good[1]
                probe.eq_active[:] = d.eq_active
                mujoco.mj_kinematics(m, probe)
                self.data = probe
            rows.append(self._row(assemblers, deliverers, centres, H))
            recorder.frame(tick, self.data)
            wall = time.perf_counter() - wall0
            if not faulted:
                mujoco.mj_forward(m, d)
            final_pose, max_pos_err, max_ang_err = self._final_pose()
            d = self.data
            settle_move = None
            if settle_start is not None:
                end = d.xpos[part_bodies]
                settle_move = float(np.linalg.norm(end - settle_start, axis=1).max())
            completed = reason is None and self.ledger.all_placed()
            sim_steps = tick * PHYSICS_SUBSTEPS
            facts = BuildFacts(
                "physics", self.truss.name, cfg.policy, self.rules.order, na, nd,
                round((finished_at if finished_at else now()), 6), coverage, H, self.ledger,
                len(deviations), travel, initial_deviation,
                max(deviations) if deviations else None)
            summary = {
                **shared_summary(facts, completed, reason),
                "max_position_error_mm": round(1e3 * max_pos_err, 4),
                "max_angle_error_deg": round(max_ang_err, 4),
                "max_placement_gate_error_mm": round(1e3 * max((e[0] for e in placement_errors),
                                                               default=0.0), 4),
                "settle_movement_mm": None if settle_move is None else round(1e3 * settle_move, 4),
                **tally,
                "simulated_time": round(now(), 6),
                "physics_steps": sim_steps,
            }
            timing = {"wall_s": wall, "steps_per_s": sim_steps / max(wall, 1e-9),
                      "realtime_factor": now() / max(wall, 1e-9),
                      "max_part_speed_seen": max_ee_speed}
            trace = trace_arrays(rows, coverage)
            return PhysicsResult(summary, events, trace, recorder.arrays(), recorder.scene_mjb,
                                 final_pose, timing, coverage, self.scene)

        def progress() -> Progress:
            return Progress(self.ledger.placed_count(), self.ledger.total, now(),
                            log.count("pickup"), log.count("return"))

        # (by team: a tuple indexed by identity checks; an Enum's hash is a Python call,
        # and the kinematic world asks six times a round)
        self._observe = (observe_assemblers, observe_deliverers)
        self._command = (command_assemblers, command_deliverers)
        self._agents = (assemblers, deliverers)
        self._advance, self._finish, self._progress = advance, finish, progress
        self._commands = (arm_cmd, arm_goal, a_goal, d_goal, assemblers)
        self._owners = _owners(m, sc, self.slot_keys)
        if coverage.reason is not None and coverage.reason.startswith("not a partition"):
            return Step(True, coverage.reason)
        return GO_ON

    def health(self) -> Iterator[Quantity]:
        d = self.data
        qpos_owner, dof_owner, act_owner = self._owners
        yield Quantity("MuJoCo qpos", qpos_owner, d.qpos)
        yield Quantity("MuJoCo qvel", dof_owner, d.qvel)
        yield Quantity("MuJoCo control", act_owner, d.ctrl)
        arm_cmd, arm_goal, a_goal, d_goal, assemblers = self._commands
        names = tuple(f"assembler{i}" for i in range(len(arm_cmd)))
        yield Quantity("arm command", names, np.array(arm_cmd))
        yield Quantity("arm target", names, np.array(arm_goal))
        yield Quantity("mass", names, np.array([a.mass for a in assemblers]))
        for owner, goals in (("assembler", a_goal), ("deliverer", d_goal)):
            for k, g in enumerate(goals):
                if g is not None:
                    yield Quantity("goal", (f"{owner}{k}",), np.asarray(g, dtype=float))

    def fail_robot(self, robot: str) -> None:
        raise ConfigError(f"cannot fail {robot}: robot failures are not simulated yet")


    # -- helpers -------------------------------------------------------------------------------
    def slot_target(self, slot: int) -> tuple[np.ndarray, np.ndarray | None]:
        pose = self.scene.designed_pose(self.slot_keys[slot])
        is_link = len(self.truss.slots[slot].nodes) == 2
        return pose.pos.copy(), (pose.axis(0) if is_link else None)

    def _reach(self, i: int, target: np.ndarray, designed: Pose, is_link: bool,
               q9: np.ndarray, part: int | None = None, warm: np.ndarray | None = None
               ) -> tuple[np.ndarray, float]:
        """Arm targets that bring the held part's axis along the designed one, and the IK's
        position error (m): the IK aligns the part's own axis as the hand holds it (a grasp
        is gated on position only). With `warm` (the last targets), a short solve from there
        first, the full one from q9 only if that does not converge."""
        axis = designed.axis(0) if is_link else None
        site_axis = None
        if is_link and part is not None:
            site = Pose.of_site(self.data, self.scene.assemblers[i].holder_site_id)
            site_axis = site.mat.T @ self.part_pose(part).axis(0)
        if warm is not None:
            sol = self.ik[i].solve(target, axis, warm, CORRECTION_IK_ITERS, site_axis=site_axis)
            # near enough for a correction (the gate is 5 mm, 3 deg): a full solve from
            # scratch, with its restarts, costs tens of times more
            if sol.converged or (sol.position_error < CORRECTION_POS_TOL
                                 and sol.axis_error_deg < CORRECTION_AXIS_TOL):
                return sol.q_targets, sol.position_error
        sol = self.ik[i].solve(target, axis, q9, site_axis=site_axis)
        return sol.q_targets, sol.position_error

    def _stand_candidates(self, target: np.ndarray) -> list[np.ndarray]:
        """Base positions to try for a target: on the footprint's margin in front of or
        behind it (nearest side first), shifted along the structure, then at its ends."""
        fp = self.footprint
        out = BASE_RADIUS + STRUCTURE_CLEARANCE
        front, back = fp.ymin - out, fp.ymax + out
        sides = sorted((front, back), key=lambda y: abs(y - target[1]))
        shifts = (0.0, 0.3, -0.3, 0.55, -0.55)
        cands = [np.array([target[0] + dx, y]) for y in sides for dx in shifts]
        cands += [np.array([fp.xmin - out, target[1]]), np.array([fp.xmax + out, target[1]])]
        return cands

    def _gate(self, pose: Pose, designed: Pose, is_link: bool):
        """The placement gate. A hub is a sphere: only its position counts (its designed
        orientation is not defined), so its angle error is reported as 0."""
        gate = placement_gate(pose, designed if is_link else Pose(designed.pos, pose.quat),
                              is_link, PLACE_GATE, PLACE_ANGLE_GATE)
        return gate

    def welded_pose(self, slot: int) -> Pose:
        """Where the structure holds a placed part: its designed position; a hub keeps the
        orientation it had when it was welded, a link the designed axis with its own roll."""
        return self._welded[slot]

    def _next_part(self, part_type: str, reserved: set[int], busy_docks: list,
                   near: np.ndarray) -> int | None:
        """The depot's part of this type nearest `near` (by staging pose) whose dock is clear
        of deliverers docking now (two bases cannot dock at dispensers closer than their
        diameter); ties to the lower part id."""
        k = self.types.index(part_type)
        best, best_d = None, math.inf
        for part in np.flatnonzero((self.ledger.status == DEPOT) & (self.ledger.part_type == k)):
            part = int(part)
            if part in reserved or not self._dock_clear(part, busy_docks):
                continue
            staging = self._dispenser(part).staging
            dist = math.hypot(staging[0] - near[0], staging[1] - near[1])
            if dist < best_d - 1e-9:
                best, best_d = part, dist
        return best

    def _outward(self, xy: np.ndarray) -> np.ndarray | None:
        """Unit vector from the structure's footprint out through xy (None inside it)."""
        fp = self.footprint
        out = np.asarray(xy, dtype=float) - np.clip(xy, [fp.xmin, fp.ymin], [fp.xmax, fp.ymax])
        norm = np.linalg.norm(out)
        return out / norm if norm > 1e-6 else None

    def _outward_yaw(self, xy: np.ndarray) -> float:
        """The heading from the structure's footprint out through xy."""
        out = self._outward(xy)
        return 0.0 if out is None else math.atan2(out[1], out[0])

    def _busy_docks(self, procedures) -> list:
        """Docks of the dispensers deliverers are docking at now (picking up or returning)."""
        return [self._dispenser(q.part).dock[:2] for q in procedures
                if q is not None and q.kind in ("pickup", "return")]

    def _dock_clear(self, part: int, busy_docks: list) -> bool:
        """Two bases cannot dock at dispensers closer than their diameter."""
        dock = np.asarray(self._dispenser(part).dock[:2])
        return all(np.linalg.norm(dock - np.asarray(b)) > DOCK_SEPARATION for b in busy_docks)

    def _dispenser(self, part: int):
        return self._dispensers[part]

    def _weld_into_structure(self, part: int, slot: int, spare: list[int], weld) -> None:
        """Weld the part at its designed pose to each placed neighbour (and the world if it
        is a grounded hub). Its own pool weld first, spares for the rest."""
        d = self.data
        truss = self.truss
        s = truss.slots[slot]
        key = self.slot_keys[slot]
        designed = self.scene.designed_pose(key)
        body = self.part_body(part)
        now_quat = self.part_pose(part).quat
        if len(s.nodes) == 1:  # a hub is a sphere: it keeps its orientation
            designed = Pose(designed.pos, now_quat)
        else:  # a round link keeps its roll and its ends (see align_x_axis)
            designed = Pose(designed.pos, align_x_axis(now_quat, designed.axis(0)))
        self._welded[slot] = designed
        own = self.scene.parts[self.slot_keys[part]].weld_id
        partners: list[tuple[int, Pose]] = []
        if len(s.nodes) == 1:
            if s.nodes[0] in truss.grounded:
                partners.append((0, Pose(np.zeros(3))))
            for e in self.rules.node_links[s.nodes[0]]:
                if self.ledger.slot_placed[e]:
                    partners.append((self._occupant(e), self._welded[e]))
        else:
            for n in s.nodes:
                hub = self.rules.node_slot[n]
                if self.ledger.slot_placed[hub]:
                    partners.append((self._occupant(hub), self._welded[hub]))
        for k, (other, other_pose) in enumerate(partners):
            rel = designed.relative_to(other_pose)
            if k > 0 and not spare:
                raise InternalError(f"no spare weld left to weld {key} to its neighbour "
                                    f"{k} of {len(partners)} (the scene was built with too "
                                    "few spare welds)")
            eq = own if k == 0 else spare.pop()
            self.welds.attach_designed(d, other, body, rel.pos, rel.quat, eq_id=eq)
            weld("structure", eq)

    def _occupant(self, slot: int) -> int:
        part = int(np.flatnonzero(self.ledger.slot == slot)[0])
        return self.part_body(part)

    def _row(self, assemblers, deliverers, centres, H) -> dict:
        d = self.data
        positions = np.array([self.base_pose(r)[:2] for r in self.scene.robot_indices])
        return algorithm_row(float(d.time), positions, assemblers, deliverers, centres, H,
                             self.ledger)

    def _final_pose(self) -> tuple[dict, float, float]:
        out = {}
        max_pos = max_ang = 0.0
        for k, s in enumerate(self.truss.slots):
            key = s.key
            designed = self.scene.designed_pose(key)
            entry = {"designed_position": designed.pos.tolist(),
                     "designed_quaternion": designed.quat.tolist(), "placed": False,
                     "type": s.part_type}
            hit = np.flatnonzero(self.ledger.slot == k)
            if hit.size:
                part = int(hit[0])
                actual = self.part_pose(part)
                gate = self._gate(actual, designed, len(s.nodes) == 2)
                entry.update({"placed": True, "body": self.model.body(self.part_body(part)).name,
                              "position": actual.pos.tolist(),
                              "quaternion": actual.quat.tolist(),
                              "position_error_m": gate.position_error,
                              "angle_error_deg": gate.angle_error})
                max_pos = max(max_pos, gate.position_error)
                max_ang = max(max_ang, gate.angle_error)
            out[key] = entry
        return out, max_pos, max_ang


def _settled(cmd: np.ndarray, goal: np.ndarray, q: np.ndarray) -> bool:
    """The rate-limited command has reached the goal and the joints have come to it (a
    loaded arm sags a little below its servo targets: the gates, not this, judge accuracy)."""
    return bool(np.abs(cmd - goal).max() < 1e-9 and np.abs(q - goal).max() < SETTLE_TOL)


def _owners(m: mujoco.MjModel, scene: Scene, slot_keys: list[str]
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
