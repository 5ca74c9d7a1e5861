"""The assembling robot's state machine: IDLE, WAITING, MOVING_ASSEMBLY, ASSEMBLING, and for
a reconfiguration MOVING_DISASSEMBLY and DISASSEMBLING (Algorithm 5).

An assembler owns the slots of the structure in its Voronoi region, around a virtual centre
that its coverage process keeps moving for the whole build (Algorithm 2,
`virtual_centre.VirtualCentre`): IDLE while the first coverage runs (the robot follows its
centre), WAITING once it and every robot it hears have settled. It tells everyone in range
what its region still needs, the demanding mass D_i per part type (Sec. II-B: the integral
over V_i of phi_t - rho, less what deliverers have promised it), and how many parts of each
type it could place now; it takes a part in a hand-over only when it can place it, and puts
it at the most demanding placeable slot of its region.

What it knows placed it remembers: its own placements and every placement it has heard of,
whoever reported it (robots pass on what they know), so that a placement by a robot that has
since moved away or fallen silent is not forgotten. The slot it is assembling stays its own
however its region moves, and robots that hear it leave that slot alone.

In a reconfiguration what it knows done is what is placed and what is taken out (a slot is
worked on once: `BuildRules`). It also tells everyone its demanding mass for disassembly
(Eq. 18) and how many parts it could hand out now; a deliverer's request in WAITING sends it
to the removable slot of its region with the most still to come out around it
(findOptimalEdge), it takes the part out, and hands it to a deliverer that asked for one.
"""

from __future__ import annotations

import numpy as np

from trussim.controllers.construction import BuildRules, slot_demand, slot_owners
from trussim.controllers.coverage import EqualMassCoverage
from trussim.controllers.messages import (
    AssemblerBroadcast,
    AssemblerObservation,
    AssemblerState,
    Command,
    Request,
    reached,
)
from trussim.controllers.reveal import RevealedDensity, remember_starts
from trussim.controllers.virtual_centre import TICK_SLACK, Roster, VirtualCentre
from trussim.models.truss import Truss

#: The kernel that ranks slots spans this many shortest links: wide enough that a robot
#: grows its part of the structure toward the unbuilt regions of its neighbours, which can
#: only start once the structure reaches them.
DEMAND_SCALE_PER_LINK = 1.5
#: s: a promised part not handed over by then is no longer counted on (its deliverer may
#: have failed with it). Many times a delivery trip and an assembly in either world.
PROMISE_TIMEOUT = 300.0
#: s: a slot its skills gave up on (the part would not come into the gate from any place to
#: stand) is left this long before it is tried again: robots in the way move on, and the
#: structure around the slot grows. Other slots of the part's type are tried meanwhile.
RETRY_AFTER = 60.0


class AssemblerAgent:
    """One assembling robot's brain. Its memory is its own; its inputs are Observations.

    `comm_range` and `max_speed` are the robots' radio range and top speed (what tells a
    neighbour that fell silent from one that drove out of range)."""

    def __init__(self, robot_id: int, truss: Truss, rules: BuildRules,
                 coverage: EqualMassCoverage, centre: np.ndarray, *,
                 comm_range: float = np.inf, max_speed: float = 1.0,
                 reveal: RevealedDensity | None = None):
        self.id = robot_id
        self.truss = truss
        self.rules = rules
        self.coverage = coverage
        self.dim = coverage.density.dim
        self.types = truss.part_types
        self.roster = Roster(robot_id, comm_range, max_speed)
        self.cover = VirtualCentre(robot_id, coverage, centre, self.roster)
        self.state = AssemblerState.IDLE
        self.region: tuple[int, ...] = ()
        self.nearby: tuple[int, ...] = ()  # slots of its own and its neighbours' regions
        self.neighbours: tuple[int, ...] = ()
        self.own_placed: set[int] = set()
        self.known_placed: set[int] = set()
        self._known_frozen: frozenset[int] = frozenset()
        self._seen: dict[int, frozenset[int]] = {}  # robot: the placed set it last said
        self.claimed: frozenset[int] = frozenset()  # slots robots it hears are assembling
        self._region_key: tuple | None = None
        self._owners_key: tuple | None = None  # the centres `_owners` was worked out from
        self._owners = np.zeros(0, dtype=int)  # each slot's nearest robot, by those centres
        self._options_kept: tuple | None = None  # (`_options`: what it followed from, it)
        # whom it heard last, and the versions of what they said (what an assembler takes
        # from it; the partition's)
        self._heard_ids: tuple[int, ...] = ()
        self._heard_versions: tuple[int, ...] = ()
        self._heard_covers: tuple[int, ...] = ()
        self._heard: tuple[AssemblerBroadcast, ...] = ()
        self._memory: dict[int, AssemblerBroadcast] = {}  # team member: its last broadcast
        self._out_of_range: tuple[AssemblerBroadcast, ...] = ()  # ... of those not heard now
        self._work_key: tuple | None = None  # what the deliverers' part was made from
        self._needs_key: tuple | None = None  # (`_needs`)
        self._needs_value: tuple = ()
        self._work: dict = {}
        self._cover_part: dict = {}
        self._broadcast_where: bytes | None = None
        self._broadcast: AssemblerBroadcast | None = None
        self._content: dict = {}
        self._content_said: dict | None = None  # the content of its latest broadcast
        self._version = 0
        self._said_centre = np.zeros(0)  # the centre it last broadcast (kept while unchanged)
        self._slot_points = np.array([sl.position[: self.dim] for sl in truss.slots])
        self._cover_key: tuple | None = None  # what the partition's part was made from
        self._cover_version = 0
        self._peer_key: tuple | None = None
        self._peer_version = 0
        self.promised: dict[int, str] = {}  # deliverer id -> part type on its way
        self._promised_at: dict[int, float] = {}  # ... and when it was promised
        self._promise_deadline = np.inf  # when the oldest promise is overdue
        self._unreachable: dict[int, float] = {}  # slot its skills gave up on: until when
        self._promises = 0  # changes to `promised` so far
        self.held: str | None = None
        self.task: int | None = None  # slot being assembled
        self.started: float | None = None  # when it began assembling `task`
        #: construction in order: the revealed phi_t it partitions by (Sec. IV-B)
        self.reveal = reveal
        self._starts: dict[int, float] = {}  # slot: when its assembly began, as heard
        #: width of the kernel that scores how much unbuilt structure surrounds a slot
        self.demand_scale = DEMAND_SCALE_PER_LINK * min(lt.length
                                                        for lt in truss.link_types.values())
        self._type_index = np.array([self.types.index(u) for u in rules.type_of])
        self.requests: dict[int, float] = {}  # deliverer: when it asked for a part
        self.removing = False  # its task is a removal, or the part in its hands came out
        self._set_work(rules, coverage)

    def _set_work(self, rules: BuildRules, coverage: EqualMassCoverage) -> None:
        """The rules and the density it works by."""
        self.rules, self.coverage = rules, coverage
        # (1 while the slot is still to fill, or to empty; a slot is worked on once)
        self._unplaced = rules.addable.astype(float)
        self._unremoved = rules.removal.astype(float)
        #: the mass a promised part of each type takes off D_i: the mean weight of the
        #: type's slots to fill
        add = rules.addable
        counts = np.bincount(self._type_index[add], minlength=len(self.types))
        self.type_weight = np.bincount(self._type_index[add],
                                       weights=coverage.density.weights[add],
                                       minlength=len(self.types)) / np.maximum(counts, 1)

    def retarget(self, rules: BuildRules, coverage: EqualMassCoverage) -> None:
        """A new target given during the build (Sec. IV-C, "the goal structure might change
        during construction"): the rules and the density it partitions by are the new
        reconfiguration's, what it knows done starts again from what stands (which comes
        with the new target), and its coverage goes on from where its centre is. A part in
        its hands for a slot the new structure does not have waits for another slot."""
        self._set_work(rules, coverage)
        self.cover = VirtualCentre(self.id, coverage, self.centre.copy(), self.roster)
        self.own_placed, self.known_placed = set(), set()
        self._known_frozen = frozenset()
        self._seen = {}
        self.requests = {}
        self._heard_ids = self._heard_versions = self._heard_covers = ()
        self._region_key = self._work_key = self._cover_key = self._needs_key = None
        self._owners_key = None
        self._promises += 1
        if self.task is not None and not rules.addable[self.task]:
            self.task = self.started = None
            self.state = AssemblerState.WAITING

    @property
    def centre(self) -> np.ndarray:
        return self.cover.centre

    @property
    def mass(self) -> float:
        return self.cover.mass

    @property
    def told(self) -> AssemblerBroadcast | None:
        """Its latest broadcast: the demand it reports is what deliverers compare."""
        return self._broadcast

    # -- what it knows -------------------------------------------------------------------
    def _reserved(self) -> dict[str, int]:
        out = dict.fromkeys(self.types, 0)
        for part_type in self.promised.values():
            out[part_type] += 1
        if self.held is not None and not self.removing:
            out[self.held] += 1
        return out

    def unplaced(self) -> list[int]:
        if self.rules.rebuilding:
            add = self.rules.addable
            return [k for k in self.region if add[k] and k not in self.known_placed]
        return [k for k in self.region if k not in self.known_placed]

    def removal_demand(self) -> float:
        """Delta M^d (Eq. 18): the Gaussian mass inside V_i of the parts still to come out,
        less the one it is taking out."""
        cell = self.cover.cell
        if self.state is AssemblerState.IDLE or cell is None or cell.gaussian_mass is None:
            return 0.0
        left = float(cell.gaussian_mass @ self._unremoved)
        if self.removing and self.task is not None:
            left -= float(cell.gaussian_mass[self.task])
        return left

    def _removal_options(self) -> list[int]:
        """Slots of its region it may take a part out of now. The parts robots it hears are
        taking out count as gone already: two removals each allowed alone may together cut
        a part off the ground (M to A, seed 3: two links holding one hub, taken out 0.3 s
        apart by two robots)."""
        going = [k for k in self.claimed if k != self.task and self.rules.removal[k]]
        done = self._known_frozen.union(going) if going else self._known_frozen
        mask = self.rules.removable_mask(done)
        return [k for k in self.region if mask[k]
                and (k not in self.claimed or k == self.task)]

    def removable(self) -> int:
        """Parts it could hand a deliverer now, less the requests it holds."""
        if self.state is AssemblerState.IDLE:
            return 0
        offer = 1 if self.removing and self.held is not None else 0
        can = offer + (0 if self.removing else len(self._removal_options()))
        return max(0, can - len(self.requests))

    def demand(self, reserved: dict[str, int] | None = None) -> tuple[float, ...]:
        """D_i per part type, in mass units (a connector weighs its degree, a link its
        beta): the unplaced slots' Gaussian mass inside V_i, less the parts reserved for it."""
        cell = self.cover.cell
        if self.state is AssemblerState.IDLE or cell is None or cell.gaussian_mass is None:
            return tuple(0.0 for _ in self.types)  # (no work of its own yet)
        need = np.bincount(self._type_index, weights=cell.gaussian_mass * self._unplaced,
                           minlength=len(self.types))
        reserved = self._reserved() if reserved is None else reserved
        return tuple(float(need[u] - reserved[t] * self.type_weight[u])
                     for u, t in enumerate(self.types))

    def _needs(self, reserved: dict[str, int]) -> tuple[tuple[float, ...], tuple[int, ...]]:
        """(demand, demand_parts), worked out again only when what they follow from has
        changed: half the changes of a broadcast's work (its state, where it goes) leave them
        as they were. What is known placed only grows, so its size stands for it."""
        key = (self.state is AssemblerState.IDLE, self.cover.cell, len(self.known_placed),
               self.region, tuple(reserved.values()))
        if self._needs_key != key:
            self._needs_key = key
            self._needs_value = (self.demand(reserved), self.demand_parts(reserved))
        return self._needs_value

    def demand_parts(self, reserved: dict[str, int] | None = None) -> tuple[int, ...]:
        """Per part type: parts of the region not yet placed and not yet promised."""
        reserved = self._reserved() if reserved is None else reserved
        counts = dict.fromkeys(self.types, 0)
        for k in self.unplaced():
            counts[self.rules.type_of[k]] += 1
        return tuple(max(0, counts[u] - reserved[u]) for u in self.types)

    def _options(self, retrying: bool = False) -> list[int]:
        """Slots of its region it could fill now (none that a robot it hears is assembling,
        none its skills gave up on lately, unless `retrying`; read-only: a step asks several
        times, so the list is kept while what it follows from stays the same)."""
        if self._unreachable:
            return self._work_out_options(retrying)
        key = (self.rules, self._known_frozen, self.region, self.claimed, self.task)
        kept = self._options_kept
        if kept is not None:
            was = kept[0]
            if was[0] is key[0] and was[1] is key[1] and was[2] is key[2] \
                    and was[3] == key[3] and was[4] == key[4]:
                return kept[1]
        options = self._work_out_options(retrying)
        self._options_kept = (key, options)
        return options

    def _work_out_options(self, retrying: bool) -> list[int]:
        mask = self.rules.placeable_mask(self._known_frozen)
        options = [k for k in self.region if mask[k]]
        if self._unreachable and not retrying:
            options = [k for k in options if k not in self._unreachable]
        if not self.claimed:
            return options
        return [k for k in options if k not in self.claimed or k == self.task]

    def placeable_counts(self) -> dict[str, int]:
        counts = dict.fromkeys(self.types, 0)
        for k in self._options():
            counts[self.rules.type_of[k]] += 1
        return counts

    def _learn_placed(self, heard: tuple[AssemblerBroadcast, ...]) -> None:
        """Add what the robots it hears know placed; nothing is ever forgotten."""
        known, mine = self.known_placed, self._known_frozen
        learnt: set[int] = set()
        same: frozenset[int] | None = None  # a heard set equal to what it now knows
        for b in heard:
            placed = b.placed
            if placed is mine or placed is self._seen.get(b.id):
                continue  # (robots resend the same sets, and pass on the ones they adopt)
            self._seen[b.id] = placed
            if not placed <= known:
                learnt |= placed - known
                known |= placed
            if len(placed) == len(known):
                same = placed
        if learnt:
            self._placed_changed(learnt, same if same is not None and len(same) == len(known)
                                 else None)

    def _placed_changed(self, new: set[int], shared: frozenset[int] | None = None) -> None:
        """It knows of `new` placements; `shared`: a heard set equal to all it knows, which
        it passes on as it is (its listeners then see a set they already hold)."""
        self._known_frozen = shared if shared is not None else frozenset(self.known_placed)
        self._unplaced[list(new)] = 0.0
        if self.rules.rebuilding:
            self._unremoved[list(new)] = 0.0

    def _update_region(self, heard: tuple[AssemblerBroadcast, ...]) -> None:
        """Its slots: those nearest its centre among the centres it hears, and its task."""
        centres = (self.centre.tobytes(), tuple([(b.id, b.centre.tobytes()) for b in heard]))
        key = (centres[0], self.task, centres[1])
        if key == self._region_key:
            return
        self._region_key = key
        if centres != self._owners_key:  # (a new task alone leaves every slot's owner)
            self._owners_key = centres
            self._owners = slot_owners(self.truss, self.dim, self.id, self.centre,
                                       [(b.id, b.centre) for b in heard],
                                       points=self._slot_points)
        owners = self._owners
        mine = owners == self.id
        if self.task is not None:
            mine[self.task] = True
        self.region = tuple(np.flatnonzero(mine).tolist())
        cell = self.cover.cell
        self.neighbours = cell.neighbours if cell is not None else ()
        local = (owners[:, None] == np.array((self.id, *self.neighbours))[None, :]).any(axis=1)
        self.nearby = tuple(np.flatnonzero(local).tolist())

    def broadcast(self, position: np.ndarray, time: float = 0.0) -> AssemblerBroadcast:
        """What it tells the others; rebuilt only when something in it changed (a robot on
        the move resends the same content from a new position)."""
        cover, roster = self.cover, self.roster
        # (the promises by their count of changes, the centre by its count of moves; the
        # demand follows the region's cell once it works)
        work_key = (self.state, self.held, self.removing, self.task, self.started,
                    self._promises,
                    len(self.known_placed),
                    self.claimed, self.region, self.neighbours, tuple(self._unreachable),
                    None if self.state is AssemblerState.IDLE else cover.cell)
        cover_key = (cover.moves, cover.mass, cover.settled, cover.resting, roster.team,
                     roster.gone, cover.cost_rate)
        where = position.tobytes()
        if work_key == self._work_key and cover_key == self._cover_key:
            if where == self._broadcast_where:
                return self._broadcast
            content = self._content
        else:
            content = self._content = self._new_content(work_key, cover_key)
        self._broadcast_where = where
        if content is self._content_said and self._broadcast is not None:
            self._broadcast = self._broadcast.moved_to(np.array(position, dtype=float), time)
        else:
            self._broadcast = AssemblerBroadcast.made(id=self.id, position=np.array(
                position, dtype=float), said_at=time, **content)
            self._content_said = content
        return self._broadcast

    def _new_content(self, work_key: tuple, cover_key: tuple) -> dict:
        """The broadcast's content after a change, with its counts of changes: of all of it,
        of the partition's part, and of what other assemblers take in."""
        if work_key != self._work_key:
            self._work_key, self._work = work_key, self._work_content()
        if cover_key != self._cover_key:
            self._cover_key, self._cover_part = cover_key, self._cover_content()
            self._cover_version += 1
        self._version += 1
        content = {**self._work, **self._cover_part, "version": self._version,
                   "cover_version": self._cover_version}
        # (what another assembler takes in: what is placed, what is claimed, the partition)
        # (when an assembly began matters to other assemblers only in construction in order)
        peer_key = (content["placed"], content["task"],
                    content["task_since"] if self.reveal is not None else None,
                    self._cover_version)
        if self._peer_key is None or peer_key[0] is not self._peer_key[0] or \
                peer_key[1:] != self._peer_key[1:]:
            self._peer_version += 1
        self._peer_key = peer_key
        content["peer_version"] = self._peer_version
        return content

    def _cover_content(self) -> dict:
        if self._said_centre.tobytes() != self.centre.tobytes():
            self._said_centre = self.centre.copy()
        cover = self.cover
        return dict(centre=self._said_centre, mass=cover.mass, team=self.roster.team,
                    gone=self.roster.gone, settled=cover.settled, covering=not cover.resting,
                    cost_rate=cover.cost_rate)

    def _work_content(self) -> dict:
        raw = self.placeable_counts()
        reserved = self._reserved()
        demand, demand_parts = self._needs(reserved)
        waiting = self.state is AssemblerState.WAITING and self.held is None
        return dict(
            state=self.state, demand=demand,
            placeable=tuple(max(0, raw[u] - reserved[u]) for u in self.types),
            can_accept=tuple(u for u in self.types if waiting and raw[u] > 0),
            neighbours=self.neighbours, placed=self._known_frozen, task=self.task,
            task_since=self.started, demand_parts=demand_parts,
            **(dict(removal_demand=self.removal_demand(), removable=self.removable(),
                    serving=tuple(sorted(self.requests))) if self.rules.rebuilding else {}))

    # -- the state machine ---------------------------------------------------------------
    def choose_slot(self, part_type: str) -> int:
        """The most demanding placeable slot of this type in the region (ties: lowest index)."""
        options = [k for k in self._options() if self.rules.type_of[k] == part_type]
        if not options:
            raise RuntimeError(f"assembler{self.id} holds a {part_type} it cannot place")
        unbuilt = [k for k in self.nearby if k not in self.known_placed]
        scores = slot_demand(self.truss, options, unbuilt, self.demand_scale)
        return options[int(np.argmax(scores))]

    def work_position(self, slot: int) -> np.ndarray:
        return self.truss.slots[slot].position[: self.dim].copy()

    def awaits_a_round(self) -> bool:
        """Asked again at this instant with nothing new, it would decide: its partition's
        tick waits a round to hear the masses that belong to the centres it hears."""
        return self.cover.awaits_a_round

    def wake_at(self) -> float:
        """When it wants to be asked again though nothing it hears changes (a world that
        asks only on change asks it then): a missing neighbour to judge, a promise overdue."""
        if self._unreachable:
            return min(self.roster.deadline, self._promise_deadline,
                       *self._unreachable.values())
        return min(self.roster.deadline, self._promise_deadline)

    def _read_messages(self, obs: AssemblerObservation) -> None:
        """Promises and their cancellations; a promise unkept for PROMISE_TIMEOUT is
        dropped (its deliverer may have failed with the part)."""
        for msg in obs.inbox:
            self._promises += 1
            if isinstance(msg, Request):
                if msg.cancel:
                    self.requests.pop(msg.sender, None)
                else:
                    self.requests[msg.sender] = obs.time
            elif msg.cancel:
                self.promised.pop(msg.sender, None)
            else:
                self.promised[msg.sender] = msg.part_type
                self._promised_at[msg.sender] = obs.time
        if obs.time + TICK_SLACK >= self._promise_deadline:
            late = obs.time + TICK_SLACK - PROMISE_TIMEOUT
            for sender in [j for j in self.promised if self._promised_at[j] <= late]:
                del self.promised[sender]
                self._promises += 1
            for sender in [j for j, at in self.requests.items() if at <= late]:
                del self.requests[sender]
                self._promises += 1
        self._promise_deadline = min([self._promised_at[j] + PROMISE_TIMEOUT
                                      for j in self.promised]
                                     + [at + PROMISE_TIMEOUT for at in self.requests.values()],
                                     default=np.inf)

    def _hear_team(self, obs: AssemblerObservation) -> bool:
        """What the team says; True if its partition has news (centres, masses, flags, the
        team itself)."""
        raw = obs.heard
        ids = tuple([b.id for b in raw])
        versions = tuple([b.peer_version for b in raw])
        team = self.roster.team
        news = False
        if ids != self._heard_ids or versions != self._heard_versions:
            # (when only where robots are has changed, there is nothing to take in)
            covers = tuple([b.cover_version for b in raw])
            news = ids != self._heard_ids or covers != self._heard_covers
            self._heard_ids, self._heard_versions, self._heard_covers = ids, versions, covers
            if news:
                self.roster.hear(obs.time, obs.position, raw, ids)
            else:
                self.roster.still_hears(obs.time, obs.position, raw, ids)
        else:
            self.roster.still_hears(obs.time, obs.position, raw, ids)
            if self.roster.team is team:
                return False
        news = news or self.roster.team is not team  # (or a missing neighbour judged failed)
        team = self.roster.team
        self._heard = tuple([b for b in raw if b.id in team])
        self._learn_placed(self._heard)
        self.claimed = frozenset([b.task for b in self._heard if b.task is not None])
        self._remember(self._heard)
        return news

    def _listen(self, obs: AssemblerObservation) -> tuple[AssemblerBroadcast, ...]:
        """Messages, news of its own hands, and what the team says; its partition follows."""
        self._read_messages(obs)
        if obs.unplaceable_slot is not None or self._unreachable:
            self._unplaceable(obs)
        news = self._hear_team(obs)
        heard = self._heard
        if obs.received_from is not None:
            self._promises += 1
            self.promised.pop(obs.received_from, None)
        if obs.placed_slot is not None:
            self.own_placed.add(obs.placed_slot)
            self.known_placed.add(obs.placed_slot)
            self._placed_changed({obs.placed_slot})
            self.held = None
            self.task = self.started = None
            self.state = AssemblerState.WAITING
        if obs.removed_slot is not None or obs.given_to is not None:
            self._removal_news(obs)
        cover = self.cover
        if self.reveal is not None:
            news |= self._reveal(obs.time)
        if news or cover.cell is None or (obs.time + TICK_SLACK >= cover.next_tick
                                          and not cover.resting):
            cover.update(obs.time, heard, self._out_of_range, unchanged=not news)
            news = True
        # (its region is its work: not before the first coverage has placed it)
        idle = self.state is AssemblerState.IDLE
        if not idle and (news or self._region_key is None or self._region_key[1] != self.task):
            self._update_region(self._partners())
        return self._partners()

    def _unplaceable(self, obs: AssemblerObservation) -> None:
        """A slot its skills gave up on is left for RETRY_AFTER, its part still in hand
        (WAITING: it takes it to another slot of its type, or waits to try again); one whose
        wait is over may be chosen again."""
        slot = obs.unplaceable_slot
        if slot is not None:
            self._unreachable[slot] = obs.time + RETRY_AFTER
            if self.task == slot:
                self.task = self.started = None
                self.state = AssemblerState.WAITING
        if any(until <= obs.time + TICK_SLACK for until in self._unreachable.values()):
            self._unreachable = {k: until for k, until in self._unreachable.items()
                                 if until > obs.time + TICK_SLACK}

    def _removal_news(self, obs: AssemblerObservation) -> None:
        """Its own hands in a removal: the part came out (it now holds it), or went to a
        deliverer (back to WAITING)."""
        if obs.removed_slot is not None:
            slot = obs.removed_slot
            self.own_placed.add(slot)
            self.known_placed.add(slot)
            self._placed_changed({slot})
            self.held = self.rules.type_of[slot]
            self.task = self.started = None
        if obs.given_to is not None:
            self._promises += 1
            self.requests.pop(obs.given_to, None)
            self.held = None
            self.removing = False
            self.state = AssemblerState.WAITING

    def _place_held(self, heard: tuple[AssemblerBroadcast, ...]) -> None:
        """A part in its hands with no slot (the target changed under it): the most
        demanding slot it fits, or, with none in its region, it offers the part to a
        deliverer as if it had taken it out."""
        if any(self.rules.type_of[k] == self.held for k in self._options()):
            self.task = self.choose_slot(self.held)
            self.state = AssemblerState.MOVING_ASSEMBLY
            self._update_region(heard)  # (its task is its own, wherever V_i goes)
        elif self._unreachable and any(self.rules.type_of[k] == self.held
                                       for k in self._options(retrying=True)):
            return  # (only a slot it gave up on lately takes it: it keeps it till then)
        else:
            self.removing = True
            self.state = AssemblerState.DISASSEMBLING

    def _waiting_place(self) -> np.ndarray | None:
        """Where it waits in a reconfiguration, with nothing promised to it: at the most
        demanding slot of its region it could fill now, else at the part it would take out
        next. The work lies where the two structures differ, perhaps far from where the
        robot stands, and a deliverer asks the robots it hears there (None: where it is)."""
        if not self.rules.rebuilding or self.promised:
            return None
        options = self._options()
        if options:
            unbuilt = [k for k in self.nearby if self._unplaced[k]]
            slot = options[int(np.argmax(slot_demand(self.truss, options, unbuilt,
                                                     self.demand_scale)))]
        else:
            slot = self.choose_removal()
        return None if slot is None else self.work_position(slot)

    def choose_removal(self) -> int | None:
        """findOptimalEdge (Algorithm 5, line 5): the removable slot of its region with the
        most still to come out around it (ties: lowest index); None if there is none."""
        options = self._removal_options()
        if not options:
            return None
        left = [k for k in self.nearby if self._unremoved[k]]
        scores = slot_demand(self.truss, options, left, self.demand_scale)
        return options[int(np.argmax(scores))]

    def _reveal(self, time: float) -> bool:
        """The revealed density now, from what it knows placed and the assemblies it hears
        of (its own included); True if it changed."""
        tasks = {b.task: b.task_since for b in self._heard
                 if b.task is not None and b.task_since is not None}
        if self.started is not None:
            tasks[self.task] = self.started
        starts = remember_starts(self._starts, time, self.reveal.reveal_time, tasks,
                                 self._known_frozen)
        view = self.reveal.view(time, self._known_frozen, starts)
        if view is self.cover.view:
            return False
        self.cover.view = view
        return True

    def _remember(self, heard: tuple[AssemblerBroadcast, ...]) -> None:
        """The last word of every team member heard so far: a neighbour that has driven out
        of range still bounds its region where its centre was last heard (its region does
        not grow into the neighbour's; a failed one leaves the team, and the memory)."""
        team = self.roster.team
        memory = self._memory
        for b in heard:
            memory[b.id] = b
        if len(memory) == len(heard):  # (all it remembers is heard now, and on the team)
            self._out_of_range = ()
            return
        for j in [j for j in memory if j not in team]:
            del memory[j]
        here = {b.id for b in heard}
        self._out_of_range = tuple(memory[j] for j in sorted(memory) if j not in here)

    def _partners(self) -> tuple[AssemblerBroadcast, ...]:
        """Whom its partition is worked out with: those it hears, and those it remembers."""
        if not self._out_of_range:
            return self._heard
        return tuple(sorted(self._heard + self._out_of_range, key=lambda b: b.id))

    def _disassembly(self, obs: AssemblerObservation) -> tuple:
        """MOVING_DISASSEMBLY and DISASSEMBLING (Algorithm 5, lines 9-19): go to the slot,
        take its part out, hand it to a deliverer that asked for one (goal, action,
        target)."""
        if self.state is AssemblerState.MOVING_DISASSEMBLY:
            goal = self.work_position(self.task)
            if self.task not in self._removal_options():
                # (what it has heard since it chose forbids it now: it chooses again)
                self.task, self.removing = None, False
                self.state = AssemblerState.WAITING
                return None, "accept", ()
            if not reached(obs, goal):
                return goal, "approach", self.task
            self.state = AssemblerState.DISASSEMBLING
            self.started = obs.time
        if self.held is None:
            return None, "remove", self.task
        if not self.requests and any(self.rules.type_of[k] == self.held
                                     for k in self._options()):
            # (a part in its hands that no deliverer has asked for and that fits a slot of its
            # own region: it puts it in itself, a deliverer's trip saved)
            self.removing = False
            self.task = self.choose_slot(self.held)
            self.state = AssemblerState.MOVING_ASSEMBLY
            return self.work_position(self.task), "approach", self.task
        # (any deliverer that asked may take it: one that asked first may have failed; with
        # none asking, it waits where deliverers look for parts, as in WAITING)
        return (None if self.requests else self._waiting_place()), "give", tuple(
            sorted(self.requests, key=lambda j: (self.requests[j], j)))

    def step(self, obs: AssemblerObservation) -> Command:
        heard = self._listen(obs)
        if self.state is AssemblerState.IDLE and self.cover.resting:
            # Algorithm 1, line 2 done: it and every robot it hears have settled
            self.state = AssemblerState.WAITING
            self._update_region(heard)

        goal = None
        action = None
        target = None
        if self.state is AssemblerState.IDLE:
            # the first coverage: the robot follows its centre (its arrival is no news)
            goal, action = self.centre.copy(), "follow"
        if (obs.received_from is not None and self.held is None and self.state in (
                AssemblerState.MOVING_DISASSEMBLY, AssemblerState.DISASSEMBLING)):
            # a part it accepted arrived after it set out to take one out (a hand-over takes
            # time where robots have bodies): it places that part first, the removal waits
            self.task, self.removing = None, False
            self.state = AssemblerState.WAITING
        if self.state is AssemblerState.WAITING:
            if obs.held is not None and self.held is None:
                self.held = obs.held  # (a hand-over: it takes the part to a slot of its own)
                self._place_held(heard)
            elif self.held is not None and not self.removing:
                self._place_held(heard)
            elif self.requests and (slot := self.choose_removal()) is not None:
                # Algorithm 5, lines 4-7: a deliverer asked for a part
                self.task, self.removing = slot, True
                self.state = AssemblerState.MOVING_DISASSEMBLY
                self._update_region(heard)
            else:
                if self.requests:  # (nothing it may take out now: it says so)
                    self.requests.clear()
                    self._promises += 1
                action = "accept"
                goal = self._waiting_place()
        if self.state in (AssemblerState.MOVING_DISASSEMBLY, AssemblerState.DISASSEMBLING):
            goal, action, target = self._disassembly(obs)
        if self.state is AssemblerState.MOVING_ASSEMBLY:
            # 'approach': where it is going and for which slot (a world with bodies works out
            # where to stand to reach it; a point robot just goes there)
            goal, action, target = self.work_position(self.task), "approach", self.task
            if reached(obs, goal):
                self.state = AssemblerState.ASSEMBLING
                self.started = obs.time
        if self.state is AssemblerState.ASSEMBLING:
            action, target = "place", self.task
        bc = self.broadcast(obs.position, obs.time)
        if action == "accept":
            target = bc.can_accept
        return Command(goal=goal, action=action, target=target, broadcast=bc)
