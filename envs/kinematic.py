"""The kinematic world: point robots with a top speed, an assembly time T_a, and a depot.

Event driven: between events every robot moves in a straight line at its top speed toward
its goal, so the world jumps from one arrival or assembly completion to the next. At each
event time it runs synchronous rounds (assemblers observe and command, then deliverers, then
the world carries the commands out) until nothing changes, then advances. Nothing here makes
a decision for a robot: it builds Observations, carries messages within communication range,
and executes Commands.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from enum import Enum, StrEnum

import numpy as np

from trussim.controllers.assembler import AssemblerAgent
from trussim.controllers.construction import BuildRules
from trussim.controllers.coverage import (
    CoverageObservation,
    CoverageParams,
    EqualMassCoverage,
    Heard,
    cost,
)
from trussim.controllers.deliverer import POLICIES, DelivererAgent
from trussim.controllers.messages import (
    AssemblerBroadcast,
    AssemblerObservation,
    AssemblerState,
    Command,
    DelivererObservation,
    DelivererState,
    Promise,
    Request,
)
from trussim.controllers.rebuild import RebuildPlan
from trussim.controllers.reveal import RevealedDensity
from trussim.envs import runner
from trussim.envs.coverage_run import (
    CoverageRun,
    FirstCoverage,
    initial_deployment,
    unsettled_reason,
)
from trussim.envs.failures import (
    Failure,
    RobotKind,
    check_failures,
    failure_summary,
    note_detections,
    parse_robot,
    random_failures,
)
from trussim.envs.ledger import CARRIED, HELD, PartLedger
from trussim.envs.runner import Interrupt
from trussim.envs.summary import BuildFacts, EventLog, reconfiguration_summary, shared_summary
from trussim.envs.trace import (
    algorithm_row,
    count_deviation,
    demand_deviation,
    team_masses,
    trace_arrays,
)
from trussim.envs.world import GO_ON, Progress, Quantity, Step, Team
from trussim.errors import ConfigError
from trussim.models.density import Density, same_density, target_density
from trussim.models.reconfig import Reconfiguration
from trussim.models.truss import Truss

#: Rounds at one instant before the world declares the robots livelocked.
MAX_ROUNDS_PER_INSTANT = 200


@dataclass(frozen=True)
class KinematicConfig:
    """A kinematic build. Every field has the default the CLI shows."""

    assemblers: int = 4
    deliverers: int = 4
    assembly_time: float = 5.0  # T_a, seconds per part
    speed: float = 1.0  # m/s, top speed of every robot
    #: metres: the README's table (docs/comm_range_table.py, a-bridge 10 + 10): from 6 m up
    #: balance and construction time are within about a tenth of hearing everyone; below
    #: 5 m they fall off (no more than half the site's 13.9 m diagonal)
    comm_range: float = 6.0
    policy: str = "local-max"
    dim: int = 2  # 2: ground robots (structure projected on z); 3: free-flying robots
    max_time: float = 100_000.0  # s of simulated construction before giving up
    coverage_steps: int = 3000  # ticks of the coverage controller at most
    max_retries: int = 3  # new targets a deliverer tries before returning a part
    order: str = "auto"  # "connected", "free", or "auto" (see construction.BUILD_ORDERS)
    #: robots that fail, and when (s of simulated time: see envs.failures)
    failures: tuple[Failure, ...] = ()
    fail_random: int = 0  # this many assemblers more fail at random times (envs.failures)
    spares: int = 0  # extra parts of each type in the depot
    #: reconfiguration: the workload ratio of taking a part out to putting one in (Eq. 16)
    alpha: float = 1.0
    #: s from the start of the run: the new target of a build given a `switch` is given then
    switch_at: float | None = None
    #: Eq. 12's feed-forward F_i in construction in order (False: the ablation of Fig. 8)
    feed_forward: bool = True

    def __post_init__(self) -> None:
        checks = {
            "assemblers": self.assemblers >= 1,
            "deliverers": self.deliverers >= 1,
            "assembly_time": np.isfinite(self.assembly_time) and self.assembly_time >= 0,
            "speed": np.isfinite(self.speed) and self.speed > 0,
            "comm_range": self.comm_range > 0,
            "max_time": self.max_time > 0,
            "coverage_steps": self.coverage_steps >= 0,
            "max_retries": self.max_retries >= 0,
            "spares": self.spares >= 0,
            "alpha": np.isfinite(self.alpha) and self.alpha > 0,
            "switch_at": self.switch_at is None or (np.isfinite(self.switch_at)
                                                    and 0 < self.switch_at <= self.max_time),
        }
        for name, ok in checks.items():
            if not ok:
                need = ">= 1" if name in ("assemblers", "deliverers") else "positive"
                raise ConfigError(f"invalid {name} = {getattr(self, name)!r}: must be {need}")
        if self.policy not in POLICIES:
            raise ConfigError(f"unknown policy {self.policy!r}; choose one of "
                              f"{', '.join(POLICIES)}")
        if self.dim not in (2, 3):
            raise ConfigError(f"dim must be 2 or 3, got {self.dim}")
        object.__setattr__(self, "failures", check_failures(
            list(self.failures), self.assemblers, self.deliverers, self.max_time,
            self.fail_random))


def depot_position(density: Density) -> np.ndarray:
    """The depot sits at the middle of Q's front (low-y) edge, at ground level."""
    site = density.site
    p = site.lower.copy()
    p[0] = 0.5 * (site.lower[0] + site.upper[0])
    return p


@dataclass
class _Mover:
    position: np.ndarray
    goal: np.ndarray | None = None
    travelled: float = 0.0
    #: (position, goal, delta, distance) as last worked out: the clock asks every mover's
    #: time to its goal, then moves it, from the same two arrays (never changed in place)
    _way: tuple | None = field(default=None, repr=False)

    def arrived(self) -> bool:
        return self.goal is None or self.position.tobytes() == self.goal.tobytes()

    def _delta(self) -> tuple[np.ndarray, float]:
        way = self._way
        if way is not None and way[0] is self.position and way[1] is self.goal:
            return way[2], way[3]
        delta = self.goal - self.position
        d = math.sqrt(float(delta @ delta))
        self._way = (self.position, self.goal, delta, d)
        return delta, d

    def time_to_goal(self, speed: float) -> float:
        if self.goal is None:
            return np.inf
        d = self._delta()[1]
        return d / speed if d > 0 else np.inf

    def advance(self, dt: float, speed: float) -> None:
        if self.goal is None:
            return
        delta, d = self._delta()
        if d == 0.0:
            return
        step = speed * dt
        if step >= d * (1.0 - 1e-12):
            self.position = self.goal.copy()
            self.travelled += d
        else:
            self.position = self.position + delta * (step / d)
            self.travelled += step


@dataclass
class KinematicResult:
    """Everything a run folder holds, before it is written."""

    summary: dict
    events: list[dict]
    trace: dict[str, np.ndarray]
    timing: dict
    coverage: CoverageRun
    density: Density = field(repr=False)


class EventKind(StrEnum):
    """What events.jsonl records of a kinematic build, one kind per line."""

    PICKUP = "pickup"
    RETURN = "return"
    HANDOVER = "handover"
    ASSEMBLING = "assembling"
    PLACED = "placed"
    FAILED = "failed"  # a robot stopped for good (what it held is lost)
    DISASSEMBLING = "disassembling"  # an assembler begins taking a part out
    REMOVED = "removed"  # ... and has it in its hands
    COLLECT = "collect"  # a deliverer takes a part from an assembler
    NEW_TARGET = "new_target"  # the robots are given a new structure to build (--switch-at)


class Action(StrEnum):
    """The Command actions the world carries out (agents write them as plain strings, which
    compare equal to these)."""

    PICKUP = "pickup"
    RETURN = "return"
    HANDOVER = "handover"
    PLACE = "place"
    ACCEPT = "accept"
    FOLLOW = "follow"
    REMOVE = "remove"
    GIVE = "give"
    COLLECT = "collect"


class Round(Enum):
    """How one round at an instant ended, before the world looks at the clock."""

    COMPLETE = "complete"  # every slot is filled
    CHANGED = "changed"  # something moved on: another round at the same instant
    SETTLED = "settled"  # nothing changed: time advances to the next event


@dataclass
class _Assembler:
    """The world's side of one assembling robot: its body, the part in its hands, the slot it
    is assembling, and the news its next observation brings."""

    mover: _Mover
    held: str | None = None  # type of the part in its hands
    task: int | None = None  # the slot it is assembling
    busy_until: float = math.inf  # when that assembly is done
    started: float = math.inf  # when it began
    received_from: int | None = None  # news: the deliverer whose hand-over it took
    placed_slot: int | None = None  # news: the slot it finished
    inbox: list[Promise | Request] = field(default_factory=list)
    removing: bool = False  # its task is taking a part out (reconfiguration)
    removed_slot: int | None = None  # news: the slot it took a part out of
    given_to: int | None = None  # news: the deliverer it handed a part to


@dataclass
class _Team:
    """A team's decisions. An agent whose last step left its state as it was and whose
    inputs are the same again would return the same command, so the world reuses it (a pure
    speed-up; the tests check equal results): `memo` keeps each agent's inputs and command
    while that holds, `asked` its inputs and state when it was last asked."""

    agents: list
    #: a command with messages is never reused: its messages go out once (deliverers)
    once_if_messages: bool
    commands: list[Command] = field(default_factory=list)
    memo: list[tuple[tuple, Command, object] | None] = field(default_factory=list)
    asked: list[tuple[tuple, Enum, object] | None] = field(default_factory=list)
    #: the heard (id, state)s each agent last took in, where its memo leaves them out
    noted: list[tuple | None] = field(default_factory=list)
    #: the commands of the round before, which the world has carried out
    applied: list[Command | None] = field(default_factory=list)
    moved_on: bool = False  # an agent's decision this round changed its state

    def __post_init__(self) -> None:
        self.memo = [None] * len(self.agents)
        self.asked = [None] * len(self.agents)
        self.noted = [None] * len(self.agents)
        self.commands = [None] * len(self.agents)

    def keep(self, commands: list[Command | None]) -> None:
        """The team's commands of this round, the remembered one where an agent was not
        asked; whether an agent asked changed its state (only a decision changes one)."""
        agents, memo, asked, once = self.agents, self.memo, self.asked, self.once_if_messages
        kept: list[Command] = []
        moved_on = False
        for i, cmd in enumerate(commands):
            if cmd is None:
                kept.append(memo[i][1])
                continue
            kept.append(cmd)
            sig, state, alive = asked[i]
            same = agents[i].state is state
            moved_on |= not same
            # (a failed robot's command, made by the world, is never reused: sig None)
            memo[i] = (sig, cmd, alive) if same and sig is not None \
                and not (once and cmd.messages) else None
        self.applied, self.commands = self.commands, kept
        self.moved_on = moved_on


@dataclass
class _Record:
    """What the run reports as it goes: events, trace frames, and the demand deviation at
    each hand-over (the balance figure of the summary)."""

    log: EventLog = field(default_factory=lambda: EventLog(9))
    rows: list[dict] = field(default_factory=list)
    deviations: list[float] = field(default_factory=list)  # in mass units
    count_deviations: list[float] = field(default_factory=list)  # in parts counted
    initial_deviation: float | None = None


@dataclass
class BuildState:
    """Everything one build changes between `begin` and `finish`."""

    first: FirstCoverage  # the team's first coverage (Algorithm 1, line 2), as it goes
    assemblers: list[AssemblerAgent]
    deliverers: list[DelivererAgent]
    bodies: list[_Assembler]
    d_movers: list[_Mover]
    movers: list[_Mover]  # every robot, assemblers first
    everybody: list  # every agent, assemblers first
    broadcasts: list[AssemblerBroadcast]  # the assemblers' latest, by id
    a_team: _Team
    d_team: _Team
    record: _Record = field(default_factory=_Record)
    t: float = 0.0
    rounds_here: int = 0  # rounds at this instant so far
    moved: bool = True  # robots moved since who-hears-whom was worked out
    hears_a: np.ndarray | None = None  # [i, j]: assembler i hears assembler j
    hears_d: np.ndarray | None = None  # [j, i]: deliverer j hears assembler i
    near_a: list[list[int]] = field(default_factory=list)  # whom each assembler hears
    near_d: list[tuple[int, ...]] = field(default_factory=list)  # ... and each deliverer
    everyone: bool = False  # every robot hears every assembler (the usual case)
    tick: int = 0  # coverage ticks so far (a tick is due at tick * dt)
    silent: dict[int, float] = field(default_factory=dict)  # assembler: from when unheard
    quiet: frozenset[int] = frozenset()  # assemblers unheard now
    d_silent: dict[int, float] = field(default_factory=dict)  # deliverer: from when stopped
    d_quiet: frozenset[int] = frozenset()  # deliverers stopped now
    failures: list[dict] = field(default_factory=list)  # what each failure did, as it went
    short: str | None = None  # why the structure can no longer be finished (parts lost)
    #: a failure is due now: first a round in which everyone hears everyone where they are
    #: (robots broadcast all the time; the world otherwise asks only on change)
    failing: bool = False
    news: bool = False  # an assembler's broadcast changed this round
    prefetched: tuple | None = None  # the centres the regions were last prefetched for


class KinematicWorld:
    """One build of `truss` by point robots, deterministic given the Generator."""

    #: a world's name in its summary
    name = "kinematic"
    #: rounds between the runner's health checks: a NaN cannot spread far in 16 rounds, and
    #: checking every round would cost a tenth of the build's time
    health_every = 16

    def __init__(self, truss: Truss, config: KinematicConfig, rng: np.random.Generator,
                 coverage_params: CoverageParams | None = None,
                 coverage: EqualMassCoverage | None = None,
                 rebuild: Reconfiguration | None = None, switch: Reconfiguration | None = None,
                 trace: bool = True):
        """`coverage`, if given, is another world's coverage brain for the same structure and
        team size, handed on so that builds of a sweep share its memo of regions (a pure
        speed-up: the same inputs give the same regions). `rebuild`: a reconfiguration of
        its `source` into its `target` (Sec. IV-C); `truss` is then its union. `switch`: the
        build is of its `source` from nothing, until `config.switch_at`, when its `target`
        is given and what stands by then is reconfigured into it. `trace`: False for a
        build whose trace.npz no one reads (a sweep's that keeps no run folder): it records
        no frames, unless failures need them for their recovery times; its summary and
        events are the same."""
        if (rebuild or switch) is not None and truss is not (rebuild or switch).union:
            raise ConfigError("a reconfiguration is built over its union truss")
        if (switch is None) != (config.switch_at is None) or (switch and rebuild):
            raise ConfigError("a new target during the build needs both switch and "
                              "switch_at (and no rebuild: it starts from nothing)")
        self.truss = truss
        self.config = config
        self.rng = rng
        self.rebuild = rebuild
        self.switch = switch  # (None once given)
        self.density = (target_density(truss, config.dim) if (rebuild or switch) is None
                        else switch.source_density(config.dim) if switch is not None
                        else rebuild.difference_density(config.dim, config.alpha))
        params = coverage_params or CoverageParams(max_speed=config.speed,
                                                   feed_forward=config.feed_forward)
        if coverage is not None and not (
                coverage.params == params and coverage.n_robots == config.assemblers
                and same_density(coverage.density, self.density)):
            raise ConfigError("a coverage brain handed to a build must be for the same "
                              "structure, dimension, team size and parameters")
        self.coverage = coverage or EqualMassCoverage(self.density, config.assemblers, params)
        start = rebuild.start if rebuild is not None else frozenset()
        goal = switch.source_slots if switch is not None else None
        self.rules = BuildRules(truss, config.order, start=start, goal=goal,
                                removed=start - rebuild.goal if rebuild else frozenset())
        if rebuild is not None and self.rules.reveals:
            raise ConfigError("--order connected (construction in order) is for a build from "
                              "nothing; a reconfiguration starts from a standing structure: "
                              "use --order grounded, free or auto")
        #: construction in order: the density the robots partition by is revealed as the
        #: structure grows, at the rate phi_t / T_a (Sec. IV-B)
        self.reveal = (RevealedDensity(self.density, self.rules, config.assembly_time)
                       if self.rules.reveals else None)
        self.types = truss.part_types
        self.depot = depot_position(self.density)
        self._depot_bytes = self.depot.tobytes()  # a deliverer is at the depot: these bytes
        self.ledger = PartLedger(truss, self.types, config.spares, start=start,
                                 goal=goal if rebuild is None else rebuild.goal)
        #: what a deliverer knows of a reconfiguration's slots
        self.plan = None if rebuild is None else RebuildPlan(
            self.density, self.rules.addable, self.rules.removal, self.rules.type_of)
        self._names = tuple([f"assembler{i}" for i in range(config.assemblers)]
                            + [f"deliverer{j}" for j in range(config.deliverers)])
        #: no placement for this long while robots work is a livelock: a hundred trips
        #: across the site and back, each with an assembly (the longest gap between two
        #: placements in a build that goes on is a few trips)
        site = self.density.site
        diagonal = float(np.linalg.norm(site.upper - site.lower))
        self.livelock_time = max(1000.0, 100.0 * (2.0 * diagonal / config.speed
                                                  + config.assembly_time))
        self.state: BuildState | None = None  # from begin()
        self._silences: dict[int, float] = {}  # assembler: from when (`silence`)
        self._stops: dict[int, float] = {}  # deliverer: from when
        self._start_key: tuple | None = None  # (prepare)
        self._trace = trace
        self._frames = True  # (prepare: whether it records trace frames)
        #: a deliverer on its way, or waiting on its chosen robot, is asked again only when
        #: what it reads then changes (`_observe_deliverers`): true where its choices read
        #: neither where it is on the way nor the other robots' broadcasts but for their
        #: states (no revealed density, no reconfiguration, no travel-weighing policy)
        self._lean_signatures = (self.reveal is None and rebuild is None and switch is None
                                 and config.policy != "local-travel")
        self._resumed = False  # its first coverage was copied from an earlier build's
        for f in config.failures:
            self.fail_robot(f.robot, f.at)

    # -- the run --------------------------------------------------------------------------
    def run(self, *, interrupt: Interrupt | None = None,
            progress: Callable[[Progress], None] | None = None) -> KinematicResult:
        """The whole build, driven by the runner."""
        self.prepare()
        return runner.run(self, interrupt=interrupt, progress=progress)

    def prepare(self) -> None:
        """Deploy the assemblers: the row `begin` starts from."""
        self._wall0 = time.perf_counter()
        self._start_key = self._first_coverage_key()
        self._frames = self._trace or bool(self._silences or self._stops
                                           or self.config.fail_random)
        self._initial = initial_deployment(self.density.site, self.depot,
                                           self.config.assemblers, self.rng)

    def silence(self, assembler: int, at: float) -> None:
        """From time `at` (s), no robot hears assembler `assembler` and it does nothing (a
        robot whose radio and drive have failed): what its neighbours do about it is theirs."""
        if not 0 <= assembler < self.config.assemblers:
            raise ConfigError(f"no assembler {assembler}: the team has "
                              f"{self.config.assemblers} (0-{self.config.assemblers - 1})")
        self._silences[assembler] = float(at)

    def fail_robot(self, robot: str, at: float) -> None:
        """Robot `robot` ("assembler1", "deliverer0") fails at time `at` (s): it stops where
        it is, says and does nothing more, and what it holds is lost. No agent is told."""
        kind, index = parse_robot(robot, self.config.assemblers, self.config.deliverers)
        if kind is RobotKind.ASSEMBLER:
            self.silence(index, at)
        else:
            self._stops[index] = float(at)

    def begin(self) -> Step:
        """The agents at the deployment row, the deliverers at the depot; the first coverage
        runs inside the agents, on coverage ticks that are events like any other."""
        if self._resume_first_coverage():
            return GO_ON
        cfg = self.config
        na, nd = cfg.assemblers, cfg.deliverers
        initial = self._initial
        seeds = self.rng.spawn(nd)
        assemblers = [AssemblerAgent(i, self.truss, self.rules, self.coverage, initial[i],
                                     comm_range=cfg.comm_range, max_speed=cfg.speed,
                                     reveal=self.reveal)
                      for i in range(na)]
        deliverers = [DelivererAgent(j, self.density, self.types, self.depot, cfg.policy,
                                     seeds[j], cfg.max_retries, reveal=self.reveal,
                                     rebuild=self.plan,
                                     metres_per_assembly=cfg.speed * cfg.assembly_time,
                                     hearing=cfg.comm_range)
                      for j in range(nd)]
        bodies = [_Assembler(_Mover(initial[i].copy())) for i in range(na)]
        d_movers = [_Mover(self.depot.copy()) for _ in range(nd)]
        self.state = BuildState(
            first=FirstCoverage(self.coverage.params.dt),
            assemblers=assemblers, deliverers=deliverers, bodies=bodies, d_movers=d_movers,
            movers=[b.mover for b in bodies] + d_movers, everybody=assemblers + deliverers,
            # what each assembler announces before its first round: its id and centre
            broadcasts=[a.broadcast(b.mover.position)
                        for a, b in zip(assemblers, bodies, strict=True)],
            a_team=_Team(assemblers, False), d_team=_Team(deliverers, True),
            silent=dict(self._silences), d_silent=dict(self._stops))
        return GO_ON

    def agents(self, team: Team) -> list:
        """The team's agents, for the runner to make them decide."""
        s = self.state
        return s.assemblers if team is Team.ASSEMBLERS else s.deliverers

    def observe(self, team: Team) -> list:
        """One observation per robot of the team (None: it keeps its last command)."""
        if team is Team.ASSEMBLERS:
            return self._observe_assemblers()
        return self._observe_deliverers()

    def command(self, team: Team, commands: list) -> None:
        """The team's decisions of this round; the assemblers' broadcasts are what the
        deliverers hear next. A silent assembler does nothing and is heard by no one."""
        s = self.state
        if team is Team.DELIVERERS:
            for j in s.d_quiet:
                commands[j] = Command()
                s.d_team.asked[j] = (None, s.deliverers[j].state, None)  # (it decides nothing)
            s.d_team.keep(commands)
            return
        for i in s.quiet:
            commands[i] = Command(broadcast=s.broadcasts[i])
            s.a_team.asked[i] = (None, s.assemblers[i].state, None)
        s.a_team.keep(commands)
        before = s.broadcasts
        s.broadcasts = [c.broadcast for c in s.a_team.commands]
        # the partition's news keeps the instant going (each coverage tick takes three rounds);
        # the rest is heard at the next event, as a robot on the move is heard from its new
        # position
        s.news = any(a.cover_version != b.cover_version
                     for a, b in zip(before, s.broadcasts, strict=True))
        if not s.first.positions:  # the deployment, with the masses of its first regions
            self._record_coverage()
            self._record_frame()

    def advance(self) -> Step:
        """The world carries the round's commands out; once a round changes nothing, time
        jumps to the next arrival or assembly completion."""
        s = self.state
        outcome = self._carry_out()
        if outcome is Round.COMPLETE:
            return Step(True, None)
        if outcome is Round.CHANGED:
            s.rounds_here += 1
            if s.rounds_here > MAX_ROUNDS_PER_INSTANT:
                return Step(True, f"livelock: robots kept changing their minds at "
                                  f"t = {s.t:.3f} s")
            return GO_ON
        s.rounds_here = 0
        return self._next_event()

    def finish(self, reason: str | None) -> KinematicResult:
        """The result of a build that ended with `reason` (None: complete)."""
        s = self.state
        self._record_frame()
        wall = time.perf_counter() - self._wall0
        cfg, rec, first = self.config, s.record, s.first
        coverage = first.run(self._partition_reason() if first.done else None)
        t0 = first.end if first.done else s.t
        facts = BuildFacts(
            "kinematic", self.truss.name, cfg.policy, self.rules.order, cfg.assemblers,
            cfg.deliverers, round(s.t - t0, 9), coverage, coverage.final_cost,
            self.ledger, len(rec.deviations), np.array([m.travelled for m in s.d_movers]),
            rec.initial_deviation, max(rec.deviations) if rec.deviations else None,
            float(self.density.weights.mean()), max(rec.count_deviations, default=None))
        summary = shared_summary(facts, reason is None, reason)
        summary["coverage_settled"] = bool(coverage.settled)
        if self.rebuild is not None:
            summary["reconfiguration"] = self._rebuild_summary()
        summary.update(failure_summary(s.failures, rec.rows, s.silent, cfg.assemblers,
                                       self.ledger.spares))
        timing = {"wall_s": wall, "coverage_wall_s": first.wall,
                  "construction_wall_s": wall - first.wall,
                  "events": len(rec.log.events),
                  # (its first coverage copied from an earlier build of the same key)
                  "coverage_shared": self._resumed}
        trace = trace_arrays(rec.rows, coverage)
        trace["depot"] = self.depot
        return KinematicResult(summary, rec.log.events, trace, timing, coverage,
                               self.density)

    def _rebuild_summary(self) -> dict:
        """What a reconfiguration did with the parts (`PartLedger.reuse`) and its slots."""
        return reconfiguration_summary(self.rebuild, self.ledger, self.config.alpha,
                                       self.config.switch_at)

    def progress(self) -> Progress:
        """Parts placed, construction time, pick-ups and returns: the runner's progress line
        and livelock rule."""
        s, ledger = self.state, self.ledger
        log = s.record.log
        t0 = s.first.end if s.first.done else 0.0
        return Progress(ledger.work_done(), ledger.work_total(), s.t - t0,
                        log.count(EventKind.PICKUP), log.count(EventKind.RETURN))

    def health(self) -> Iterator[Quantity]:
        """What must stay finite, named by robot: positions, goals, region masses."""
        s, names = self.state, self._names
        yield Quantity("position", names, np.array([m.position for m in s.movers]))
        goals = [m.goal if m.goal is not None else m.position for m in s.movers]
        yield Quantity("goal", names, np.array(goals))
        yield Quantity("mass", names[:self.config.assemblers],
                       np.array([a.mass for a in s.assemblers]))

    # -- observations -----------------------------------------------------------------------
    def _hear(self) -> None:
        """Who hears whom: it changes only when the robots move."""
        s, r, dim = self.state, self.config.comm_range, self.config.dim
        na = len(s.bodies)
        # (every robot against every assembler at once: movers are the assemblers first)
        pos = np.array([m.position for m in s.movers]).reshape(len(s.movers), dim)
        gap = pos[:, None, :] - pos[None, :na, :]
        hears = np.sqrt(np.add.reduce(gap * gap, axis=2)) <= r  # (np.linalg.norm's own sum)
        s.hears_a, s.hears_d = hears[:na], hears[na:]
        if s.quiet:
            silent = list(s.quiet)
            s.hears_a[:, silent] = False
            s.hears_d[:, silent] = False
        s.everyone = bool(s.hears_a.all() and s.hears_d.all())
        if not s.everyone:
            # whom each robot hears, as index lists (worked out once per move, used every
            # round; when everyone hears everyone, the rounds need none)
            near_a = _heard_lists(s.hears_a)
            s.near_a = [[j for j in row if j != i] for i, row in enumerate(near_a)]
            s.near_d = _heard_lists(s.hears_d)
        s.moved = False

    def _observe_assemblers(self) -> list[AssemblerObservation | None]:
        """What each assembler senses and hears in range now; None for one whose inputs are
        those of its last, settled step (it would decide the same again)."""
        s = self.state
        if s.moved:
            self._hear()
        t, everyone = s.t, s.everyone
        if s.failing:  # (everyone hears where everyone is now, and says so)
            s.broadcasts = [b if i in s.quiet else b.moved_to(s.bodies[i].mover.position.copy(), t)
                            for i, b in enumerate(s.broadcasts)]
        broadcasts, memo, asked = s.broadcasts, s.a_team.memo, s.a_team.asked
        self._prefetch_regions()
        # what an assembler takes from a broadcast is all in its peer version, but for where
        # its sender is (its failure detector would only judge from an older sighting)
        said = tuple([(b.id, b.peer_version) for b in broadcasts])
        out: list[AssemblerObservation | None] = []
        quiet, failing = s.quiet, s.failing
        for i, (agent, body) in enumerate(zip(s.assemblers, s.bodies, strict=True)):
            if i in quiet:
                out.append(None)
                continue
            near_ids = said[:i] + said[i + 1:] if everyone else \
                tuple([said[j] for j in s.near_a[i]])
            m = body.mover
            # an assembler still covering is asked at every instant (it knows its ticks), and
            # one whose own timer is due (a neighbour missed, a promise overdue)
            tick = t if (broadcasts[i].covering or failing
                         or agent.wake_at() <= t + 1e-9) else None
            if tick is not None and agent.awaits_a_round():  # (asked again, it decides)
                tick = (t, s.rounds_here)
            sig = (m.position.tobytes(), _bytes(m.goal), body.held, body.received_from,
                   body.placed_slot, body.removed_slot, body.given_to, near_ids, tick)
            kept = memo[i]
            if not body.inbox and kept is not None:
                if kept[0] == sig:
                    out.append(None)  # same inputs, settled agent: same command
                    continue
                old = kept[0]
                if old[:7] == sig[:7] and old[8] == tick:
                    near = broadcasts[:i] + broadcasts[i + 1:] if everyone else \
                        [broadcasts[j] for j in s.near_a[i]]
                    if _nothing_new(kept[2], near, agent._known_frozen, self.reveal is not None):
                        memo[i] = (sig, kept[1], near)
                        out.append(None)
                        continue
            near = broadcasts[:i] + broadcasts[i + 1:] if everyone else \
                [broadcasts[j] for j in s.near_a[i]]
            out.append(AssemblerObservation(
                id=i, time=t, position=m.position.copy(),
                goal=None if m.goal is None else m.goal.copy(), arrived=m.arrived(),
                held=body.held, received_from=body.received_from,
                placed_slot=body.placed_slot, inbox=tuple(body.inbox), heard=tuple(near),
                removed_slot=body.removed_slot, given_to=body.given_to))
            body.inbox = []
            body.received_from = body.placed_slot = body.removed_slot = body.given_to = None
            asked[i] = (sig, agent.state, near)
        return out

    def _prefetch_regions(self) -> None:
        """Once the centres have moved, every assembler's region from the centres of all the
        others, in one batch (for speed: it is the cell the robot computes itself, bit for
        bit, when it has heard from every one of them, now or before, since they last moved;
        it then finds the cell in the coverage memo)."""
        s = self.state
        if self.reveal is not None:  # (each robot's density is its own view)
            return
        centres = tuple(b.centre for b in s.broadcasts)
        if s.prefetched is not None and all(
                a is b for a, b in zip(centres, s.prefetched, strict=True)):
            return
        s.prefetched = centres
        live = [i for i in range(len(centres)) if i not in s.quiet]
        self.coverage.prefetch([CoverageObservation(i, centres[i], tuple(
            Heard(j, centres[j], 0.0) for j in live if j != i)) for i in live])

    def _observe_deliverers(self) -> list[DelivererObservation | None]:
        """What each deliverer senses and hears: the assemblers' broadcasts of this round."""
        s, ledger = self.state, self.ledger
        t, everyone = s.t, s.everyone
        broadcasts, memo, asked = s.broadcasts, s.d_team.memo, s.d_team.asked
        noted = s.d_team.noted
        depot_bytes = self._depot_bytes
        # (deliverers near one another hear the same assemblers: each set is made once)
        # [heard, their identities, their (id, state)s]
        sets: dict[tuple[int, ...] | None, list] = {}
        if everyone:
            sets[None] = [tuple(broadcasts), tuple(map(id, broadcasts)), None]
        stock_now = None  # (the depot's stock, read once)
        carried = ledger.carried_types(len(s.deliverers))
        lean = self._lean_signatures
        out: list[DelivererObservation | None] = []
        quiet = s.d_quiet
        for j, (agent, m) in enumerate(zip(s.deliverers, s.d_movers, strict=True)):
            if j in quiet:
                out.append(None)
                continue
            key = None if everyone else s.near_d[j]
            got = sets.get(key)
            if got is None:
                heard = tuple([broadcasts[i] for i in key])
                got = sets[key] = [heard, tuple(map(id, heard)), None]
            p = m.position
            p_bytes = p.tobytes()
            at_depot = p_bytes == depot_bytes
            carrying = carried[j]
            goal_bytes = None if m.goal is None else m.goal.tobytes()
            stock = states = None
            state = agent.state
            if lean and state is DelivererState.IDLE:
                # (one that waits for the assemblers it hears to leave IDLE decides by that
                # alone, and notes their states)
                states = _states(got)
                sig = (_IDLE_AMONG, p_bytes, goal_bytes, carrying,
                       any(st is AssemblerState.IDLE for _, st in states))
            elif lean and state in _ON_THE_WAY and not at_depot and \
                    goal_bytes is not None and p_bytes != goal_bytes:
                # (a deliverer on its way decides nothing until it arrives: where it is on
                # the way is no input, and who it hears in which state it only notes)
                sig = (_TRAVELLING, goal_bytes, carrying)
                states = _states(got)
            elif lean and state is DelivererState.TO_ASSEMBLY and not at_depot and \
                    t + _PATIENCE_MARGIN < agent.patience_ends():
                # (one that goes to or waits at its chosen robot, its patience not yet run
                # out, changes its mind only for that robot's state, and, once that robot
                # waits, its place and what it can take, and whether it has got there: the
                # rest of its broadcast and the others' are no input until then, and their
                # states it only notes)
                states = _states(got)
                chosen = agent.chosen
                said, where = None, p_bytes
                if everyone or chosen in key:
                    b = broadcasts[chosen]
                    if b.state is AssemblerState.WAITING:
                        said = (b.position.tobytes(), b.can_accept)
                        where = p_bytes == goal_bytes
                    else:
                        said = b.state
                sig = (_WAITING_ON, where, goal_bytes, carrying, said)
            else:
                if at_depot and stock_now is None:
                    stock_now = ledger.stock()
                stock = stock_now if at_depot else None
                # (one whose patience has run out is asked at every instant, as it would be
                # every round: time is then an input)
                late = t if t + _PATIENCE_MARGIN >= agent.wake_at() else None
                sig = (p_bytes, goal_bytes, carrying, stock, got[1], late)
            if memo[j] is not None and memo[j][0] == sig:
                if states is not None and states != noted[j]:
                    # (what a step would take from this round: the command stays the one
                    # remembered)
                    agent.hear_states(t, states, carrying)
                    noted[j] = states
                out.append(None)
                continue
            noted[j] = states
            heard = got[0]
            out.append(DelivererObservation(
                id=j, time=t, position=p.copy(), goal=None if m.goal is None else m.goal.copy(),
                arrived=m.arrived(), carrying=carrying, at_depot=at_depot, depot_stock=stock,
                heard=heard))
            # (the broadcasts are kept alive with the signature that names them by identity:
            # an identity is never another broadcast's while the memo holds it)
            asked[j] = (sig, state, heard)
        return out

    # -- carrying commands out -------------------------------------------------------------
    def _carry_out(self) -> Round:
        """Goals and messages first, then pick-ups, returns and hand-overs, then assembly
        starts; whether anything changed decides whether the instant goes on."""
        s = self.state
        a_cmds, d_cmds = s.a_team.commands, s.d_team.commands
        changed = False
        # (a command carried out in the round before, reused, sets the goal it set then:
        # nothing but a failure changes a goal between rounds, and a failed robot's
        # commands are new each round)
        for body, c, was in zip(s.bodies, a_cmds, s.a_team.applied, strict=True):
            if c is not was:
                changed |= _set_goal(body.mover, c.goal)
        for m, c, was in zip(s.d_movers, d_cmds, s.d_team.applied, strict=True):
            if c is not was:
                changed |= _set_goal(m, c.goal)
            if c.messages:
                changed = True
                for to, msg in c.messages:
                    s.bodies[to].inbox.append(msg)
        changed |= self._deliverer_actions(d_cmds, a_cmds)
        changed |= self._start_assemblies(a_cmds)
        changed |= s.a_team.moved_on or s.d_team.moved_on
        changed |= s.news
        if self.ledger.all_placed() and self.switch is None:
            return Round.COMPLETE
        return Round.CHANGED if changed else Round.SETTLED

    def _deliverer_actions(self, d_cmds: list[Command], a_cmds: list[Command]) -> bool:
        """Pick-ups and returns at the depot, hand-overs to an assembler that accepts the
        part where the two robots meet; True if any took place."""
        s, ledger, depot = self.state, self.ledger, self.depot
        changed = False
        for j, c in enumerate(d_cmds):
            action = c.action
            if action not in _DELIVERER_ACTIONS:  # (travelling, approaching, waiting)
                continue
            position = s.d_movers[j].position
            if action == Action.PICKUP and np.array_equal(position, depot):
                part = ledger.dispense(c.target, j)
                if part is not None:
                    changed = True
                    self._event(EventKind.PICKUP, robot=f"deliverer{j}", part=part,
                                type=c.target)
            elif action == Action.RETURN and np.array_equal(position, depot):
                part = ledger.restock(j)
                changed = True
                self._event(EventKind.RETURN, robot=f"deliverer{j}", part=part)
            elif action == Action.HANDOVER:
                changed |= self._hand_over(j, int(c.target), a_cmds)
            elif action == Action.COLLECT:
                changed |= self._collect(j, int(c.target), a_cmds)
        return changed

    def _collect(self, j: int, i: int, a_cmds: list[Command]) -> bool:
        """Deliverer j takes the part assembler i has taken out, if i gives it to j and the
        two stand in one place (a hand-over reversed)."""
        s, ledger = self.state, self.ledger
        ac, body = a_cmds[i], s.bodies[i]
        if not (ac.action == Action.GIVE and j in (ac.target or ()) and body.held is not None
                and ledger.carried_part(j) is None
                and np.array_equal(s.d_movers[j].position, body.mover.position)):
            return False
        part = ledger.pass_to(i, j)
        self._event(EventKind.COLLECT, robot=f"deliverer{j}", source=f"assembler{i}",
                    part=part, type=body.held)
        body.held = None
        body.given_to = j
        return True

    def _hand_over(self, j: int, i: int, a_cmds: list[Command]) -> bool:
        """Deliverer j gives its part to assembler i if i accepts that type, has free hands
        and stands where j does."""
        s, ledger = self.state, self.ledger
        part_type = ledger.carried_type(j)
        ac, body = a_cmds[i], s.bodies[i]
        if not (ac.action == Action.ACCEPT and part_type in (ac.target or ())
                and body.held is None
                and np.array_equal(s.d_movers[j].position, body.mover.position)):
            return False
        part = ledger.hand_over(j, i)
        body.held = part_type
        body.received_from = j
        self._event(EventKind.HANDOVER, robot=f"deliverer{j}", to=f"assembler{i}", part=part,
                    type=part_type)
        self._record_deviation()
        return True

    def _start_assemblies(self, a_cmds: list[Command]) -> bool:
        """Assemblers told to place start their T_a of work on the slot; True if any did."""
        s = self.state
        changed = False
        for i, (body, c) in enumerate(zip(s.bodies, a_cmds, strict=True)):
            removing = c.action == Action.REMOVE
            if (c.action == Action.PLACE or removing) and body.task is None:
                # (taking a part out costs what putting it in does: the paper's alpha = 1)
                body.task = int(c.target)
                body.removing = removing
                body.started = s.t
                body.busy_until = s.t + self.config.assembly_time
                changed = True
                self._event(EventKind.DISASSEMBLING if removing else EventKind.ASSEMBLING,
                            robot=f"assembler{i}", slot=self.truss.slots[body.task].key)
        return changed

    # -- time -------------------------------------------------------------------------------
    def _next_event(self) -> Step:
        """Move every robot on to the next arrival, assembly completion, coverage tick or
        silence, and finish the assemblies due then; over if nothing can happen any more or
        time is up."""
        s, cfg, ledger = self.state, self.config, self.ledger
        ended = not s.first.done
        self._watch_first_coverage()
        ended &= s.first.done
        if s.failures:
            note_detections(s.failures, s.assemblers, lambda k: k not in s.quiet,
                            round(s.t, 9))
        if s.short is not None:
            return Step(True, s.short)
        if s.failing:  # the round before the failure has been heard: it takes effect
            s.failing = False
            self._silence_due()
            if self.switch is not None and self.config.switch_at <= s.t + 1e-12:
                self._give_new_target()
            self._record_frame()
            if len(s.quiet) == len(s.assemblers):
                return Step(True, f"every assembler failed (the last at t = {s.t:.1f} s): "
                                  "no robot is left to build")
            return GO_ON
        if s.first.done and s.first.end == s.t and (why := self._partition_reason()):
            return Step(True, why)  # regions that overlap: no build can follow from that
        speed = cfg.speed
        # (a robot following its moving centre arrives at no event: it is there by the tick)
        times = [b.mover.time_to_goal(speed) for b, c in zip(s.bodies, s.a_team.commands,
                                                             strict=True)
                 if c.action != Action.FOLLOW]
        times += [m.time_to_goal(speed) for m in s.d_movers]
        dt_move = min(times, default=np.inf)
        dt_done = min(b.busy_until for b in s.bodies) - s.t
        t_tick, t_silence = self._next_tick(), min(
            [at for i, at in s.silent.items() if i not in s.quiet]
            + [at for j, at in s.d_silent.items() if j not in s.d_quiet]
            # (a new target is given at its time, after a round in which all hear all)
            + ([cfg.switch_at] if self.switch is not None else []), default=np.inf)
        t_tick = min(t_tick, min([a.wake_at() for i, a in enumerate(s.assemblers)
                                  if i not in s.quiet], default=np.inf))
        dt = min(dt_move, dt_done, t_tick - s.t, t_silence - s.t)
        if not np.isfinite(dt):
            stock = dict(zip(self.types, ledger.stock(), strict=True))
            return Step(True, f"stalled: no robot can move or finish a part (depot stock "
                              f"{stock}, {ledger.placed_count()} of {ledger.total} placed)")
        t0 = s.first.end if s.first.done else 0.0
        if s.t + dt - t0 > cfg.max_time:
            return Step(True, f"max-time: {cfg.max_time} s of construction reached")
        for m in s.movers:
            m.advance(dt, speed)
        s.moved = True
        s0 = s.t
        # (ticks and silences at their exact times: sums of dt would drift off them)
        s.t = t_tick if dt == t_tick - s.t else (t_silence if dt == t_silence - s.t
                                                 else s.t + dt)
        for i, body in enumerate(s.bodies):
            if body.busy_until <= s.t + 1e-12:
                (self._take_out if body.removing else self._place)(i, body)
        s.failing = dt == t_silence - s0
        self._record_frame()
        if ended:
            self._keep_first_coverage()
        return GO_ON

    def _next_tick(self) -> float:
        """When the next coverage tick falls (inf while no assembler is covering)."""
        s = self.state
        dt = self.coverage.params.dt
        if s.tick * dt <= s.t + 1e-9:  # that tick is this instant's or past
            s.tick = math.floor(s.t / dt + 1e-9) + 1
        covering = any(b.covering for i, b in enumerate(s.broadcasts) if i not in s.quiet)
        return s.tick * dt if covering else np.inf

    def _silence_due(self) -> None:
        """Robots whose failure is due stop; what they held or carried is lost."""
        s = self.state
        for i, at in s.silent.items():
            if i not in s.quiet and at <= s.t + 1e-12:
                s.quiet = s.quiet | {i}
                body = s.bodies[i]
                body.busy_until = math.inf  # a silent robot finishes nothing
                body.mover.goal = None
                lost = self.ledger.lose(HELD, i) if body.held is not None else None
                body.held = body.task = None
                body.inbox = []
                self._failed(f"assembler{i}", lost, s.assemblers[i].state)
        for j, at in s.d_silent.items():
            if j not in s.d_quiet and at <= s.t + 1e-12:
                s.d_quiet = s.d_quiet | {j}
                s.d_movers[j].goal = None
                lost = self.ledger.lose(CARRIED, j)
                self._failed(f"deliverer{j}", lost, s.deliverers[j].state)

    def _failed(self, robot: str, lost: int | None, state: Enum) -> None:
        s = self.state
        s.moved = True
        s.failures.append({"robot": robot, "at": round(s.t, 9), "state": state.value,
                           "lost_part": lost, "detected_at": None})
        self._event(EventKind.FAILED, robot=robot, state=state.value, lost_part=lost)
        if lost is not None and (why := self.ledger.shortfall()) is not None:
            s.short = why

    # -- a first coverage shared by builds that differ only after it -------------------------
    def _first_coverage_key(self) -> tuple | None:
        """What the first coverage follows from: everything but the assembly time, which
        only construction reads (None: a build that keeps no start, one with failures, a
        revealed density or a reconfiguration)."""
        cfg = self.config
        if (self.reveal or self.rebuild or self.switch) is not None or \
                cfg.failures or cfg.fail_random or self._silences or self._stops:
            return None
        bits = self.rng.bit_generator
        seq = bits.seed_seq
        return (id(self.truss), repr(dataclasses.replace(cfg, assembly_time=0.0)),
                repr(bits.state), repr((seq.entropy, seq.spawn_key, seq.n_children_spawned)))

    def _shared(self) -> dict:
        """The objects a kept start shares with the world that resumes it (never copied:
        the brain and its memo, whose cells robots tell apart by identity, the structure and
        its rules)."""
        brain = self.coverage
        keep = [brain, self.truss, self.density, self.rules, self.types,
                *brain.remembered()]
        return {id(x): x for x in keep}

    def _keep_first_coverage(self) -> None:
        """The build as its first coverage ended, kept in the brain for the next build of
        the same key (a sweep's builds that differ only in T_a)."""
        key = self._start_key
        if key is None or key in self.coverage.starts:
            return
        self.coverage.starts[key] = self._copied((self.state, self.ledger, self.rng))

    def _resume_first_coverage(self) -> bool:
        """Start from a kept first coverage of this build's key, if there is one: a copy of
        it, as this build would have reached it (its deliverers told this T_a)."""
        kept = self.coverage.starts.get(self._start_key) if self._start_key else None
        if kept is None:
            return False
        self.state, self.ledger, self.rng = self._copied(kept)
        self.state.first.wall = time.perf_counter() - self._wall0  # (this build's own)
        self._resumed = True
        for d in self.state.deliverers:
            d.metres_per_assembly = self.config.speed * self.config.assembly_time
        return True

    def _copied(self, kept: tuple) -> tuple:
        """A deep copy of (state, ledger, rng), the shared objects left as they are; a
        deliverer's memo names the broadcasts it heard by identity: the copies' now."""
        memo = self._shared()
        out = copy.deepcopy(kept, memo)
        renamed = {old: id(new) for old, new in memo.items()}
        team = out[0].d_team
        team.memo = [m if m is None else _renamed(m, renamed) for m in team.memo]
        return out

    def _watch_first_coverage(self) -> None:
        """At the end of an instant: a coverage tick's row of the first coverage, or its end
        (the last assembler has left IDLE)."""
        s = self.state
        first = s.first
        if first.done:
            return
        if all(a.state is not AssemblerState.IDLE for a in s.assemblers):
            first.end = s.t
            first.wall = time.perf_counter() - self._wall0
            self._draw_failures()
            self._record_coverage()
            s.record.initial_deviation = demand_deviation(s.assemblers)
            return
        dt = self.coverage.params.dt
        if abs(s.t - round(s.t / dt) * dt) <= 1e-9:
            self._record_coverage()

    def _draw_failures(self) -> None:
        """`fail_random` assemblers not already set to fail, at random times into the
        construction that starts now (from the failure stream of the run's own seed)."""
        cfg, s = self.config, self.state
        if not cfg.fail_random:
            return
        spared = [i for i in range(cfg.assemblers) if i not in s.silent]
        seed = self.rng.bit_generator.seed_seq.entropy
        for f in random_failures(cfg.fail_random, len(spared), seed, start=s.t):
            s.silent[spared[f.index]] = f.at

    def _record_coverage(self) -> None:
        s = self.state
        s.first.record(np.array([a.centre for a in s.assemblers]), self._masses())

    def _partition_reason(self) -> str | None:
        """Why the first coverage's regions are no partition of Q (robots that hear no one
        each claim what they see), or None."""
        return unsettled_reason(self._masses(), self.config.comm_range)

    def _masses(self, quiet: frozenset[int] = frozenset()) -> np.ndarray:
        """Each region's mass over an equal share, as the world sees them: the robots' own
        regions, or in construction in order the partition of the true revealed density by
        the live centres (robots hold their own views of it)."""
        s = self.state
        if self.reveal is None:
            return team_masses(s.assemblers, self.coverage.unit_mass(1), quiet)
        tasks = {b.task: b.started for b in s.bodies if b.task is not None}
        view = self.reveal.view(s.t, frozenset(np.flatnonzero(self.ledger.slot_placed).tolist()),
                                tasks)
        return self.coverage.partition_masses([a.centre for a in s.assemblers], quiet,
                                              view.density, view.key)

    def _record_deviation(self) -> None:
        """The balance at a hand-over: in mass units, and in parts counted."""
        s = self.state
        s.record.deviations.append(demand_deviation(s.assemblers))
        s.record.count_deviations.append(count_deviation(s.assemblers))

    def _place(self, i: int, body: _Assembler) -> None:
        """Assembler i's part goes into the slot it was assembling."""
        slot = body.task
        part = self.ledger.place(i, slot)
        body.busy_until = math.inf
        body.task = body.held = None
        body.placed_slot = slot
        self._event(EventKind.PLACED, robot=f"assembler{i}", part=part,
                    slot=self.truss.slots[slot].key, type=self.rules.type_of[slot])

    def _give_new_target(self) -> None:
        """The new target (`switch`), given to every robot with what stands now: the build
        goes on as the reconfiguration of what stands into it. An assembly under way for a
        slot the new structure does not have stops (the part stays in hand)."""
        s, cfg = self.state, self.config
        standing = frozenset(np.flatnonzero(self.ledger.slot_placed).tolist())
        rb = self.switch.at(standing)
        self.switch, self.rebuild = None, rb
        self.density = rb.difference_density(cfg.dim, cfg.alpha)
        self.coverage = EqualMassCoverage(self.density, cfg.assemblers, self.coverage.params)
        self.rules = BuildRules(self.truss, cfg.order, start=standing,
                                removed=standing - rb.goal, goal=rb.goal)
        self.ledger.retarget(rb.goal)
        self.plan = RebuildPlan(self.density, self.rules.addable, self.rules.removal,
                                self.rules.type_of)
        stopped = []
        for body in s.bodies:
            if body.task is not None and not self.rules.addable[body.task]:
                stopped.append(self.truss.slots[body.task].key)
                body.task, body.busy_until = None, math.inf
        for i, agent in enumerate(s.assemblers):
            if i not in s.quiet:
                agent.retarget(self.rules, self.coverage)
                s.broadcasts[i] = agent.broadcast(s.bodies[i].mover.position, s.t)
        for j, agent in enumerate(s.deliverers):
            if j not in s.d_quiet:
                agent.retarget(self.density, self.plan)
        s.a_team.memo = [None] * len(s.assemblers)
        s.d_team.memo = [None] * len(s.deliverers)
        s.moved = True
        self._event(EventKind.NEW_TARGET, target=rb.target.name, standing=len(standing),
                    stopped=stopped)

    def _take_out(self, i: int, body: _Assembler) -> None:
        """Assembler i's slot gives up its part, into i's hands."""
        slot = body.task
        part = self.ledger.take_out(i, slot)
        body.busy_until = math.inf
        body.task = None
        body.removing = False
        body.held = self.rules.type_of[slot]
        body.removed_slot = slot
        self._event(EventKind.REMOVED, robot=f"assembler{i}", part=part,
                    slot=self.truss.slots[slot].key, type=body.held)

    # -- the record ---------------------------------------------------------------------------
    def _event(self, kind: EventKind, **info) -> None:
        """One line of events.jsonl, after the ledger's conservation check."""
        self.ledger.check()
        self.state.record.log.add(self.state.t, kind.value, **info)

    def _record_frame(self) -> None:
        """One trace.npz frame at the present time."""
        if not self._frames:
            return
        s = self.state
        n, dim = len(s.movers), self.config.dim
        positions = np.array([m.position for m in s.movers]).reshape(n, dim)
        masses = self._masses(s.quiet)
        H = cost(np.delete(masses, list(s.quiet)))
        s.record.rows.append(algorithm_row(s.t, positions, s.assemblers, s.deliverers,
                                           np.array([a.centre for a in s.assemblers]),
                                           masses, H, self.ledger))


#: what the world does for a deliverer's command (`_deliverer_actions`)
_DELIVERER_ACTIONS = frozenset({Action.PICKUP, Action.RETURN, Action.HANDOVER, Action.COLLECT})
#: deliverer states in which one that has not arrived only travels (`_observe_deliverers`)
_ON_THE_WAY = frozenset({DelivererState.TO_SOURCE, DelivererState.TO_TARGET})
#: the tag of the signature of a deliverer in ToASSEMBLY before its patience runs out, and
#: how long before that (s) it goes back to the whole signature (a float's rounding apart)
_WAITING_ON = "waiting on"
_PATIENCE_MARGIN = 1e-6
#: the tag of the signature of a deliverer waiting for the first coverage to end
_IDLE_AMONG = "idle among"
#: ... and of one on its way (tags are strings: a copied world's signatures keep them equal)
_TRAVELLING = "on its way"


def _states(got: list) -> tuple:
    """A heard set's (id, state)s, made once a round (`_observe_deliverers`' `sets`)."""
    if got[2] is None:
        got[2] = tuple([(b.id, b.state) for b in got[0]])
    return got[2]


def _nothing_new(before: list, now: list, known: frozenset[int], reveal: bool) -> bool:
    """An assembler that settled on what it heard `before` hears nothing new `now` (the
    same robots; the same partition, tasks and, in construction in order, task starts; no
    placement it does not know): it would decide the same. A robot's placed set changes
    by identity as it takes in what others placed, which its listeners know already."""
    if len(before) != len(now):
        return False
    for a, b in zip(before, now, strict=True):
        if a is b:
            continue
        if a.id != b.id or a.cover_version != b.cover_version or a.task != b.task or (
                reveal and a.task_since != b.task_since):
            return False
        p, q = a.placed, b.placed
        if p is not q and not ((p is known or p <= known) and (q is known or q <= known)):
            return False
    return True


def _renamed(memo: tuple, renamed: dict[int, int]) -> tuple:
    """A deliverer's memo entry with the identities in its signature made the copies'."""
    sig, cmd, alive = memo
    if not isinstance(sig[0], str):  # (the lean signatures, tagged, name no broadcast)
        near = sig[4]
        if near and isinstance(near[0], int):
            sig = (*sig[:4], tuple([renamed[k] for k in near]), sig[5])
    return (sig, cmd, alive)


def _heard_lists(hears: np.ndarray) -> list[tuple[int, ...]]:
    """Row by row, the columns that are True (one nonzero over the matrix, not one a row)."""
    cols = np.nonzero(hears)[1].tolist()
    out, k = [], 0
    for n in hears.sum(axis=1).tolist():
        out.append(tuple(cols[k:k + n]))
        k += n
    return out


def _bytes(a: np.ndarray | None) -> bytes | None:
    return None if a is None else a.tobytes()


def _set_goal(mover: _Mover, goal: np.ndarray | None) -> bool:
    """Point the mover at a new goal; True if that changed anything."""
    if goal is None:
        changed = mover.goal is not None and not np.array_equal(mover.goal, mover.position)
        mover.goal = None
        return changed
    goal = np.asarray(goal, dtype=float)
    if mover.goal is not None and mover.goal.tobytes() == goal.tobytes():
        return False
    mover.goal = goal.copy()
    return True
