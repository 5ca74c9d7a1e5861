"""The parts as bodies: ledger part ids to MuJoCo bodies, geoms and poses."""

from __future__ import annotations

import mujoco
import numpy as np

from trussim.models.parts import Pose
from trussim.models.scene import Scene


class PartBodies:
    """Part k of the ledger is the part made for slot k at reset (interchangeable by type)."""

    def __init__(self, scene: Scene, data: mujoco.MjData):
        self.data = data
        #: part k's key: its slot's for k < slots, then the spares' (models.parts.SPARE_KEY)
        self.slot_keys = list(scene.parts)
        made = [scene.parts[key] for key in self.slot_keys]
        self.bodies = np.array([p.body_id for p in made])
        self.geoms = [p.geom_id for p in made]
        self.own_welds = [p.weld_id for p in made]

    def body(self, part: int) -> int:
        return int(self.bodies[part])

    def pose(self, part: int) -> Pose:
        return Pose.of_body(self.data, int(self.bodies[part]))

    def positions(self) -> np.ndarray:
        """Every part's position now, (parts, 3)."""
        return self.data.xpos[self.bodies]
