"""An agent's Command, turned into the skill that carries it out.

An assembler's `approach` sends its base to a place to stand for the slot, `place` starts the
placement once it is there, no goal holds it where it waits. A deliverer's `pickup` and
`return` are depot visits, `handover` (within reach, the assembler accepting the part) starts
the hand-over, `approach` sends it beside the assembler, and a goal point sends it to the
depot or to the edge of its lane nearest a sampled target.

Where a robot goes to stand, meet or wait is chosen clear of the places other robots take:
those it senses (their bodies, within its sensing radius) and those it hears announced (the
place a robot in earshot says it is going to, :attr:`Body.claim`). Nothing else of another
robot: not the slot it works for, not what it is doing.
"""

from __future__ import annotations

import math

import numpy as np

from trussim.controllers.messages import Command
from trussim.controllers.navigation import Box
from trussim.envs.ledger import PartLedger
from trussim.envs.physics.arm import Arm
from trussim.envs.physics.bodies import AssemblerBody, DelivererBody, Goal
from trussim.envs.physics.depot import Depot
from trussim.envs.physics.docking import Docking
from trussim.envs.physics.giving import Giving
from trussim.envs.physics.handover import Handover
from trussim.envs.physics.navigation import Navigator
from trussim.envs.physics.params import PhysicsParams
from trussim.envs.physics.placement import Placing
from trussim.envs.physics.removal import Removing


class Orders:
    def __init__(self, params: PhysicsParams, assemblers: list[AssemblerBody],
                 deliverers: list[DelivererBody], arms: list[Arm], navigator: Navigator,
                 placing: Placing, docking: Docking, handover: Handover, depot: Depot,
                 ledger: PartLedger, types: tuple[str, ...], lane: Box, outside,
                 comm_range: float, removing: Removing, giving: Giving):
        self.params = params
        self.assemblers = assemblers
        self.deliverers = deliverers
        self.bodies = [*assemblers, *deliverers]
        self.arms = arms
        self.nav = navigator
        self.placing = placing
        self.docking = docking
        self.handover = handover
        self.depot = depot
        self.ledger = ledger
        self.types = types
        self.lane = lane
        self.outside = outside
        self.clearance = params.navigation.robot_clearance
        self.comm_range = comm_range
        self.removing = removing
        self.giving = giving
        self._refused: tuple[int, int] | None = None  # (robot, slot) last refused a removal

    # -- where others are ----------------------------------------------------------------
    def taken(self, k: int, claims_of: list, exclude: tuple[int, ...] = ()
              ) -> list[np.ndarray]:
        """Places robot k keeps clear of: where the robots it senses stand, and the places
        that robots in earshot (among `claims_of`) announce they are going to."""
        senses = self.nav.senses
        bases = senses.bases
        sensed = [bases[o][:2] for o in senses.near(k) if o not in exclude]
        heard = [b.claim for b in claims_of if b.k != k and b.k not in exclude
                 and b.claim is not None and self.in_earshot(k, b.k)]
        return heard + sensed

    def in_earshot(self, k: int, o: int) -> bool:
        return bool(self.nav.senses.distance[k, o] <= self.comm_range)

    def stand(self, body: AssemblerBody, slot: int, skip: int) -> np.ndarray:
        return self.placing.stand_pose(self.arms[body.index], slot, skip,
                                       self.taken(body.k, self.assemblers))

    def meet(self, body: DelivererBody, i: int, where: np.ndarray) -> np.ndarray:
        """Beside assembler i, which stands at `where` (sensed, or as heard)."""
        return self.handover.meet_pose(where, self.taken(body.k, self.deliverers,
                                                         exclude=(i,)))

    def clear_spot(self, k: int, p: np.ndarray) -> np.ndarray:
        """p, or the nearest place around it (rings of 0.8 m) that no other robot takes, and
        that is outside the keep-out boxes."""
        taken = self.taken(k, self.bodies)
        for radius in (0.0, 0.8, 1.6, 2.4):
            for angle in (np.arange(8) * math.pi / 4 if radius else (0.0,)):
                q = p + radius * np.array([math.cos(angle), math.sin(angle)])
                if any(box.contains(q) for box in self.nav.obstacles):
                    continue
                if all(np.linalg.norm(q - t_) > self.clearance for t_ in taken):
                    return q
        return p

    # -- commands ------------------------------------------------------------------------
    def assembler(self, body: AssemblerBody, c: Command) -> None:
        body.goal = None if c.goal is None else np.asarray(c.goal, dtype=float)
        body.goal_slot = int(c.target) if c.action == "approach" else None
        if body.procedure is not None:
            return
        base = self.nav.senses.bases[body.k]
        held = self.ledger.held_part(body.index)
        if c.action == "approach":
            slot = int(c.target)
            skip = (body.approach_skip % self.params.placement.stand_tries
                    + body.tried_from.get(slot, 0))
            self.nav.go(body, (Goal.SLOT, slot, skip),
                        lambda: self.stand(body, slot, skip))
        elif c.action == "place" and held is not None and body.nav.done(base):
            self.placing.begin(body, held, int(c.target), self.nav.senses.t)
        elif c.action == "remove" and held is None and body.nav.done(base):
            # (a refused removal is logged once; the agent's own rule should never ask it)
            asked = (body.k, int(c.target))
            if self._refused != asked and not self.removing.begin(body, asked[1],
                                                                   self.nav.senses.t):
                self._refused = asked
        elif c.action == "follow":
            # the first coverage: after its virtual centre, to the nearest place outside the
            # structure's keep-out (keyed to a 0.25 m cell: the centre moves every tick);
            # where it arrives it waits
            g = np.asarray(c.goal, dtype=float)[:2]
            self.nav.go(body, (Goal.CENTRE, tuple(np.round(g * 4.0))),
                        lambda: self._wait_at(body, g), tol=self.params.navigation.point_tol)
        elif c.goal is None or body.nav.key is None:
            # (a goal it does not drive to, a waiting place, with no navigation left: its
            # place to stand was given up while it gave a part away; it stays where it is)
            self.nav.go(body, (Goal.HOLD, body.hold_rev), body.hold)

    def _wait_at(self, body: AssemblerBody, centre: np.ndarray) -> np.ndarray:
        """Where an assembler following its centre goes, and waits once there (any yaw)."""
        pose = np.array([*self.clear_spot(body.k, self.outside(centre)), math.nan])
        body.hold = pose.copy()
        body.hold_rev += 1
        return pose

    def deliverer(self, body: DelivererBody, c: Command, assembler_commands: list[Command]
                  ) -> None:
        body.goal = None if c.goal is None else np.asarray(c.goal, dtype=float)
        if body.procedure is not None:
            return
        t = self.nav.senses.t
        j, k = body.index, body.k
        carried = self.ledger.carried_part(j)
        if c.action == "pickup" and carried is None:
            self.docking.start_pickup(body, c.target, self.types, t)
        elif c.action == "return" and carried is not None:
            self.docking.start_return(body, carried, t)
        elif c.action == "handover" and self.handover.close(k, int(c.target)):
            i = int(c.target)
            self._hand_over(body, self.assemblers[i], assembler_commands[i], carried)
        elif (c.action == "collect" and carried is None and self.handover.close(k, int(c.target))
              and self._collect(body, self.assemblers[int(c.target)],
                                assembler_commands[int(c.target)])):
            pass
        elif c.action in ("approach", "handover", "collect"):
            # (a hand-over asked from beyond reach: the agent's goal and the assembler's
            # position agree, but it arrived at a target t next to the assembler; it goes to
            # the assembler first)
            i = int(c.target)
            bases = self.nav.senses.bases
            # where the assembler is: sensed if near, else where it says it is
            sensed = i in self.nav.senses.near(k)
            where = bases[i][:2] if sensed else np.asarray(c.goal, dtype=float)[:2]
            # a deliverer queued beyond arm's reach looks again for a free place near the
            # assembler every few seconds
            far = not self.handover.close(k, i)
            again = (int(t // self.params.handover.requeue_every)
                     if far and body.nav.done(bases[k]) else 0)
            self.nav.go(body, (Goal.MEET, i, tuple(np.round(where, 3)), again),
                        lambda: self.meet(body, i, where))
        elif c.goal is not None:
            g = np.asarray(c.goal, dtype=float)
            if self.depot.is_point(g):
                self.nav.go(body, (Goal.DEPOT,), self.depot.waiting_place(j))
            else:
                # a target t is where the deliverer asks t's owner: it goes to the nearest
                # point of its lane, clear of where the assemblers work (keyed to a 0.25 m
                # cell: a deliverer holding where it is sends its own, slightly drifting,
                # position as its goal)
                self.nav.go(body, (Goal.POINT, tuple(np.round(g * 4.0))),
                            lambda: np.array([*self.clear_spot(
                                k, self.lane.push_out(self.outside(g))), math.nan]),
                            tol=self.params.navigation.point_tol)

    def _collect(self, body: DelivererBody, assembler: AssemblerBody, ac: Command) -> bool:
        """A hand-over reversed, if both are ready: the assembler gives its part to this
        deliverer, is not busy, and the deliverer has arrived beside it with an empty
        cradle."""
        part = self.ledger.held_part(assembler.index)
        if (ac.action == "give" and body.index in (ac.target or ()) and part is not None
                and assembler.procedure is None
                and body.nav.done(self.nav.senses.bases[body.k])):
            self.giving.begin(assembler, body, part, self.nav.senses.t)
            return True
        return False

    def _hand_over(self, body: DelivererBody, assembler: AssemblerBody, ac: Command,
                   carried: int | None) -> None:
        """Both sides ready: the assembler accepts this type now, has free hands and is not
        busy, and the deliverer has arrived beside it."""
        part_type = self.ledger.carried_type(body.index)
        if (ac.action == "accept" and part_type in (ac.target or ())
                and assembler.procedure is None
                and self.ledger.held_part(assembler.index) is None
                and body.nav.done(self.nav.senses.bases[body.k])):
            self.handover.begin(assembler, body, carried, self.nav.senses.t)
