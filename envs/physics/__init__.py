"""The physics world (MuJoCo): see docs/physics-world.md for which module does what."""

from trussim.envs.physics.config import PhysicsConfig
from trussim.envs.physics.params import PhysicsParams, top_part_speed
from trussim.envs.physics.result import PhysicsResult
from trussim.envs.physics.world import PhysicsWorld

__all__ = ["PhysicsConfig", "PhysicsParams", "PhysicsResult", "PhysicsWorld", "top_part_speed"]
