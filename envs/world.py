"""What the runner needs of a world: both the kinematic and the physics world implement it.

A world owns its bodies and its clock and carries out what its agents decide; the runner
(:mod:`trussim.envs.runner`) owns the run: when it starts, when it ends and why, its health
checks, interrupts and progress. One step is the world's own unit of time: an event-driven
round in the kinematic world, a 20 ms control tick in the physics world.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from enum import Enum
from typing import Protocol

import numpy as np


class Team(Enum):
    """The two kinds of robot, in the order they decide in each round: deliverers hear what
    the assemblers have just broadcast."""

    ASSEMBLERS = "assemblers"
    DELIVERERS = "deliverers"


@dataclass(frozen=True)
class Step:
    """What one step of a world ended with: go on, or the run is over (reason None: the
    structure is complete)."""

    over: bool = False
    reason: str | None = None


GO_ON = Step()


@dataclass(frozen=True)
class Progress:
    """Where a build stands: what the runner shows and what its livelock rule watches."""

    placed: int
    required: int
    sim_time: float  # s of simulated time since the build started
    pickups: int  # parts taken from the depot so far
    returns: int  # parts brought back to the depot so far


@dataclass(frozen=True)
class Quantity:
    """Numbers that must stay finite: row k of `values` belongs to `owners[k]` (a robot, a
    part or the scene), so that a bad value is reported with whose it is."""

    name: str
    owners: tuple[str, ...]
    values: np.ndarray


class World(Protocol):
    """A world as the runner drives it."""

    #: the world's name in the summary ("kinematic", "physics")
    name: str
    #: steps between health checks (a check of a whole MuJoCo state every tick costs time)
    health_every: int
    #: simulated seconds without a placement, while robots work, that are a livelock
    livelock_time: float

    def begin(self) -> Step:
        """The coverage phase, the agents and the first observations; a Step that is over
        if the build cannot start (the assemblers' regions are no partition)."""
        ...

    def agents(self, team: Team) -> list:
        """The team's agents (AssemblerAgent, DelivererAgent): the runner makes them
        decide."""
        ...

    def observe(self, team: Team) -> list:
        """One Observation per robot of the team: what it senses and hears within its
        communication range now; None for a robot that does not decide now (it keeps its
        last command)."""
        ...

    def command(self, team: Team, commands: list) -> None:
        """The team's decisions (None where it did not decide): the world keeps them and
        routes their broadcasts and messages to the robots in range."""
        ...

    def advance(self) -> Step:
        """Carry the commands out and advance time (to the next event, or one tick)."""
        ...

    def progress(self) -> Progress:
        ...

    def health(self) -> Iterator[Quantity]:
        """Every position, mass, command and state value the run depends on."""
        ...

    def fail_robot(self, robot: str, at: float) -> None:
        """Robot `robot` fails at time `at` (s): it stops, says nothing more, and loses what
        it holds (Sec. IV-A). Only the world knows; its neighbours find out themselves."""
        ...

    def finish(self, reason: str | None):
        """The result (summary, events, trace, ...) of a run that ended with `reason`."""
        ...

