"""The robots' bodies as the skills see them: per-robot state, one dataclass per kind.

What a robot knows of itself lives here; what it holds or carries is the ledger's (one
place for that fact). A procedure (a physical action in progress) belongs to the skill that
runs it; a body only points at the one it is doing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from trussim.controllers.navigation import wrap
from trussim.models.scene import RobotIndex


class Goal(Enum):
    """What a navigation pose is for (the first element of its key)."""

    SLOT = "slot"  # an assembler's place to stand for a slot
    RESTAND = "restand"  # ... another place, after one did not work
    HOLD = "hold"  # an assembler waiting where it is
    CENTRE = "centre"  # an assembler following its virtual centre (the first coverage)
    DEPOT = "depot"  # a deliverer's waiting place at the depot
    POINT = "point"  # a deliverer's sampled target t
    MEET = "meet"  # a deliverer's place beside an assembler
    STAGING = "staging"  # in front of a dispenser ...
    LINE_UP = "line-up"  # ... squarely in front of it ...
    DOCK = "dock"  # ... in the dock ...
    BACK = "back"  # ... and backing out of it


@dataclass
class Nav:
    """A base's navigation: the goal it serves (`key`), its pose and the path there."""

    key: tuple | None = None
    pose: np.ndarray | None = None  # (x, y, yaw or nan)
    path: list = field(default_factory=list)
    precise: bool = False  # dock-style final approach: slow, tight
    tol: float = 0.0  # arrival tolerances
    yaw_tol: float = 0.0

    def done(self, base: np.ndarray) -> bool:
        if self.pose is None:
            return True
        if math.hypot(base[0] - self.pose[0], base[1] - self.pose[1]) > self.tol:
            return False
        return math.isnan(self.pose[2]) or abs(wrap(base[2] - self.pose[2])) < self.yaw_tol

    @property
    def goal(self) -> Goal | None:
        return None if self.key is None else self.key[0]


@dataclass
class Stuck:
    """Progress watch of a base: since when it has not moved, from where, steps aside."""

    since: float
    at: np.ndarray
    side_steps: int = 0

    def reset(self, t: float, xy: np.ndarray) -> None:
        self.since, self.at = t, xy.copy()


@dataclass
class Body:
    """What every robot's skills keep about it."""

    robot: RobotIndex
    k: int  # index among all robots, assemblers first
    hold: np.ndarray  # where it stays when it has no navigation goal
    stuck: Stuck
    nav: Nav = field(default_factory=Nav)
    procedure: object | None = None  # the skill's procedure it is doing
    goal: np.ndarray | None = None  # its agent's last goal point

    @property
    def index(self) -> int:
        return self.robot.index

    @property
    def claim(self) -> np.ndarray | None:
        """The place it announces it is going to, or stands on (its navigation pose): what
        robots in earshot hear of where it will be. Its reasons (slot, procedure) stay its
        own."""
        return None if self.nav.pose is None else self.nav.pose[:2]

    @property
    def name(self) -> str:
        return f"{self.robot.kind}{self.robot.index}"


@dataclass
class ArmState:
    """An assembler's arm: the goal joint targets and the rate-limited command toward them."""

    home: np.ndarray
    goal: np.ndarray
    command: np.ndarray
    done_at: float | None = 0.0  # when the command reached its goal


@dataclass
class AssemblerBody(Body):
    arm: ArmState | None = None
    weld: int = -1  # the hand's weld
    goal_slot: int | None = None  # the slot an approach goal is for
    received_from: int | None = None  # news for its agent's next observation ...
    placed_slot: int | None = None
    gave_up_slot: int | None = None  # the slot its placement gave up on
    removed_slot: int | None = None  # (a reconfiguration) the slot it took a part out of
    given_to: int | None = None  # ... the deliverer it put that part on
    inbox: list = field(default_factory=list)
    face: float | None = None  # a yaw it turns to for a grasp
    approach_skip: int = 0  # places to pass over: the first ones were blocked
    #: per slot, the places to stand its placements have already given up from: a slot
    #: tried again is tried from the next ones
    tried_from: dict[int, int] = field(default_factory=dict)
    hold_rev: int = 0  # bumped whenever its holding pose changes

    def hold_here(self, base: np.ndarray) -> None:
        """Where it stands now is where it stays without a goal (a stale holding pose, once
        driven to straight from a place to stand, took it into the structure)."""
        self.hold = np.asarray(base, dtype=float).copy()
        self.hold_rev += 1


@dataclass
class DelivererBody(Body):
    weld: int = -1  # the cradle's weld
