"""A physics build's settings: the team, the policy, its time limits and its parameters."""

from __future__ import annotations

from dataclasses import dataclass, field

from trussim.controllers.deliverer import POLICIES
from trussim.envs.failures import Failure, check_failures
from trussim.envs.physics.params import PhysicsParams
from trussim.errors import ConfigError


@dataclass(frozen=True)
class PhysicsConfig:
    assemblers: int = 4
    deliverers: int = 4
    policy: str = "local-max"
    order: str = "auto"  # "grounded" (what auto means here) or "connected" (in order)
    #: metres: more than the kinematic world's 6, because the depot lies 4.6 to 9 m from the
    #: a-bridge-3d and a deliverer there chooses what to fetch from what the assemblers
    #: around its next target say they can place (it falls back to its memory and to the
    #: stock otherwise: fetches no one takes, taken back)
    comm_range: float = 10.0
    max_time: float = 3600.0  # s of simulated time
    stall_time: float = 240.0  # s without a pick-up, hand-over or placement: a fault
    settle_time: float = 10.0  # s simulated after the last placement: the structure must stand
    record_rate: float = 10.0  # Hz of states.npz
    coverage_steps: int = 3000
    max_retries: int = 3
    params: PhysicsParams = field(default_factory=PhysicsParams)
    #: robots that fail, and when (s of simulated time: see envs.failures)
    failures: tuple[Failure, ...] = ()
    fail_random: int = 0  # this many assemblers more fail at random times (envs.failures)
    spares: int = 0  # extra parts of each type in the depot
    #: a reconfiguration's weight of the parts to take out against those to put in (Eq. 16)
    alpha: float = 1.0

    def __post_init__(self) -> None:
        if self.assemblers < 1 or self.deliverers < 1:
            raise ConfigError("the physics world needs at least one assembler and one "
                              f"deliverer, got {self.assemblers} + {self.deliverers}")
        if self.policy not in POLICIES:
            raise ConfigError(f"unknown policy {self.policy!r}; choose one of "
                              f"{', '.join(POLICIES)}")
        if self.spares < 0:
            raise ConfigError(f"spares must be >= 0, got {self.spares}")
        for name in ("max_time", "stall_time", "record_rate", "comm_range", "alpha"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be positive, got {getattr(self, name)}")
        if self.settle_time < 0:
            raise ConfigError(f"settle_time must be >= 0, got {self.settle_time}")
        if self.order not in ("auto", "grounded", "connected"):
            raise ConfigError(f"the physics world builds from the ground up only (a part is "
                              f"welded to the parts already built), got order {self.order!r}; "
                              "choose auto, grounded or connected")
        if not isinstance(self.params, PhysicsParams):
            raise ConfigError(f"params must be a PhysicsParams, got {type(self.params).__name__}")
        object.__setattr__(self, "failures", check_failures(
            list(self.failures), self.assemblers, self.deliverers, self.max_time,
            self.fail_random))
