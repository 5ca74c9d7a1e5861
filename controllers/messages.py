"""The Observation/Command seam between the robots' brains and the worlds that carry them.

A world (kinematic or physics) builds one Observation per robot from what that robot senses
and what it hears within communication range, and carries out the Command it gets back. The
agents never see world state: a decision that is not a function of an Observation (and the
agent's own memory) cannot be written against these types.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from enum import Enum
from typing import NamedTuple

import numpy as np


class AssemblerState(Enum):
    """States of an assembling robot (the paper's Sec. IV-C lists all six)."""

    IDLE = "IDLE"
    WAITING = "WAITING"
    MOVING_ASSEMBLY = "MOVING_ASSEMBLY"
    ASSEMBLING = "ASSEMBLING"
    MOVING_DISASSEMBLY = "MOVING_DISASSEMBLY"
    DISASSEMBLING = "DISASSEMBLING"


class DelivererState(Enum):
    """States of a delivering robot (Algorithm 6 adds ToPICKUP and PICKING for disassembly)."""

    IDLE = "IDLE"
    TO_SOURCE = "ToSOURCE"
    TO_TARGET = "ToTARGET"
    TO_ASSEMBLY = "ToASSEMBLY"
    TO_PICKUP = "ToPICKUP"
    PICKING = "PICKING"


#: integer codes for traces, in declaration order
ASSEMBLER_CODES = {s: k for k, s in enumerate(AssemblerState)}
DELIVERER_CODES = {s: k for k, s in enumerate(DelivererState)}


@dataclass(frozen=True)
class AssemblerBroadcast:
    """What an assembling robot tells every robot in range, every control tick."""

    id: int
    position: np.ndarray  # where it is now
    centre: np.ndarray  # its virtual centre: its region is the Voronoi cell of this point
    state: AssemblerState
    mass: float  # normalised region mass
    #: D_i per part type (Sec. II-B): the integral over V_i of phi_t - rho through that
    #: type's slot Gaussians, less the mass of the parts promised to it or in its hands
    demand: tuple[float, ...]
    placeable: tuple[int, ...]  # per type: slots it can fill now, less parts promised to it
    can_accept: tuple[str, ...]  # types it would take in a hand-over right now
    neighbours: tuple[int, ...]  # its Voronoi neighbours (by virtual centres)
    placed: frozenset[int]  # slots it knows placed, its own and heard (placement rules)
    team: frozenset[int] = frozenset()  # the team as it knows it (how many share Q)
    gone: frozenset[int] = frozenset()  # members it knows failed
    settled: bool = True  # its coverage met its settling rule at its last decision
    covering: bool = False  # its coverage will act on the next tick
    task: int | None = None  # the slot it is assembling or going to: no one else takes it
    #: when it began assembling `task` (None until it does): construction in order reveals
    #: the slots the part opens from then on (Algorithm 3)
    task_since: float | None = None
    #: its own term of dH/dt at its last coverage decision (Eqs. 14-15; 0 while the density
    #: it partitions by is constant)
    cost_rate: float = 0.0
    demand_parts: tuple[int, ...] = ()  # per type: unplaced, unpromised parts of its region
    #: reconfiguration: Delta M^d (Eq. 18), the mass of its region's parts still to come out
    #: (those it is taking out, or has in hand, no longer counted)
    removal_demand: float = 0.0
    #: reconfiguration: parts it could hand a deliverer now (the part in its hands, if
    #: nobody has asked for it, or parts it may take out now), less the requests it holds
    removable: int = 0
    serving: tuple[int, ...] = ()  # reconfiguration: the deliverers whose requests it holds
    #: counts its changes of everything but `position` (a robot on the move resends the
    #: rest as it was: listeners skip what they have already taken in)
    version: int = 0
    cover_version: int = 0  # ... and of what it says for the partition (centre to `gone`)
    #: ... and of what another assembler takes from it: the partition, `placed` and `task`
    #: (the rest is for the deliverers)
    peer_version: int = 0
    said_at: float = 0.0  # when it last said where it is (s; it may say it again later)

    @property
    def total_demand(self) -> float:
        return float(sum(self.demand))

    @property
    def total_work(self) -> float:
        """Delta M^a + Delta M^d: what Algorithm 6 ranks assemblers by."""
        return float(sum(self.demand)) + self.removal_demand

    @staticmethod
    def made(**fields) -> AssemblerBroadcast:
        """A broadcast from all its required fields, made as `moved_to` makes one (robots
        make one every time what they say changes)."""
        missing = _REQUIRED - fields.keys()
        if missing:
            raise TypeError(f"AssemblerBroadcast needs {', '.join(sorted(missing))}")
        out = object.__new__(AssemblerBroadcast)
        out.__dict__.update(_DEFAULTS)
        out.__dict__.update(fields)
        return out

    def moved_to(self, position: np.ndarray, time: float) -> AssemblerBroadcast:
        """The same broadcast sent from another position (a robot on the move resends it;
        made without the dataclass's field-by-field set-up, which costs more)."""
        out = object.__new__(AssemblerBroadcast)
        out.__dict__.update(self.__dict__)
        out.__dict__["position"] = position
        out.__dict__["said_at"] = time
        return out


_DEFAULTS = {f.name: f.default for f in dataclasses.fields(AssemblerBroadcast)
             if f.default is not dataclasses.MISSING}
_REQUIRED = frozenset(f.name for f in dataclasses.fields(AssemblerBroadcast)) - _DEFAULTS.keys()


@dataclass(frozen=True)
class Promise:
    """Deliverer -> assembler: 'I am bringing you a part of this type' (or no longer)."""

    sender: int
    part_type: str
    cancel: bool = False


@dataclass(frozen=True)
class Request:
    """Deliverer -> assembler: 'hand me a part you take out' (Algorithm 6, line 11), or no
    longer."""

    sender: int
    cancel: bool = False


class AssemblerObservation(NamedTuple):
    """What an assembling robot senses and hears this round (a named tuple: the worlds make
    one per robot per round)."""

    id: int
    time: float
    position: np.ndarray
    goal: np.ndarray | None  # the goal the world is taking it to (from its last command)
    arrived: bool  # at that goal
    held: str | None  # type of the part in its hands, if any
    received_from: int | None  # the deliverer whose hand-over it took since last time
    placed_slot: int | None  # the slot it finished assembling since the last observation
    inbox: tuple[Promise | Request, ...]
    heard: tuple[AssemblerBroadcast, ...]  # other assemblers within range
    removed_slot: int | None = None  # the slot it finished taking a part out of
    given_to: int | None = None  # the deliverer it handed a part to since last time
    #: the slot its skills gave up placing its part in (from every place to stand)
    unplaceable_slot: int | None = None


class DelivererObservation(NamedTuple):
    """What a delivering robot senses and hears this round."""

    id: int
    time: float
    position: np.ndarray
    goal: np.ndarray | None
    arrived: bool
    carrying: str | None
    at_depot: bool
    depot_stock: tuple[int, ...] | None  # per part type; the depot tells robots docked at it
    heard: tuple[AssemblerBroadcast, ...]  # assemblers within range


def reached(obs: AssemblerObservation | DelivererObservation, goal: np.ndarray,
            tol: float = 0.0) -> bool:
    """True when the world reports arrival at this very goal (not at an older one), or at
    one within ``tol`` of it (a robot's position as its neighbours hear it jitters)."""
    if not obs.arrived or obs.goal is None:
        return False
    if tol == 0.0:
        return bool(np.array_equal(np.asarray(obs.goal), np.asarray(goal)))
    return bool(np.linalg.norm(np.asarray(obs.goal) - np.asarray(goal)) <= tol)


@dataclass(frozen=True)
class Command:
    """What a robot asks its world to do this tick.

    goal: where to go (None: stay). action: one of 'approach' (going to work on a slot, or to
    meet an assembler), 'follow' (going after a goal that moves: its virtual centre), 'pickup',
    'return', 'handover', 'place', 'accept', 'remove' (take the part out of a slot), 'give'
    (hand the part in its hands to a deliverer), 'collect' (take it from an assembler) or
    None; `target` names the part type, the robot or the slot.
    """

    goal: np.ndarray | None = None
    action: str | None = None
    target: int | str | tuple[str, ...] | None = None
    messages: tuple[tuple[int, Promise | Request], ...] = ()
    broadcast: AssemblerBroadcast | None = None
