"""The physics world: mobile manipulators build the structure in MuJoCo.

The same assembler and deliverer agents as the kinematic world decide, from the same
Observations, every `decide_every` control ticks. This module owns the model, the data and
the clock: it senses (each robot's pose, what it hears in range), hands each Command to the
skills (:mod:`.orders`), runs the skills' procedures, actuates, and steps the physics. Parts
move only through physics: they rest in the depot, ride a weld to a cradle or a hand, or are
welded into the structure. See docs/physics-world.md for the map of the package.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator, Mapping

import mujoco
import numpy as np

from trussim.controllers.assembler import AssemblerAgent
from trussim.controllers.construction import BuildRules
from trussim.controllers.coverage import CoverageParams, EqualMassCoverage, cost
from trussim.controllers.deliverer import DelivererAgent
from trussim.controllers.ik import Footprint
from trussim.controllers.messages import (
    AssemblerObservation,
    AssemblerState,
    Command,
    DelivererObservation,
)
from trussim.controllers.navigation import Box
from trussim.controllers.rebuild import RebuildPlan
from trussim.controllers.reveal import RevealedDensity, remember_starts
from trussim.envs import runner
from trussim.envs.coverage_run import CoverageRun, FirstCoverage, unsettled_reason
from trussim.envs.failures import RobotKind, note_detections, parse_robot, random_failures
from trussim.envs.ledger import PartLedger
from trussim.envs.physics.arm import Arm
from trussim.envs.physics.bodies import AssemblerBody, DelivererBody, Goal, Stuck
from trussim.envs.physics.config import PhysicsConfig
from trussim.envs.physics.contacts import filter_contacts
from trussim.envs.physics.crew import Crew
from trussim.envs.physics.depot import Depot
from trussim.envs.physics.parts import PartBodies
from trussim.envs.physics.placement import Placement, PlaceStage
from trussim.envs.physics.result import BuildEnd, PhysicsResult, owners
from trussim.envs.physics.senses import Senses
from trussim.envs.runner import Interrupt
from trussim.envs.trace import demand_deviation, team_masses
from trussim.envs.welds import WeldPool
from trussim.envs.world import GO_ON, Progress, Quantity, Step, Team
from trussim.errors import ConfigError
from trussim.models.density import target_density
from trussim.models.parts import Pose, designed_pose
from trussim.models.reconfig import Reconfiguration
from trussim.models.robots import ASSEMBLER, BASE_RADIUS, DELIVERER
from trussim.models.scene import build_scene
from trussim.models.truss import Truss


class PhysicsWorld:
    """One physics build of `truss`, deterministic given the Generator."""

    #: the world's name in its summary
    name = "physics"
    #: control ticks between the runner's health checks (1 s: a whole MuJoCo state is
    #: checked; MuJoCo flags a bad position or acceleration itself at every step)
    health_every = 50
    #: simulated seconds without a placement, while robots work, that are a livelock (a
    #: placement that needs many reaches and several places to stand takes minutes)
    livelock_time = 900.0

    def __init__(self, truss: Truss, config: PhysicsConfig, rng: np.random.Generator,
                 progress=None, *, rebuild: Reconfiguration | None = None,
                 standing: Mapping[str, Pose] | None = None, build_first: bool = False):
        """`rebuild`: a reconfiguration of its `source` into its `target` (Sec. IV-C);
        `truss` is then its union. The source stands at reset, its parts at `standing` (a
        finished run's final poses, by slot key; by default their designed poses), or with
        `build_first` the robots build it from nothing first and are given the target once
        it stands, in the same run."""
        if rebuild is not None and truss is not rebuild.union:
            raise ConfigError("a reconfiguration is built over its union truss")
        if (standing is not None or build_first) and rebuild is None:
            raise ConfigError("standing parts and build_first are for a reconfiguration "
                              "(rebuild=...)")
        if standing is not None and build_first:
            raise ConfigError("a structure built first stands where it is built: no "
                              "standing poses with build_first")
        self.truss = truss
        self.config = config
        self.params = config.params
        self.rng = rng
        self.on_progress = progress  # fraction placed, 0..1, now and then
        #: the reconfiguration under way, and one whose source is being built first
        self.rebuild, self.pending = (None, rebuild) if build_first else (rebuild, None)
        self.first_build_time: float | None = None  # when the source stood (build_first)
        start = frozenset() if self.rebuild is None else rebuild.start
        goal = (rebuild.source_slots if build_first else None if rebuild is None
                else rebuild.goal)
        self.density = (target_density(truss, 2) if rebuild is None
                        else rebuild.source_density(2) if build_first
                        else rebuild.difference_density(2, config.alpha))
        #: per slot: it stood when the reconfiguration began
        self.start = np.zeros(len(truss.slots), dtype=bool)
        self.start[list(start)] = True
        # one coverage tick per decision (Eq. 7 is held for a decision period)
        self.coverage = EqualMassCoverage(self.density, config.assemblers, CoverageParams(
            dt=self.params.control.decide_period,
            feed_forward=self.params.control.feed_forward))
        self.rules = BuildRules(truss, "grounded" if config.order == "auto" else config.order,
                                start=start, removed=start - (goal or frozenset()),
                                goal=goal)
        if rebuild is not None and self.rules.reveals:
            raise ConfigError("--order connected (construction in order) is for a build from "
                              "nothing; a reconfiguration starts from a standing structure: "
                              "use --order grounded or auto")
        #: what a deliverer knows of a reconfiguration's slots
        self.plan = None if self.rebuild is None else RebuildPlan(
            self.density, self.rules.addable, self.rules.removal, self.rules.type_of)
        #: construction in order: the robots partition by the revealed density (Sec. IV-B)
        self.reveal = (RevealedDensity(self.density, self.rules, self.params.control.reveal_time)
                       if self.rules.reveals else None)
        self._starts: dict[int, float] = {}  # slot: when its assembly began (the measure)
        self.types = truss.part_types
        standing = self._standing(standing, start)
        self.scene = build_scene(truss, config.assemblers, config.deliverers,
                                 spares=config.spares, standing=standing)
        self.model = self.scene.model
        filter_contacts(self.model, self.scene)
        self.data = self.scene.make_data()
        self.welds = WeldPool(self.model, self.scene.welds.all)
        self.ledger = PartLedger(truss, self.types, config.spares, start=start, goal=goal)
        self.parts = PartBodies(self.scene, self.data)
        self.depot = Depot(self.scene.depot, self.ledger, self.parts.slot_keys,
                           self.params.docking)
        lo = truss.nodes[:, :2].min(axis=0)
        hi = truss.nodes[:, :2].max(axis=0)
        self.footprint = Footprint(float(lo[0]) - 0.05, float(hi[0]) + 0.05,
                                   float(lo[1]) - 0.05, float(hi[1]) + 0.05)
        fp = Box(self.footprint.xmin, self.footprint.xmax, self.footprint.ymin,
                 self.footprint.ymax)
        nav = self.params.navigation
        # approach poses sit on the margin
        self.obstacles = [fp.inflated(BASE_RADIUS + nav.structure_clearance - 0.02),
                          *self.depot.walls]
        #: where assemblers stand to work: no robot is pushed aside by others in here
        self.work_band = self.obstacles[0].inflated(0.1)
        #: deliverers wait for their targets on the edge of this box, outside the
        #: assemblers' working band around the structure
        self.lane = fp.inflated(nav.deliverer_lane)
        self.tick = 0
        self.silent: dict[int, float] = {}  # assembler: from when no one hears it
        self.quiet: frozenset[int] = frozenset()
        self.failing: dict[int, float] = {}  # robot (index among all): when it fails
        self.failed: set[int] = set()  # robots that have failed (their actuators are off)
        self.failures: list[dict] = []  # what each failure did
        self.short: str | None = None  # why the structure can no longer be finished
        for f in config.failures:
            self.fail_robot(f.robot, f.at)

    def _standing(self, standing: Mapping[str, Pose] | None, start: frozenset[int]
                  ) -> dict[str, Pose] | None:
        """The poses of the parts standing at reset: as given (every start slot's), or
        their designed poses."""
        truss = self.truss
        if standing is None:
            return {truss.slots[k].key: designed_pose(truss, truss.slots[k])
                    for k in sorted(start)} or None
        want = {truss.slots[k].key for k in start}
        if set(standing) != want:
            odd = sorted(set(standing) ^ want)
            raise ConfigError(f"the standing parts must be the {len(want)} of "
                              f"{self.rebuild.source.name!r}, got {len(standing)} "
                              f"(differing: {', '.join(odd[:5])})")
        return dict(standing)

    # -- the build -------------------------------------------------------------------------
    def run(self, *, interrupt: Interrupt | None = None,
            progress: Callable[[Progress], None] | None = None) -> PhysicsResult:
        """The whole build, driven by the runner."""
        if progress is None and self.on_progress is not None:
            fraction = self.on_progress

            def progress(p: Progress) -> None:
                fraction(p.placed / p.required)
        return runner.run(self, interrupt=interrupt, progress=progress)

    def begin(self) -> Step:
        """Coverage, agents and bodies at rest; then the control ticks are `advance`'s."""
        self.wall0 = time.perf_counter()
        cfg = self.config
        na, nd = cfg.assemblers, cfg.deliverers
        sc = self.scene
        seeds = self.rng.spawn(nd)
        # each virtual centre starts where its robot stands; the bases follow their centres
        # through the first coverage (no partition is worked out beforehand)
        self.assembler_agents = [
            AssemblerAgent(i, self.truss, self.rules, self.coverage, self._base(r)[:2],
                           comm_range=cfg.comm_range, max_speed=ASSEMBLER.max_base_speed,
                           reveal=self.reveal)
            for i, r in enumerate(sc.assemblers)]
        self.first = FirstCoverage(self.params.control.decide_period)
        # (local-travel's T_a: the construction-in-order one, a kinematic build's default)
        reach = DELIVERER.max_base_speed * self.params.control.reveal_time
        self.deliverer_agents = [DelivererAgent(j, self.density, self.types, self.depot.point,
                                                cfg.policy, seeds[j], cfg.max_retries,
                                                reveal=self.reveal, rebuild=self.plan,
                                                metres_per_assembly=reach,
                                                hearing=cfg.comm_range)
                                 for j in range(nd)]
        self.a_bodies = [AssemblerBody(r, i, self._base(r), Stuck(0.0, self._base(r)[:2]),
                                       weld=r.weld_id) for i, r in enumerate(sc.assemblers)]
        self.d_bodies = [DelivererBody(r, na + j, self._base(r), Stuck(0.0, self._base(r)[:2]),
                                       weld=r.weld_id) for j, r in enumerate(sc.deliverers)]
        self.bodies = [*self.a_bodies, *self.d_bodies]
        self.arms = [Arm(r, self.data, self.params) for r in sc.assemblers]
        for body, arm in zip(self.a_bodies, self.arms, strict=True):
            body.arm = arm.state
        self.broadcasts = {i: a.broadcast(self._base(sc.assemblers[i])[:2], 0.0)
                           for i, a in enumerate(self.assembler_agents)}
        self.senses = Senses(na, nd, self.params.sensing.radius)
        self.crew = Crew(self, self.rng.spawn(1)[0])
        self.a_cmds: list[Command] = []
        self.d_cmds: list[Command] = []
        self.a_cmds_last: list[Command] = []
        self.d_cmds_last: list[Command] = []
        self.deviations: list[float] = []  # D_i balance at each hand-over, mass units
        self.count_deviations: list[float] = []  # ... in parts counted
        self.initial_deviation: float | None = None
        self.travel = np.zeros(nd)  # metres driven by each deliverer
        self.last_xy = np.array([self._base(r)[:2] for r in sc.deliverers])
        self.base_adr = np.array([r.base_qpos_adr[:3] for r in sc.robot_indices])
        self.partition_end = GO_ON
        self.end = BuildEnd(self)
        self._owners = owners(self.model, sc, self.parts.slot_keys)
        return GO_ON

    # -- the partition, as the world sees it ---------------------------------------------
    @property
    def centres(self) -> np.ndarray:
        """The assemblers' virtual centres now."""
        return np.array([a.centre for a in self.assembler_agents])

    def masses_now(self) -> tuple[np.ndarray, float]:
        """Each region's mass over an equal share of the team as it is (the silent left
        out), and the team's cost (Eq. 4) from them."""
        masses = self._masses(self.quiet)
        return masses, cost(np.delete(masses, list(self.quiet)))

    def _masses(self, quiet: frozenset[int] = frozenset()) -> np.ndarray:
        """The robots' own regions' masses, or in construction in order the partition of the
        true revealed density (what is placed; what each robot is assembling since when) by
        the live centres."""
        agents = self.assembler_agents
        if self.reveal is None:
            return team_masses(agents, self.coverage.unit_mass(1), quiet)
        placed = frozenset(np.flatnonzero(self.ledger.slot_placed).tolist())
        t = self.senses.t
        begun = {a.task: a.started for i, a in enumerate(agents)
                 if a.started is not None and i not in quiet}
        starts = remember_starts(self._starts, t, self.reveal.reveal_time, begun, placed)
        view = self.reveal.view(t, placed, starts)
        return self.coverage.partition_masses([a.centre for a in agents], quiet,
                                              view.density, view.key)

    @property
    def coverage_run(self) -> CoverageRun:
        """The first coverage, as far as it has gone."""
        return self.first.run(self._partition_reason() if self.first.done else None)

    def _partition_reason(self) -> str | None:
        return unsettled_reason(self._masses(), self.config.comm_range)

    def _watch_first_coverage(self) -> Step:
        """On a decision tick: a row of the first coverage, or its end (every assembler has
        left IDLE): the balance the build starts from, and whether the regions partition Q."""
        first = self.first
        if first.done:
            return GO_ON
        agents = self.assembler_agents
        first.record(self.centres, self._masses())
        if all(a.state is not AssemblerState.IDLE for a in agents):
            first.end = self.senses.t
            first.wall = time.perf_counter() - self.wall0
            self._draw_failures()
            self.initial_deviation = demand_deviation(agents)
            reason = self._partition_reason()
            if reason is not None:
                return Step(True, reason)
        return GO_ON

    def _draw_failures(self) -> None:
        """`fail_random` assemblers not already set to fail, at random times into the
        construction that starts now (from the failure stream of the run's own seed)."""
        if not self.config.fail_random:
            return
        spared = [i for i in range(self.config.assemblers) if i not in self.failing]
        seed = self.rng.bit_generator.seed_seq.entropy
        for f in random_failures(self.config.fail_random, len(spared), seed,
                                 start=self.senses.t):
            self.fail_robot(f"assembler{spared[f.index]}", f.at)

    def _base(self, robot) -> np.ndarray:
        a = robot.base_qpos_adr
        return np.array([self.data.qpos[a[0]], self.data.qpos[a[1]], self.data.qpos[a[2]]])

    # -- the runner's side ------------------------------------------------------------------
    def agents(self, team: Team) -> list:
        return self.deliverer_agents if team is Team.DELIVERERS else self.assembler_agents

    def observe(self, team: Team) -> list:
        if team is Team.DELIVERERS:
            return self._observe_deliverers()
        return self._observe_assemblers()

    def command(self, team: Team, commands: list) -> None:
        if team is Team.DELIVERERS:
            self._command_deliverers(commands)
        else:
            self._command_assemblers(commands)

    def _sense(self) -> None:
        """The tick's sensing: every base pose; on a decision tick, where each robot says it
        is (its parking pose once it has arrived there, so that a robot waiting in place is
        not a moving target) and who hears whom."""
        d = self.data
        base_array = d.qpos[self.base_adr]
        self.senses.update(float(d.time), base_array)
        na = self.config.assemblers
        d_now = base_array[na:, :2]
        self.travel += np.linalg.norm(d_now - self.last_xy, axis=1)
        self.last_xy = d_now
        self.decide = self.tick % self.params.control.decide_every == 0
        if not self.decide:
            return
        bases = self.senses.bases
        parked = self.params.navigation.parked
        said = [b.nav.pose[:2].copy() if b.nav.pose is not None
                and np.linalg.norm(b.nav.pose[:2] - bases[b.k][:2]) < parked
                else bases[b.k][:2].copy() for b in self.bodies]
        self.a_xy = np.array(said[:na])
        self.d_xy = np.array(said[na:])
        r = self.config.comm_range
        self.hears_a = np.linalg.norm(self.a_xy[:, None] - self.a_xy[None], axis=2) <= r
        self.hears_d = np.linalg.norm(self.d_xy[:, None] - self.a_xy[None], axis=2) <= r
        t = self.senses.t
        quiet = [i for i, at in self.silent.items() if at <= t]
        # (what a robot said at its last decision before it fell silent is still heard, at
        # the decision after: a placement it made just before failing is known. Cut off at
        # once, a side placed 0.12 s before its robot failed was placed again by the
        # neighbour that took the region over)
        period = self.params.control.decide_period
        unheard = [i for i, at in self.silent.items() if at <= t - period + 1e-9]
        if unheard:
            self.hears_a[:, unheard] = False
            self.hears_d[:, unheard] = False
        self.quiet = frozenset(quiet)

    def _observe_assemblers(self) -> list[AssemblerObservation | None]:
        self._sense()
        if not self.decide:
            return [None] * self.config.assemblers
        out: list[AssemblerObservation | None] = []
        t = self.senses.t
        for i, body in enumerate(self.a_bodies):
            if i in self.quiet:
                out.append(None)
                continue
            near = [self.broadcasts[j] for j in np.flatnonzero(self.hears_a[i]) if j != i]
            # arrived at the place to stand for this very goal: until the world has pointed
            # the base there (not while a grasp still retracts), the pose it holds is an
            # older one (a part was once placed from the waiting pose, facing away). No
            # navigation at all (its place was blocked) lets the placement find one.
            nav = body.nav
            serving = nav.key is None or nav.key[:2] == (Goal.SLOT, body.goal_slot)
            arrived = body.goal is None or (serving and nav.done(self.senses.bases[i])
                                            and body.procedure is None)
            out.append(AssemblerObservation(
                id=i, time=t, position=self.a_xy[i].copy(), goal=body.goal, arrived=arrived,
                held=self.ledger.held_type(i), received_from=body.received_from,
                placed_slot=body.placed_slot, inbox=tuple(body.inbox), heard=tuple(near),
                removed_slot=body.removed_slot, given_to=body.given_to,
                unplaceable_slot=body.gave_up_slot))
            body.inbox, body.received_from, body.placed_slot = [], None, None
            body.removed_slot = body.given_to = body.gave_up_slot = None
        return out

    def _command_assemblers(self, cmds: list[Command | None]) -> None:
        if self.decide:  # a silent assembler asks for nothing: its skills finish and hold
            cmds = [Command(broadcast=self.broadcasts[i]) if c is None else c
                    for i, c in enumerate(cmds)]
        self.a_cmds = self.a_cmds_last if not self.decide else list(cmds)
        if self.decide:
            t = self.senses.t
            for i, c in enumerate(self.a_cmds):
                b = c.broadcast
                # (a robot broadcasts all the time: one standing still says again where it is)
                self.broadcasts[i] = b if i in self.quiet or b.said_at >= t \
                    else b.moved_to(b.position, t)
            self.partition_end = self._watch_first_coverage()

    def _observe_deliverers(self) -> list[DelivererObservation | None]:
        if not self.decide:
            return [None] * self.config.deliverers
        out: list[DelivererObservation | None] = []
        t = self.senses.t
        na = self.config.assemblers
        for j, body in enumerate(self.d_bodies):
            if na + j in self.failed:
                out.append(None)
                continue
            near = [self.broadcasts[i] for i in np.flatnonzero(self.hears_d[j])]
            at_depot = self.depot.near(self.d_xy[j])
            nav = body.nav
            arrived = body.goal is None or (body.procedure is None and (
                nav.done(self.senses.bases[body.k]) or (nav.key == (Goal.DEPOT,) and at_depot)))
            out.append(DelivererObservation(
                id=j, time=t, position=self.d_xy[j].copy(), goal=body.goal, arrived=arrived,
                carrying=self.ledger.carried_type(j), at_depot=at_depot,
                depot_stock=self.depot.stock() if at_depot else None, heard=tuple(near)))
        return out

    def _command_deliverers(self, cmds: list[Command | None]) -> None:
        self.d_cmds = self.d_cmds_last if not self.decide else [
            Command() if c is None else c for c in cmds]
        if self.decide:
            for c in self.d_cmds:
                for to, msg in c.messages:
                    self.a_bodies[to].inbox.append(msg)
        self.a_cmds_last, self.d_cmds_last = self.a_cmds, self.d_cmds

    def advance(self) -> Step:
        """Commands to skills, the skills' procedures, actuation, the physics steps, then
        the faults and the end that the world itself sees."""
        self.crew.journal.tick = self.tick
        if self.failing:
            self._fail_due()
            if self.failures and self.decide:
                note_detections(self.failures, self.assembler_agents,
                                lambda k: k not in self.failed, round(self.senses.t, 6))
        self.crew.act(self.a_cmds, self.d_cmds)
        if (self.pending is not None and self.ledger.all_placed()
                and all(b.placed_slot is None for b in self.a_bodies)):
            # (once the agents have heard of the source's last placement: it is old work)
            self._give_new_target()
        self.crew.actuate()
        self.end.record(self.tick)
        self.crew.last_good = (self.data.qpos.copy(), float(self.data.time))
        mujoco.mj_step(self.model, self.data, nstep=self.params.control.substeps)
        self.tick += 1
        if self.partition_end.over:
            return self.partition_end
        if self.short is not None:
            return Step(True, self.short)
        if self.failed and all(i in self.failed for i in range(self.config.assemblers)):
            return Step(True, f"every assembler failed (the last at t = {self.senses.t:.1f} "
                              "s): no robot is left to build")
        return self.end.check(self.tick)

    def _give_new_target(self) -> None:
        """The source stands (build_first): every live robot is given the target, and the
        build goes on as the reconfiguration of what stands into it."""
        cfg = self.config
        standing = frozenset(np.flatnonzero(self.ledger.slot_placed).tolist())
        rb = self.pending.at(standing)
        self.pending, self.rebuild = None, rb
        self.first_build_time = float(self.data.time)
        self.density = rb.difference_density(2, cfg.alpha)
        self.coverage = EqualMassCoverage(self.density, cfg.assemblers, self.coverage.params)
        self.rules = BuildRules(self.truss, self.rules.order, start=standing,
                                removed=standing - rb.goal, goal=rb.goal)
        self.start[:] = False
        self.start[list(standing)] = True
        self.ledger.retarget(rb.goal)
        self.plan = RebuildPlan(self.density, self.rules.addable, self.rules.removal,
                                self.rules.type_of)
        self.crew.retarget(self.rules)
        t = self.senses.t
        for i, agent in enumerate(self.assembler_agents):
            if i not in self.failed and i not in self.quiet:
                agent.retarget(self.rules, self.coverage)
                self.broadcasts[i] = agent.broadcast(self.a_xy[i], t)
        na = cfg.assemblers
        for j, agent in enumerate(self.deliverer_agents):
            if na + j not in self.failed:
                agent.retarget(self.density, self.plan)
        self.crew.journal.event("new_target", target=rb.target.name, standing=len(standing))

    def restanding(self, body) -> bool:
        p = body.procedure
        return isinstance(p, Placement) and p.stage is PlaceStage.RESTAND

    def progress(self) -> Progress:
        log = self.crew.journal.log
        # (slots filled, and in a reconfiguration emptied: a plain build's placed parts)
        return Progress(self.ledger.work_done(), self.ledger.work_total(), float(self.data.time),
                        log.count("pickup"), log.count("return"))

    def health(self) -> Iterator[Quantity]:
        d = self.data
        qpos_owner, dof_owner, act_owner = self._owners
        yield Quantity("MuJoCo qpos", qpos_owner, d.qpos)
        yield Quantity("MuJoCo qvel", dof_owner, d.qvel)
        yield Quantity("MuJoCo control", act_owner, d.ctrl)
        names = tuple(b.name for b in self.a_bodies)
        yield Quantity("arm command", names, np.array([a.state.command for a in self.arms]))
        yield Quantity("arm target", names, np.array([a.state.goal for a in self.arms]))
        yield Quantity("mass", names, np.array([a.mass for a in self.assembler_agents]))
        for body in self.bodies:
            if body.goal is not None:
                yield Quantity("goal", (body.name,), np.asarray(body.goal, dtype=float))

    def silence(self, assembler: int, at: float) -> None:
        """From time `at` (s), no robot hears assembler `assembler` and its agent is no longer
        asked (its radio has failed): what its skills were doing they finish, then it holds."""
        if not 0 <= assembler < self.config.assemblers:
            raise ConfigError(f"no assembler {assembler}: the team has "
                              f"{self.config.assemblers} (0-{self.config.assemblers - 1})")
        self.silent[assembler] = float(at)

    def fail_robot(self, robot: str, at: float) -> None:
        """Robot `robot` ("assembler1", "deliverer0") fails at time `at` (s): its radio and
        actuators stop where it is, it stays a body the others drive round, and a part in
        its hand or cradle is let go and lies where it falls (lost). No agent is told."""
        na = self.config.assemblers
        kind, index = parse_robot(robot, na, self.config.deliverers)
        assembler = kind is RobotKind.ASSEMBLER
        self.failing[index if assembler else na + index] = float(at)
        if assembler:
            self.silent[index] = float(at)

    def _fail_due(self) -> None:
        """Robots whose failure is due stop now (see `fail_robot`)."""
        t = float(self.data.time)
        for k, at in self.failing.items():
            if k in self.failed or at > t + 1e-9:
                continue
            self.failed.add(k)
            body = self.bodies[k]
            assembler = k < self.config.assemblers
            state = (self.assembler_agents[k] if assembler
                     else self.deliverer_agents[k - self.config.assemblers]).state
            body.procedure = None
            body.goal = None
            body.nav = type(body.nav)()
            lost = self.crew.let_go(body, assembler)
            if lost is not None:
                self.short = self.ledger.shortfall()
            self.failures.append({"robot": body.name, "at": round(t, 6), "state": state.value,
                                  "lost_part": lost, "detected_at": None})
            self.crew.journal.event("failed", robot=body.name, state=state.value,
                                    lost_part=lost)

    def finish(self, reason: str | None) -> PhysicsResult:
        return self.end.result(reason, self.tick)

    # -- geometry the skills share ------------------------------------------------------------
    def outward(self, xy: np.ndarray) -> np.ndarray | None:
        """Unit vector from the structure's footprint out through xy (None inside it)."""
        fp = self.footprint
        out = np.asarray(xy, dtype=float) - np.clip(xy, [fp.xmin, fp.ymin], [fp.xmax, fp.ymax])
        norm = np.linalg.norm(out)
        return out / norm if norm > 1e-6 else None

    def outward_yaw(self, xy: np.ndarray) -> float:
        """The heading from the structure's footprint out through xy."""
        out = self.outward(xy)
        return 0.0 if out is None else math.atan2(out[1], out[0])

    def outside(self, p: np.ndarray) -> np.ndarray:
        """The nearest point outside every keep-out box."""
        q = np.asarray(p, dtype=float)[:2]
        for box in self.obstacles:
            q = box.push_out(q)
        return q
