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
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np

from trussim.controllers.assembler import AssemblerAgent
from trussim.controllers.construction import BuildRules
from trussim.controllers.coverage import CoverageParams, EqualMassCoverage, cost
from trussim.controllers.deliverer import POLICIES, DelivererAgent
from trussim.controllers.messages import (
    AssemblerObservation,
    Command,
    DelivererObservation,
)
from trussim.envs import runner
from trussim.envs.coverage_run import CoverageRun, initial_deployment, run_coverage
from trussim.envs.ledger import PartLedger
from trussim.envs.runner import Interrupt
from trussim.envs.summary import BuildFacts, EventLog, shared_summary
from trussim.envs.trace import algorithm_row, demand_deviation, trace_arrays
from trussim.envs.world import GO_ON, Progress, Quantity, Step, SteppedByClosures
from trussim.errors import ConfigError
from trussim.models.density import Density, target_density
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
    comm_range: float = 10.0  # metres
    policy: str = "local-max"
    dim: int = 2  # 2: ground robots (structure projected on z); 3: free-flying robots
    max_time: float = 100_000.0  # s of simulated construction before giving up
    coverage_steps: int = 3000  # ticks of the coverage controller at most
    max_retries: int = 3  # new targets a deliverer tries before returning a part
    order: str = "auto"  # "connected", "free", or "auto" (see construction.BUILD_ORDERS)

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

    def arrived(self) -> bool:
        return self.goal is None or self.position.tobytes() == self.goal.tobytes()

    def time_to_goal(self, speed: float) -> float:
        if self.goal is None:
            return np.inf
        delta = self.goal - self.position
        d = math.sqrt(float(delta @ delta))
        return d / speed if d > 0 else np.inf

    def advance(self, dt: float, speed: float) -> None:
        if self.goal is None:
            return
        delta = self.goal - self.position
        d = math.sqrt(float(delta @ delta))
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


class KinematicWorld(SteppedByClosures):
    """One build of `truss` by point robots, deterministic given the Generator."""

    def __init__(self, truss: Truss, config: KinematicConfig, rng: np.random.Generator,
                 coverage_params: CoverageParams | None = None):
        self.truss = truss
        self.config = config
        self.rng = rng
        self.density = target_density(truss, config.dim)
        params = coverage_params or CoverageParams(max_speed=config.speed)
        self.coverage = EqualMassCoverage(self.density, config.assemblers, params)
        self.rules = BuildRules(truss, config.order)
        self.types = truss.part_types
        self.depot = depot_position(self.density)
        self.ledger = PartLedger(truss, self.types)
        self._names = tuple([f"assembler{i}" for i in range(config.assemblers)]
                            + [f"deliverer{j}" for j in range(config.deliverers)])
        #: no placement for this long while robots work is a livelock: a hundred trips
        #: across the site and back, each with an assembly (the longest gap between two
        #: placements in a build that goes on is a few trips)
        site = self.density.site
        diagonal = float(np.linalg.norm(site.upper - site.lower))
        self.livelock_time = max(1000.0, 100.0 * (2.0 * diagonal / config.speed
                                                  + config.assembly_time))

    def run_coverage(self) -> CoverageRun:
        """The coverage phase alone (Algorithm 1, line 2), from a copy of this world's
        Generator: a sweep runs it once for every build that shares the assemblers, the
        structure, the seed and the communication range, and hands it to `run`."""
        cfg = self.config
        rng = copy.deepcopy(self.rng)
        initial = initial_deployment(self.density.site, self.depot, cfg.assemblers, rng)
        return run_coverage(self.coverage, initial, comm_range=cfg.comm_range,
                            max_steps=cfg.coverage_steps)

    #: a world's name in its summary
    name = "kinematic"
    #: rounds between the runner's health checks: a NaN cannot spread far in 16 rounds, and
    #: checking every round would cost a tenth of the build's time
    health_every = 16

    def run(self, coverage: CoverageRun | None = None, *, interrupt: Interrupt | None = None,
            progress: Callable[[Progress], None] | None = None) -> KinematicResult:
        """The whole build, driven by the runner; `coverage`, if given, must be this world's
        own coverage phase (from `run_coverage` of a world with the same structure,
        assemblers, communication range, coverage steps and seed): the build is then the
        same, only faster."""
        self.prepare(coverage)
        return runner.run(self, interrupt=interrupt, progress=progress)

    def prepare(self, coverage: CoverageRun | None = None) -> None:
        """Deploy the assemblers and check a coverage phase given: what `begin` starts
        from (a ConfigError here is bad input, before the run starts)."""
        self._wall0 = time.perf_counter()
        initial = initial_deployment(self.density.site, self.depot, self.config.assemblers,
                                     self.rng)
        if coverage is not None and (coverage.positions[0].shape != initial.shape
                                     or not np.array_equal(coverage.positions[0], initial)):
            raise ConfigError("the coverage phase given to this build started from another "
                              "deployment (another seed, structure or team size)")
        self._given = (coverage, initial)

    def begin(self) -> Step:
        """The coverage phase and the agents; the rounds are `step`'s. (The build's state
        lives in this method's closures, as it did in the one loop it came from.)"""
        wall0 = self._wall0
        cfg = self.config
        na, nd = cfg.assemblers, cfg.deliverers
        coverage, initial = self._given
        if coverage is None:
            coverage = run_coverage(self.coverage, initial, comm_range=cfg.comm_range,
                                    max_steps=cfg.coverage_steps)
        wall_cov = time.perf_counter() - wall0
        centres = coverage.final_positions.copy()
        t0 = coverage.duration
        seeds = self.rng.spawn(nd)
        assemblers = [AssemblerAgent(i, self.truss, self.rules, self.coverage, centres[i])
                      for i in range(na)]
        deliverers = [DelivererAgent(j, self.density, self.types, self.depot, cfg.policy,
                                     seeds[j], cfg.max_retries) for j in range(nd)]
        a_move = [_Mover(centres[i].copy()) for i in range(na)]
        d_move = [_Mover(self.depot.copy()) for _ in range(nd)]
        a_held: list[str | None] = [None] * na
        a_received: list[int | None] = [None] * na
        a_placed: list[int | None] = [None] * na
        a_busy_until = np.full(na, np.inf)
        a_task: list[int | None] = [None] * na
        inbox: list[list] = [[] for _ in range(na)]
        # what each assembler announced at the end of coverage: its id and virtual centre
        broadcasts = {i: a.broadcast(a_move[i].position) for i, a in enumerate(assemblers)}
        ledger = self.ledger
        log = EventLog(9)
        events = log.events
        trace_rows: list[dict] = []
        H_final = cost(coverage.final_masses)
        deviations: list[float] = []
        initial_deviation: float | None = None
        t = t0

        def positions(movers):
            return np.array([m.position for m in movers]).reshape(len(movers), cfg.dim)

        def record(now: float) -> None:
            trace_rows.append(algorithm_row(
                now, np.vstack([positions(a_move), positions(d_move)]), assemblers,
                deliverers, centres, H_final, ledger))

        def deviation() -> float:
            return demand_deviation(assemblers)

        def event(kind: str, **info) -> None:
            ledger.check()
            log.add(t, kind, **info)

        # an agent whose last step changed nothing and whose inputs are the same again would
        # return the same command: reuse it (a pure speed-up; the tests check equal results)
        a_memo: list = [None] * na
        d_memo: list = [None] * nd
        depot_bytes = self.depot.tobytes()
        rounds_here = 0
        moved = True

        def observe_assemblers() -> list[AssemblerObservation | None]:
            """What each assembler senses and hears in range at time t; None for one whose
            inputs are those of its last, settled step (it would decide the same again)."""
            nonlocal moved, aa, da, everyone, before
            if moved:  # who hears whom changes only when the robots move
                a_pos = positions(a_move)
                d_pos = positions(d_move)
                r = cfg.comm_range
                aa = np.linalg.norm(a_pos[:, None, :] - a_pos[None, :, :], axis=2) <= r
                da = np.linalg.norm(d_pos[:, None, :] - a_pos[None, :, :], axis=2) <= r
                everyone = bool(aa.all() and da.all())  # the usual case: all within range
                moved = False
            before = [a.state for a in assemblers] + [d.state for d in deliverers]
            out: list[AssemblerObservation | None] = []
            all_bc = [broadcasts[j] for j in range(na)]
            for i, agent in enumerate(assemblers):
                near = ([b for j, b in enumerate(all_bc) if j != i] if everyone else
                        [broadcasts[j] for j in np.flatnonzero(aa[i]) if j != i])
                sig = (a_move[i].position.tobytes(), _bytes(a_move[i].goal), a_held[i],
                       a_received[i], a_placed[i], tuple(map(id, near)))
                if not inbox[i] and a_memo[i] is not None and a_memo[i][0] == sig:
                    out.append(None)  # same inputs, settled agent: same command
                    continue
                out.append(AssemblerObservation(
                    id=i, time=t, position=a_move[i].position.copy(),
                    goal=None if a_move[i].goal is None else a_move[i].goal.copy(),
                    arrived=a_move[i].arrived(), held=a_held[i], received_from=a_received[i],
                    placed_slot=a_placed[i], inbox=tuple(inbox[i]), heard=tuple(near)))
                inbox[i] = []
                a_received[i] = None
                a_placed[i] = None
                a_sig[i], a_state[i] = sig, agent.state
            return out

        def command_assemblers(cmds: list[Command | None]) -> None:
            """The assemblers' commands (a remembered one where None), their broadcasts."""
            nonlocal a_cmds, a_bc, initial_deviation
            a_cmds = []
            for i, cmd in enumerate(cmds):
                if cmd is None:
                    a_cmds.append(a_memo[i][1])
                    continue
                a_cmds.append(cmd)
                a_memo[i] = (a_sig[i], cmd) if assemblers[i].state is a_state[i] else None
            for i, c in enumerate(a_cmds):
                broadcasts[i] = c.broadcast
            a_bc = [broadcasts[i] for i in range(na)]
            if initial_deviation is None:
                initial_deviation = deviation()
                record(t)

        def observe_deliverers() -> list[DelivererObservation | None]:
            """What each deliverer senses and hears (the assemblers' new broadcasts)."""
            out: list[DelivererObservation | None] = []
            for j, agent in enumerate(deliverers):
                p = d_move[j].position
                near = list(a_bc) if everyone else [broadcasts[i] for i in np.flatnonzero(da[j])]
                at_depot = p.tobytes() == depot_bytes
                carrying = ledger.carried_type(j)
                sig = (p.tobytes(), _bytes(d_move[j].goal), carrying,
                       ledger.stock() if at_depot else None, tuple(map(id, near)))
                if d_memo[j] is not None and d_memo[j][0] == sig:
                    out.append(None)
                    continue
                out.append(DelivererObservation(
                    id=j, time=t, position=p.copy(),
                    goal=None if d_move[j].goal is None else d_move[j].goal.copy(),
                    arrived=d_move[j].arrived(), carrying=carrying,
                    at_depot=at_depot, depot_stock=ledger.stock() if at_depot else None,
                    heard=tuple(near)))
                d_sig[j], d_state[j] = sig, agent.state
            return out

        def command_deliverers(cmds: list[Command | None]) -> None:
            nonlocal d_cmds
            d_cmds = []
            for j, cmd in enumerate(cmds):
                if cmd is None:
                    d_cmds.append(d_memo[j][1])
                    continue
                d_cmds.append(cmd)
                d_memo[j] = ((d_sig[j], cmd) if deliverers[j].state is d_state[j]
                             and not cmd.messages else None)

        def advance() -> Step:
            """The world carries the commands out; if nothing changed, it advances to the
            next arrival or assembly completion."""
            nonlocal rounds_here, t, moved
            changed = any(c.messages for c in d_cmds)
            # -- the world carries the commands out --------------------------------------
            for i, c in enumerate(a_cmds):
                changed |= _set_goal(a_move[i], c.goal)
            for j, c in enumerate(d_cmds):
                changed |= _set_goal(d_move[j], c.goal)
                for to, msg in c.messages:
                    inbox[to].append(msg)
            for j, c in enumerate(d_cmds):
                if c.action == "pickup" and np.array_equal(d_move[j].position, self.depot):
                    part = ledger.dispense(c.target, j)
                    if part is not None:
                        changed = True
                        event("pickup", robot=f"deliverer{j}", part=part, type=c.target)
                elif c.action == "return" and np.array_equal(d_move[j].position, self.depot):
                    part = ledger.restock(j)
                    changed = True
                    event("return", robot=f"deliverer{j}", part=part)
                elif c.action == "handover":
                    i = int(c.target)
                    part_type = ledger.carried_type(j)
                    ac = a_cmds[i]
                    if (ac.action == "accept" and part_type in (ac.target or ())
                            and a_held[i] is None
                            and np.array_equal(d_move[j].position, a_move[i].position)):
                        part = ledger.hand_over(j, i)
                        a_held[i] = part_type
                        a_received[i] = j
                        changed = True
                        event("handover", robot=f"deliverer{j}", to=f"assembler{i}",
                              part=part, type=part_type)
                        deviations.append(deviation())
            for i, c in enumerate(a_cmds):
                if c.action == "place" and a_task[i] is None:
                    a_task[i] = int(c.target)
                    a_busy_until[i] = t + cfg.assembly_time
                    changed = True
                    event("assembling", robot=f"assembler{i}", slot=self.truss.slots[a_task[i]].key)
            after = [a.state for a in assemblers] + [d.state for d in deliverers]
            changed |= before != after

            if ledger.all_placed():
                return Step(True, None)
            if changed:
                rounds_here += 1
                if rounds_here > MAX_ROUNDS_PER_INSTANT:
                    reason = f"livelock: robots kept changing their minds at t = {t:.3f} s"
                    return Step(True, reason)
                return GO_ON
            rounds_here = 0
            # -- advance to the next arrival or assembly completion ----------------------
            speed = cfg.speed
            dt_move = min([m.time_to_goal(speed) for m in a_move + d_move], default=np.inf)
            dt_done = float(a_busy_until.min()) - t
            dt = min(dt_move, dt_done)
            if not np.isfinite(dt):
                stock = ledger.stock()
                reason = ("stalled: no robot can move or finish a part "
                          f"(depot stock {dict(zip(self.types, stock, strict=True))}, "
                          f"{ledger.placed_count()} of {ledger.total} placed)")
                return Step(True, reason)
            if t + dt - t0 > cfg.max_time:
                reason = f"max-time: {cfg.max_time} s of construction reached"
                return Step(True, reason)
            for m in a_move + d_move:
                m.advance(dt, speed)
            moved = True
            t = t + dt
            for i in range(na):
                if a_busy_until[i] <= t + 1e-12:
                    slot = a_task[i]
                    part = ledger.place(i, slot)
                    a_busy_until[i] = np.inf
                    a_task[i] = None
                    a_held[i] = None
                    a_placed[i] = slot
                    event("placed", robot=f"assembler{i}", part=part,
                          slot=self.truss.slots[slot].key, type=self.rules.type_of[slot])
            record(t)

            return GO_ON

        def finish(reason: str | None) -> KinematicResult:
            record(t)
            wall = time.perf_counter() - wall0
            travel = [m.travelled for m in d_move]
            facts = BuildFacts(
                "kinematic", self.truss.name, cfg.policy, self.rules.order, na, nd,
                round(t - t0, 9), coverage, H_final, ledger, len(deviations),
                np.array(travel), initial_deviation, max(deviations) if deviations else None)
            summary = shared_summary(facts, reason is None, reason)
            summary["coverage_settled"] = bool(coverage.settled)
            timing = {"wall_s": wall, "coverage_wall_s": wall_cov,
                      "construction_wall_s": wall - wall_cov, "events": len(events)}
            trace = trace_arrays(trace_rows, coverage)
            trace["depot"] = self.depot
            return KinematicResult(summary, events, trace, timing, coverage, self.density)



        def progress() -> Progress:
            return Progress(ledger.placed_count(), ledger.total, t - t0, log.count("pickup"),
                            log.count("return"))

        def health() -> Iterator[Quantity]:
            movers = a_move + d_move
            names = self._names
            yield Quantity("position", names, np.array([m.position for m in movers]))
            goals = [m.goal if m.goal is not None else m.position for m in movers]
            yield Quantity("goal", names, np.array(goals))
            yield Quantity("mass", names[:na], np.array([a.mass for a in assemblers]))

        aa = da = everyone = None
        before: list = []
        a_cmds: list[Command] = []
        d_cmds: list[Command] = []
        a_bc: list = []
        a_sig: list = [None] * na  # an agent's inputs and state when it last decided
        a_state: list = [None] * na
        d_sig: list = [None] * nd
        d_state: list = [None] * nd
        # (by team: a tuple indexed by identity checks; an Enum's hash is a Python call,
        # and the kinematic world asks six times a round)
        self._observe = (observe_assemblers, observe_deliverers)
        self._command = (command_assemblers, command_deliverers)
        self._agents = (assemblers, deliverers)
        self._advance, self._finish = advance, finish
        self._progress, self._health = progress, health
        self._movers = (a_move, d_move)
        if coverage.reason is not None and coverage.reason.startswith("not a partition"):
            # assemblers that hear no one each claim the whole site and place the same
            # slots: no build can follow from that
            return Step(True, coverage.reason)
        return GO_ON

    def health(self) -> Iterator[Quantity]:
        return self._health()

    def fail_robot(self, robot: str) -> None:
        raise ConfigError(f"cannot fail {robot}: robot failures are not simulated yet")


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
