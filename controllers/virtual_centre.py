"""An assembling robot's virtual centre: equal-mass partitioning as a background process.

Algorithm 2 keeps the coverage controller running in every assembling robot for the whole
build, around a virtual centre p_i (the robot itself goes where its work is): its region V_i
is the Voronoi cell of p_i among the centres it hears. Each round the robot recomputes V_i and
its mass from what it hears; on a coverage tick (every `CoverageParams.dt`) it moves p_i by
Eq. 7, unless it is settled and nothing it hears has changed since it last decided ("the
robots end it when the cost function settles down", Sec. IV-A).

The team size that normalises the masses is learnt by messages (`Roster`), never read from a
world: a robot knows the members it hears and those its neighbours report, less those
reported failed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from trussim.controllers.coverage import (
    CoverageObservation,
    EqualMassCoverage,
    Heard,
)
from trussim.controllers.reveal import RevealView
from trussim.controllers.voronoi import Cell

#: A coverage tick is due this close to its time (ticks fall on sums of dt).
TICK_SLACK = 1e-9
#: s: a neighbour unheard for this long, that could not have driven out of range meanwhile,
#: has failed. Five of the physics world's 0.1 s decisions (a missed message or two is no
#: failure), short beside the minutes a region's work takes; it costs 2 * max_speed *
#: FAILURE_TIMEOUT of range (1 m at the kinematic 1 m/s: a robot that falls silent nearer the
#: edge of everyone's range than that is missed by no one until someone comes closer).
FAILURE_TIMEOUT = 0.5


class Announcement(Protocol):
    """What a centre needs from a neighbour's broadcast."""

    id: int
    centre: np.ndarray
    position: np.ndarray
    mass: float
    team: frozenset[int]
    gone: frozenset[int]
    settled: bool
    said_at: float  # when it said where it is
    cost_rate: float  # its own term of dH/dt (Eq. 15)


@dataclass
class Roster:
    """Who is on the team, as one robot has heard it: itself, the robots it hears and the
    members they report, less the members reported failed (`gone`, which spreads the same
    way). A robot reports a neighbour failed when it stops hearing it although the neighbour
    was last heard too deep inside its range to have driven out of it since (the paper's
    "a robot can detect failure of its neighbor"). A member wrongly reported failed would
    lose its region to its neighbours for good, so the test errs the other way: a robot that
    falls silent at the edge of the range is not missed until some robot near it notices."""

    own: int
    comm_range: float
    max_speed: float
    timeout: float = FAILURE_TIMEOUT
    team: frozenset[int] = frozenset()
    gone: frozenset[int] = frozenset()
    #: when it last heard, whom, and where it was itself then
    _last: tuple = (0.0, (), np.zeros(2))
    _last_ids: tuple[int, ...] = ()  # ... the ids of those it heard
    #: robots no longer heard that could not have left: (since when, last word, own
    #: position when it was last heard)
    _missing: dict = field(default_factory=dict)
    deadline: float = math.inf  # when the first of those is due to be judged

    def __post_init__(self) -> None:
        self.team = frozenset({self.own})

    @property
    def size(self) -> int:
        return len(self.team)

    def hear(self, time: float, position: np.ndarray, heard: Sequence[Announcement],
             ids: tuple[int, ...] | None = None) -> None:
        """`ids`: those of `heard`, where the caller has them."""
        here = tuple([b.id for b in heard]) if ids is None else ids
        last_time, last_heard, last_position = self._last
        if here != self._last_ids:  # someone fell silent or came in range
            self._detect(time, here, last_time, last_heard, last_position)
        if self._missing:
            self._judge(time, here)
        self._last, self._last_ids = (time, heard, position), here
        gone, team = self.gone, self.team
        for b in heard:
            if b.gone is not gone and not b.gone <= gone:
                gone = gone | b.gone
            if b.team is not team and (b.id not in team or not b.team <= team):
                team = team | b.team | {b.id}
        if gone is not self.gone:
            self.gone = gone - {self.own}
        self.team = team - self.gone if self.gone & team else team

    def still_hears(self, time: float, position: np.ndarray,
                    heard: Sequence[Announcement], ids: tuple[int, ...] | None = None) -> None:
        """The same robots heard again (nothing new in what they say): when and where."""
        self._last = (time, heard, position)
        self._last_ids = tuple([b.id for b in heard]) if ids is None else ids
        if time + TICK_SLACK >= self.deadline:
            before = self.gone
            self._judge(time, self._last_ids)
            if self.gone is not before:
                self.team = self.team - self.gone

    def _detect(self, time: float, here: tuple[int, ...], last_time: float,
                last_heard: Sequence[Announcement], last_position: np.ndarray) -> None:
        """Robots no longer heard that could not have driven out of range since: missing,
        to be judged once they have been unheard for the timeout."""
        for b in last_heard:
            if b.id not in here and b.id not in self._missing and self._within(
                    b, last_position, time + self.timeout - min(last_time, b.said_at)):
                self._missing[b.id] = (time, b, last_position, min(last_time, b.said_at))
        self.deadline = min([m[0] + self.timeout for m in self._missing.values()],
                            default=math.inf)

    def _within(self, b: Announcement, position: np.ndarray, since: float) -> bool:
        """Robot b, last heard at distance d, must still be in range `since` seconds after it
        said where it was (both may have driven apart at top speed meanwhile)."""
        d = math.hypot(float(b.position[0] - position[0]), float(b.position[1] - position[1]))
        return d + 2.0 * self.max_speed * since < self.comm_range

    def _judge(self, time: float, here: tuple[int, ...]) -> None:
        """Missing robots heard again are not missing; those unheard for the timeout that
        must still be in range have failed."""
        for j, (since, b, position, said) in list(self._missing.items()):
            if j in here:
                del self._missing[j]
            elif time + TICK_SLACK >= since + self.timeout:
                del self._missing[j]
                if self._within(b, position, time - said):
                    self.gone = self.gone | {j}
        self.deadline = min([m[0] + self.timeout for m in self._missing.values()],
                            default=math.inf)


def _by_id(b: Announcement) -> int:
    return b.id


class VirtualCentre:
    """One robot's partition: its virtual centre, region and mass, kept live by Eq. 7.

    `settled` is its own settling rule at its last decision (what it tells its neighbours);
    it rests, deciding nothing, once it was settled, every robot it heard said so too, and
    nothing it hears has changed since. Until then it moves on every tick, as the whole team
    does while anyone is unsettled, only here "anyone" is anyone it hears."""

    def __init__(self, robot_id: int, controller: EqualMassCoverage, centre: np.ndarray,
                 roster: Roster):
        self.id = robot_id
        self.controller = controller
        self.site = controller.density.site
        self.dt = controller.params.dt
        self.centre = np.array(centre, dtype=float)
        self.roster = roster
        self.cell: Cell | None = None
        self.mass = 0.0  # normalised by the team size it knows
        self.settled = False  # its settling rule, at its last decision
        self._all_settled = False  # ... and every robot it heard then said so
        self.next_tick = -np.inf
        self._decided: tuple | None = None  # the inputs of its last decision
        self._inputs: tuple | None = None  # the inputs it has now
        self._where: tuple | None = None  # ... their centres and team
        self._obs: CoverageObservation | None = None  # ... and the observation they are from
        self._rests = False  # `resting`, as of its last update
        self._awaits_a_round = False  # `awaits_a_round`, as of its last update
        self.moves = 0
        self.cost_rate = 0.0  # its own term of dH/dt at its last decision (Eq. 14)
        self.feed_forward = 0.0  # F_i at its last decision (Eq. 11)
        self.view: RevealView | None = None  # the revealed density it partitions by

    @property
    def resting(self) -> bool:
        """Nothing to do on the next tick unless what it hears changes."""
        return self._rests

    @property
    def awaits_a_round(self) -> bool:
        """Its tick is due but what it heard at its last update was new: asked again at the
        same instant with nothing new, it decides (a world that asks only on change must
        ask it all the same)."""
        return self._awaits_a_round

    def observation(self, heard: Sequence[Announcement]) -> CoverageObservation:
        """What its region and command are computed from (the same for a batch prefetch)."""
        team = self.roster.team
        view = self.view
        if view is None:
            return CoverageObservation(self.id, self.centre, tuple(
                [Heard(b.id, b.centre, b.mass) for b in heard if b.id in team]), len(team))
        return CoverageObservation(self.id, self.centre, tuple(
            [Heard(b.id, b.centre, b.mass, b.cost_rate) for b in heard if b.id in team]),
            len(team), view.density, view.rate, view.key)

    def update(self, time: float, heard: Sequence[Announcement],
               remembered: Sequence[Announcement] = (), *, unchanged: bool = False) -> bool:
        """Region and mass from what it hears (and the last word of members out of range,
        `remembered`); on a due coverage tick, Eq. 7 unless it rests. True if the centre
        moved. `unchanged`: the caller knows that what it hears is what it heard at the last
        update (the same robots, saying the same for the partition), so nothing is redone.

        It decides only when what it hears is what it heard the round before: the masses its
        neighbours broadcast then belong to the centres they broadcast (each tick takes three
        rounds: a move, the new regions' masses, and a quiet round). The density is the
        controller's own, or `self.view`, the revealed one, set by the robot beforehand."""
        if unchanged and self._obs is not None:
            obs, inputs = self._obs, self._inputs
        else:
            # (by id: the order a batch of the team's cells is worked out in)
            partners = sorted((*heard, *remembered), key=_by_id) if remembered else heard
            obs = self._obs = self.observation(partners)
            self.cell = self.controller.region(obs)
            self.mass = self.controller.mass(self.cell, obs.team_size, obs.density)
            # (a member that drove out of range said last that it was settled, and its
            # centre still bounds the region: its leaving is no news)
            inputs = (obs.command_key, tuple([b.settled for b in partners]))
        # (a density that changes with time changes the masses at every instant: then the
        # masses heard belong to the centres heard once the centres are those of the round
        # before, and a tick decides on them, one instant's change of density late)
        where = (*inputs[0][:3], inputs[0][5])
        quiet = inputs == self._inputs or (obs.rate is not None and where == self._where)
        self._inputs, self._where = inputs, where
        self._rests = self._all_settled and inputs == self._decided
        due = time + TICK_SLACK >= self.next_tick and not self._rests
        self._awaits_a_round = due and not quiet
        if not quiet or not due:
            return False
        command = self.controller.command(obs, self.cell)
        self._decided = inputs
        self.settled = command.settled
        self.cost_rate, self.feed_forward = command.cost_rate, command.feed_forward
        self._all_settled = self._rests = command.settled and all(inputs[1])
        self.next_tick = time + self.dt
        if self._all_settled:
            return False
        self.centre = self.site.clip(self.centre + self.dt * command.velocity)
        self._obs = None  # (from where it was)
        self.moves += 1
        return True
