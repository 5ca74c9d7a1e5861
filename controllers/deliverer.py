"""The delivering robot's state machine: IDLE, ToSOURCE, ToTARGET, ToASSEMBLY (Algorithm 1),
and for a reconfiguration ToPICKUP and PICKING (Algorithm 6).

A deliverer fetches at the depot the part type that the assemblers it last heard from can
place, samples a target t ~ phi_t, and at t asks the region's owner (the assembler whose
virtual centre is nearest t) for its own and its Voronoi neighbours' demand:

- `local-max`: it chooses the largest demanding mass among the owner and the owner's
  neighbours (from their broadcasts; never a global argmax);
- `probabilistic`: the owner only (balls into bins, Theorem 1);
- `local-travel` (beyond the paper, which suggests it for a small T_a, Sec. III-B): the
  candidates of `local-max`, ranked by demanding mass less the travel the choice costs: the
  leg from the target x to robot j, l_j = |x - p_j|, costs one part's mass (phi_t's mean
  part weight) per `metres_per_assembly` (speed x T_a, the distance a robot covers in one
  assembly time), so a detour that takes as long as an assembly is worth one part of
  demand. It also asks t's owner by radio as soon as it can be sure who that is (no robot
  out of its hearing could own t), and drives straight to the robot it chose: the trip via t
  was a detour. (Counting the way back to the depot too, |p_j - depot|, sent the parts to
  the robots in front and starved the rest: a-bridge 10 + 40 robots, T_a = 1 s, 22 % slower
  than `local-max` over 4 seeds, where the leg alone is 11 % faster. Without asking from
  afar the leg alone changed Fig. 4's grid by under 1 %: the neighbours of t's owner stand
  about as far from t as each other.)

It promises the part to the chosen robot, goes to it, and hands the part over only if that
robot can place it now; otherwise it offers it to the next candidate by demand. With no
taker it samples a new target, and after `max_retries` it takes the part back to the depot.

A deliverer does not wait for one robot forever: if the robot it promised its part to is
heard in the same state for `patience` seconds while the part is still on the deliverer
(stuck in an assembly it never finishes, or waiting for a hand-over that never comes), the
deliverer cancels the promise and offers the part to the next candidate, as for a robot that
cannot take it; a robot it gave up on is not offered this part again on this trip, and a
robot it has heard busy (not WAITING) in one state for longer than `patience` is offered
nothing until it is heard in another state.

Nor does it ask the depot for one part type forever: a deliverer at the depot that has asked
for a type for `depot_patience` seconds without getting it (the depot could not hand one out:
its stock counted a hub that had rolled off its dispenser, and every dock for it failed) asks
for another type in stock for a while. Without this, every deliverer asked for that same type
(a tie between two assemblers' needs goes to the lower type), and the diagonal that another
assembler could place stayed in the depot (a-bridge-3d, 6 + 6 robots, seed 4, stalled at 238
of 240 parts).
"""

from __future__ import annotations

import math

import numpy as np

from trussim.controllers.messages import (
    AssemblerBroadcast,
    AssemblerState,
    Command,
    DelivererObservation,
    DelivererState,
    Promise,
    Request,
    reached,
)
from trussim.controllers.rebuild import RebuildPlan
from trussim.controllers.reveal import RevealedDensity, remember_starts
from trussim.errors import ConfigError
from trussim.models.density import Density

POLICIES = ("local-max", "probabilistic", "local-travel")
#: a reconfiguration's states of a trip whose part comes out of the structure
_FETCHING = frozenset({DelivererState.TO_PICKUP, DelivererState.PICKING})
MEET_TOLERANCE = 0.3
"""m: a deliverer that arrived where it was sent to meet an assembler is there even if the
assembler's reported position has moved this little since."""
PATIENCE = 120.0
"""s: how long a deliverer waits for its chosen assembler while that robot's broadcast state
does not change (an assembly takes seconds to a minute; a robot in one state for two minutes
is stuck, or the hand-over cannot happen)."""
DEPOT_PATIENCE = 60.0
"""s: how long a deliverer at the depot asks for one part type without getting it before it
asks for another type in stock, and then how long it leaves that type alone (a pick-up takes
seconds; the depot leaves a part it could not dock for alone for a minute)."""


class DelivererAgent:
    """One delivering robot's brain: its own Generator, the density, and what it last heard."""

    def __init__(self, robot_id: int, density: Density, part_types: tuple[str, ...],
                 depot: np.ndarray, policy: str, rng: np.random.Generator,
                 max_retries: int = 3, patience: float = PATIENCE,
                 depot_patience: float = DEPOT_PATIENCE, reveal: RevealedDensity | None = None,
                 rebuild: RebuildPlan | None = None, metres_per_assembly: float = 1.0,
                 hearing: float = 0.0):
        """`reveal`: construction in order; targets are drawn from the revealed phi_t as
        this robot knows it (the placements and tasks it has heard of). `rebuild`: a
        reconfiguration (`controllers.rebuild`): parts come from the structure too.
        `metres_per_assembly`: `local-travel`'s exchange rate of travel against demand (0:
        the nearest candidate first); `hearing`: its communication range, within which
        `local-travel` asks a target's owner without driving to the target first."""
        if policy not in POLICIES:
            raise ConfigError(f"unknown delivery policy {policy!r}; choose one of "
                              f"{', '.join(POLICIES)}")
        self.id = robot_id
        self.density = density
        self.types = part_types
        self.depot = np.array(depot, dtype=float)
        self.policy = policy
        self.metres_per_assembly = float(metres_per_assembly)
        self.hearing = float(hearing)
        self.rng = rng
        self.max_retries = max_retries
        self.patience = patience
        self.depot_patience = depot_patience
        self.state = DelivererState.IDLE
        self.target: np.ndarray | None = None
        self.chosen: int | None = None
        self.candidates: tuple[int, ...] = ()
        self.last_heard: dict[int, AssemblerBroadcast] = {}
        self.retries = 0
        self.returning = False
        self.done = False
        self._target_fresh = False  # a target sampled at the depot, not yet visited
        self._passed: frozenset[int] = frozenset()  # robots that did not take this part
        self._watch: tuple | None = None  # (chosen, its state) as first heard, and when
        self._watch_since = 0.0
        self._heard_state: dict[int, tuple] = {}  # robot -> (state, heard in it since)
        self._clock = 0.0  # the time of its last decision
        self._asked: tuple[str, float] | None = None  # type asked for at the depot, since
        self._left_alone: dict[str, float] = {}  # type -> until when it asks for others
        self.reveal = reveal
        self._placed: frozenset[int] = frozenset()  # slots it has heard are placed
        self._starts: dict[int, float] = {}  # slot: when its assembly began, as heard
        self._now = 0.0
        self.rebuild = rebuild
        self.source: np.ndarray | None = None  # where it looks for a part to take out
        self._depot_trip = False  # this trip's part comes from the depot
        self._redraw = False  # a new target was given: draw the one it is going to again

    def retarget(self, density: Density, plan: RebuildPlan) -> None:
        """A new target given during the build (`AssemblerAgent.retarget`): it samples by
        the reconfiguration's densities from now on; what it knows done starts again from
        what stands, and a target it was taking a part to is drawn again."""
        self.density, self.rebuild = density, plan
        self._placed = frozenset()
        self.source, self._depot_trip = None, False
        self._redraw = self.state is DelivererState.TO_TARGET
        if self.done:  # (it had found nothing left to fetch)
            self.done = False
            self.state = DelivererState.TO_SOURCE

    @property
    def _stuck(self) -> frozenset[int]:
        """The robots it has heard busy (not WAITING) in one state for over `patience`, as of
        its last decision (worked out only when a choice needs them: most decisions do not)."""
        return frozenset([j for j in self._heard_state if self._is_stuck(j)])

    def _is_stuck(self, j: int) -> bool:
        """j in `_stuck`, without the whole set."""
        was = self._heard_state.get(j)
        return was is not None and was[0] is not AssemblerState.WAITING and \
            self._clock - was[1] > self.patience

    def patience_ends(self) -> float:
        """ToASSEMBLY: when its patience with the chosen robot (or with the state it is in)
        first runs out, as of its last decision (-inf in any other case). Until then it passes
        the robot over only for what that robot says, so a world that asks only on change
        need not ask it when only the others' broadcasts change."""
        if self.state is not DelivererState.TO_ASSEMBLY or self._watch is None \
                or self._watch[0] != self.chosen:
            return -math.inf
        was = self._heard_state.get(self.chosen)
        since = self._watch_since if was is None else min(self._watch_since, was[1])
        return since + self.patience

    def wake_at(self) -> float:
        """When time alone may first change its next decision, as of its last one: its
        patience with the robot it waits on runs out (ToASSEMBLY, PICKING), or with the
        depot's answer, or a part type it left alone may be asked for again (inf: never). A
        world that asks only on change asks it at every instant from then on, as a world
        that asks every round would."""
        times = [self.patience_ends()]
        if self.state is DelivererState.PICKING and self._watch is not None \
                and self._watch[0] == self.chosen:
            times.append(self._watch_since + self.patience)
        if self._asked is not None:
            times.append(self._asked[1] + self.depot_patience)
        times += [until for until in self._left_alone.values() if until > self._clock]
        return min([t for t in times if t > -math.inf], default=math.inf)

    # -- decisions -----------------------------------------------------------------------
    def owner_of(self, q: np.ndarray, heard: dict[int, AssemblerBroadcast]) -> int | None:
        """The assembler whose region holds q: nearest virtual centre, ties to the lower id."""
        if not heard:
            return None
        ids = sorted(heard)
        d2 = [float(((heard[j].centre - q) ** 2).sum()) for j in ids]
        return ids[int(np.argmin(d2))]

    def candidates_at(self, q: np.ndarray, heard: dict[int, AssemblerBroadcast]
                      ) -> tuple[int, ...]:
        owner = self.owner_of(q, heard)
        if owner is None:
            return ()
        if self.policy == "probabilistic":
            return (owner,)
        return (owner, *(j for j in heard[owner].neighbours if j in heard))

    def pick(self, part_type: str, candidates: tuple[int, ...],
             heard: dict[int, AssemblerBroadcast], exclude: frozenset[int] = frozenset(),
             position: np.ndarray | None = None) -> int | None:
        """Largest demanding mass D_i (all types: the quantity Algorithm 1 balances) first,
        then the demand for this part's type, then the lower id, among the candidates that
        can place the part now. (Ranking by the type's demand first kept the total less
        balanced: mean max deviation 3.44 against 3.24 parts over 10 seeds of a-bridge.)
        `local-travel` ranks by D_i less the travel from `position` (see the module)."""
        u = self.types.index(part_type)
        exclude = exclude | self._stuck
        pool = [j for j in candidates if j in heard and j not in exclude]
        if self.policy == "local-travel" and position is not None:
            per_metre = (float(self.density.weights.mean()) / self.metres_per_assembly
                         if self.metres_per_assembly > 0.0 else None)
            ranked = sorted(pool, key=lambda j: (
                *self._travel_score(heard[j], position, per_metre), -heard[j].demand[u], j))
        else:
            ranked = sorted(pool, key=lambda j: (-heard[j].total_demand, -heard[j].demand[u],
                                                 j))
        for j in ranked:
            if heard[j].placeable[u] > 0:
                return j
        return None

    def _owner_known(self, obs: DelivererObservation,
                     heard: dict[int, AssemblerBroadcast]) -> bool:
        """`local-travel` asks t's owner as soon as it knows who that is, from wherever it
        is: the nearest centre it hears is t's owner for sure when no robot it cannot hear
        could be nearer, i.e. |c_j - t| + |t - x| is within its hearing range."""
        if self.policy != "local-travel" or self.hearing <= 0.0:
            return False
        owner = self.owner_of(self.target, heard)
        if owner is None:
            return False
        reach = float(np.linalg.norm(heard[owner].centre - self.target)
                      + np.linalg.norm(self.target - obs.position))
        return reach <= self.hearing

    @staticmethod
    def _travel_score(b: AssemblerBroadcast, position: np.ndarray, per_metre: float | None
                      ) -> tuple[float, ...]:
        """Sort key, smallest first: -(D_j - w l_j), or (T_a = 0: w None) the travel, then
        -D_j."""
        travel = float(np.linalg.norm(b.position - position))
        if per_metre is None:
            return (travel, -b.total_demand)
        return (-(b.total_demand - per_metre * travel),)

    def choose_type(self, stock: tuple[int, ...], candidates: tuple[int, ...],
                    heard: dict[int, AssemblerBroadcast]) -> str | None:
        """The part type to fetch: the largest per-type demanding mass among its next target's
        candidates that they can place now (then: what all the robots it heard can place,
        then: what they need)."""
        in_stock = [k for k, n in enumerate(stock) if n > 0]
        if not in_stock:
            return None
        best = None
        for j in sorted(c for c in candidates if c in heard):
            for k in in_stock:
                if heard[j].placeable[k] > 0:
                    key = (heard[j].demand[k], heard[j].total_demand)
                    if best is None or key > best[0]:
                        best = (key, k)
        if best is not None:
            return self.types[best[1]]
        sources = [heard[j] for j in sorted(heard)]
        for score in (lambda b, k: b.placeable[k], lambda b, k: b.demand[k]):
            totals = [sum(score(b, k) for b in sources) for k in in_stock]
            if max(totals, default=0) > 0:
                return self.types[in_stock[int(np.argmax(totals))]]
        return self.types[max(in_stock, key=lambda k: (stock[k], -k))]

    # -- the state machine ---------------------------------------------------------------
    def hear_states(self, time: float, states, carrying: str | None) -> None:
        """What every decision starts from: when each robot it hears, as (id, state) pairs,
        last changed its state (its patience counts from then), and the trip it is on. A
        world that asks only on change gives it just this where nothing else it reads has
        changed (on its way, or waiting on its chosen robot): the decision would be the
        one it made last."""
        seen = self._heard_state
        for j, state in states:
            was = seen.get(j)
            if was is None or was[0] is not state:
                seen[j] = (state, time)
        self._clock = time
        if carrying is not None:
            self._asked = None  # the depot handed a part out
        elif self.state not in _FETCHING:
            # a new trip: nothing promised, no robot passed over yet (one fetching a part
            # from the structure carries none yet: its patience with the robot that is to
            # give it one goes on)
            self._passed = frozenset()
            self._watch = None

    def _learn(self, obs: DelivererObservation) -> None:
        """What the revealed density is made of: placements and tasks it hears of (in a
        reconfiguration: the work it hears done)."""
        self._now = obs.time
        for b in obs.heard:
            if not b.placed <= self._placed:
                self._placed = self._placed | b.placed
        if self.reveal is None:
            return
        remember_starts(self._starts, obs.time, self.reveal.reveal_time,
                        {b.task: b.task_since for b in obs.heard
                         if b.task is not None and b.task_since is not None}, self._placed)

    def sample_target(self, part_type: str | None = None) -> np.ndarray:
        """t ~ phi_t (Algorithm 1): the target density, or the revealed one as it knows it;
        in a reconfiguration (phi_t2 - phi_t1)_+ over the slots it does not know filled,
        those of its part's type once it has one (Algorithm 6, line 17)."""
        if self.rebuild is not None:
            mask = self.rebuild.targets(self._placed, part_type)
            if not mask.any():
                mask = self.rebuild.targets(self._placed)
            if not mask.any():  # (nothing left to fill that it knows of: anywhere will do)
                return self.density.sample(self.rng)
            return self.rebuild.sample(mask, self.rng)
        if self.reveal is None:
            return self.density.sample(self.rng)
        return self.reveal.view(self._now, self._placed, self._starts).density.sample(self.rng)

    def step(self, obs: DelivererObservation) -> Command:
        heard = {b.id: b for b in obs.heard}
        if self.reveal is not None or self.rebuild is not None:
            self._learn(obs)
        if self._redraw and self.state is DelivererState.TO_TARGET:
            self.target = self.sample_target(obs.carrying)
        self._redraw = False
        messages: list[tuple[int, Promise]] = []
        action = None
        target = None

        self.hear_states(obs.time, [(j, b.state) for j, b in heard.items()], obs.carrying)

        if self.state is DelivererState.IDLE and not self.done and not any(
                b.state is AssemblerState.IDLE for b in heard.values()):
            # (Algorithm 1: delivery starts once the partition has placed the assemblers it
            # hears; one that hears none goes to find them)
            self.state = DelivererState.TO_SOURCE

        if self.state is DelivererState.TO_ASSEMBLY and obs.carrying is None:
            # the hand-over went through
            self.chosen = None
            self.state = DelivererState.TO_SOURCE
            self.source, self._depot_trip = None, False

        goal = None
        if self.rebuild is not None and self.state in (
                DelivererState.TO_SOURCE, DelivererState.TO_PICKUP, DelivererState.PICKING):
            goal, action, target = self._from_structure(obs, heard, messages)
            if goal is not None or self.state is not DelivererState.TO_SOURCE:
                return Command(goal=goal, action=action, target=target,
                               messages=tuple(messages))

        if self.state is DelivererState.TO_SOURCE and obs.at_depot and reached(obs, self.depot):
            action, target = self._at_depot(obs, heard)
            if action is None and self.rebuild is not None and not self.done and \
                    self.state is DelivererState.TO_SOURCE:
                # (nothing to fetch here: what is left is to take out)
                goal, action, target = self._from_structure(obs, heard, messages)
                if goal is None:  # (nothing to take out that it knows of: a part from here)
                    goal = self.depot
                    action, target = self._at_depot(obs, heard)
                return Command(goal=goal, action=action, target=target,
                               messages=tuple(messages))

        if self.state is DelivererState.TO_TARGET and (reached(obs, self.target)
                                                        or self._owner_known(obs, heard)):
            self._target_fresh = False
            self.last_heard = heard
            self.candidates = self.candidates_at(self.target, heard)
            self.chosen = self.pick(obs.carrying, self.candidates, heard, exclude=self._passed,
                                    position=obs.position)
            if self.chosen is not None:
                messages.append((self.chosen, Promise(self.id, obs.carrying)))
                self.state = DelivererState.TO_ASSEMBLY
            else:
                self._give_up_or_retry(obs.carrying)

        if self.state is DelivererState.TO_ASSEMBLY:
            goal, action, target = self._to_assembly(obs, heard, messages, action, target)

        if self.state is DelivererState.TO_SOURCE:
            goal = self.depot
        elif self.state is DelivererState.TO_TARGET:
            goal = self.target
        return Command(goal=goal, action=action, target=target, messages=tuple(messages))

    def _to_assembly(self, obs: DelivererObservation, heard: dict[int, AssemblerBroadcast],
                     messages: list, action, target) -> tuple:
        """ToASSEMBLY: go to the chosen robot and hand the part over once it can take it; a
        robot gone, unable to take it, or stuck gives way to the next candidate by demand
        (goal, action, target; goal None once it gives up on all of them)."""
        b = heard.get(self.chosen)
        if b is not None:
            watch = (self.chosen, b.state)
            if watch != self._watch:
                self._watch, self._watch_since = watch, obs.time
        stuck = b is not None and (obs.time - self._watch_since > self.patience
                                   or self._is_stuck(self.chosen))
        if stuck:
            self._passed = self._passed | {self.chosen}
        if b is None or stuck or (b.state is AssemblerState.WAITING
                                  and obs.carrying not in b.can_accept):
            # gone out of range, ready but unable to place this type now (its broadcast
            # says so, wherever the deliverer is), or no change in it for `patience`: next
            # candidate by demand
            messages.append((self.chosen, Promise(self.id, obs.carrying, cancel=True)))
            self._watch = None
            nxt = self.pick(obs.carrying, self.candidates, heard,
                            exclude=self._passed | {self.chosen}, position=obs.position)
            self.chosen = nxt
            if nxt is None:
                self._give_up_or_retry(obs.carrying)
                return None, action, target
            messages.append((nxt, Promise(self.id, obs.carrying)))
            b = heard[nxt]
        if b.state is AssemblerState.WAITING:
            if reached(obs, b.position, MEET_TOLERANCE) and obs.carrying in b.can_accept:
                return b.position, "handover", b.id
            return b.position, "approach", b.id
        return obs.position, action, target  # hold here until it is ready

    def _from_structure(self, obs: DelivererObservation, heard: dict[int, AssemblerBroadcast],
                        messages: list) -> tuple:
        """A reconfiguration's trip for a part that comes out of the structure: ToSOURCE to
        t ~ (phi_t1 - phi_t2)_+, ToPICKUP, PICKING (Algorithm 6, lines 1-20). Returns (goal,
        action, target); goal None in ToSOURCE: this trip goes to the depot instead (no part
        left to take out that it knows of, or `max_retries` sources without a giver)."""
        rb = self.rebuild
        for _ in range(self.max_retries + 2):
            if self.state is DelivererState.TO_SOURCE:
                if obs.carrying is not None or self.returning or self._depot_trip:
                    return None, None, None
                if self.source is None:
                    mask = rb.sources(self._placed)
                    if not mask.any():
                        self._depot_trip = True
                        return None, None, None
                    self.source = rb.sample(mask, self.rng)
                if not reached(obs, self.source):
                    return self.source, None, None
                self.state = DelivererState.TO_PICKUP
            if self.state is DelivererState.TO_PICKUP:
                self.candidates = self.candidates_at(self.source, heard)
                self.chosen = self._pick_giver(heard)
                if self.chosen is not None:  # lines 9-13
                    messages.append((self.chosen, Request(self.id)))
                    self._watch = None
                    self.state = DelivererState.PICKING
                    return obs.position, None, None  # (it hears the answer next round)
                else:
                    self.retries += 1
                    self.source = None
                    self.state = DelivererState.TO_SOURCE
                    if self.retries > self.max_retries:
                        self.retries, self._depot_trip = 0, True
                    continue
            if self.state is DelivererState.PICKING:
                out = self._picking(obs, heard, messages)
                if out is not None:
                    return out
        return obs.position, None, None

    def _pick_giver(self, heard: dict[int, AssemblerBroadcast]) -> int | None:
        """Algorithm 6, line 9: among the owner of the source and its neighbours, the largest
        Delta M^a + Delta M^d of those with Delta M^d > 0 that can hand a part out now."""
        ranked = sorted((j for j in self.candidates if j in heard and j not in self._passed),
                        key=lambda j: (-heard[j].total_work, j))
        for j in ranked:
            b = heard[j]
            # (one in DISASSEMBLING offers the part in its hands)
            asks = b.removal_demand > 0 and b.state is AssemblerState.WAITING
            if b.removable > 0 and (asks or b.state is AssemblerState.DISASSEMBLING):
                return j
        return None

    def _picking(self, obs: DelivererObservation, heard: dict[int, AssemblerBroadcast],
                 messages: list) -> tuple | None:
        """PICKING: wait for the assembler to take the part out, collect it where it stands,
        then ToTARGET (or to the depot, a part the new structure has no slot for). None:
        this assembler will not give it a part; ToPICKUP again."""
        if obs.carrying is not None:
            self.chosen, self.retries, self._passed = None, 0, frozenset()
            if not self.rebuild.targets(self._placed, obs.carrying).any():
                self.returning, self._depot_trip = True, True
                self.state = DelivererState.TO_SOURCE
                return None, None, None
            self.target = self.sample_target(obs.carrying)
            self.state = DelivererState.TO_TARGET
            return self.target, None, None
        b = heard.get(self.chosen)
        if b is not None:
            watch = (self.chosen, b.state)
            if watch != self._watch:
                self._watch, self._watch_since = watch, obs.time
        if b is None or obs.time - self._watch_since > self.patience or (
                self.id not in b.serving):
            messages.append((self.chosen, Request(self.id, cancel=True)))
            self._passed = self._passed | {self.chosen}
            self.chosen, self._watch = None, None
            self.state = DelivererState.TO_PICKUP
            return None
        if b.state is AssemblerState.DISASSEMBLING:
            return b.position, "collect", b.id
        return obs.position, None, None

    def _stock_to_ask(self, obs: DelivererObservation) -> tuple[int, ...]:
        """The depot's stock less the types it leaves alone: a type asked for longer than
        `depot_patience` without a part handed out is left alone for `depot_patience` (all of
        the stock when nothing else is in it)."""
        stock = obs.depot_stock or ()
        if self._asked is not None and obs.time - self._asked[1] > self.depot_patience:
            self._left_alone[self._asked[0]] = obs.time + self.depot_patience
            self._asked = None
        avoid = {u for u, until in self._left_alone.items() if until > obs.time}
        others = tuple(0 if self.types[k] in avoid else n for k, n in enumerate(stock))
        return others if any(others) else stock

    def _at_depot(self, obs: DelivererObservation, heard: dict[int, AssemblerBroadcast]
                  ) -> tuple[str | None, str | None]:
        """At the depot: give back a part it is returning, set out with one it carries, or
        ask for the part type to fetch (its action and target)."""
        if obs.carrying is not None and self.returning:
            return "return", None
        if obs.carrying is not None:
            self.retries = 0
            self.state = DelivererState.TO_TARGET
            return None, None
        returned, self.returning = self.returning, False
        if self.rebuild is not None and not self.rebuild.targets(self._placed).any():
            # a reconfiguration with no slot left to fill that it knows of: done, or back
            # to the parts still to come out
            self._depot_trip = False
            self.done = not self.rebuild.sources(self._placed).any()
            if self.done:
                self.state = DelivererState.IDLE
            return None, None
        if self.rebuild is not None and returned:
            # (it came to give a part back: its next part comes from the structure if it can;
            # a part taken out and left in an assembler's hands waits for an empty cradle)
            self._depot_trip = False
            return None, None
        # Algorithm 1: t ~ phi_t; fetch what the robots around t can place now (from what it
        # hears here, else from what it heard last)
        if self.target is None or not self._target_fresh:
            self.target = self.sample_target()
            self._target_fresh = True
        known = {**self.last_heard, **heard}
        part_type = self.choose_type(self._stock_to_ask(obs),
                                     self.candidates_at(self.target, known), known)
        if part_type is None:
            self.done = True
            self.state = DelivererState.IDLE
            return None, None
        if self._asked is None or self._asked[0] != part_type:
            self._asked = (part_type, obs.time)
        return "pickup", part_type

    def _give_up_or_retry(self, part_type: str | None = None) -> None:
        self.retries += 1
        self.chosen = None
        if self.retries > self.max_retries:
            self.returning = True
            self.state = DelivererState.TO_SOURCE
            self._depot_trip = True
        else:
            self.target = self.sample_target(part_type)
            self.state = DelivererState.TO_TARGET
