"""What happened, as it happens: events.jsonl's entries and the weld switches of states.npz.

Every event checks the ledger first (a lost or duplicated part fails at the event that did
it) and counts as progress for the stall rule.
"""

from __future__ import annotations

import mujoco

from trussim.envs.ledger import PartLedger
from trussim.envs.states import StateRecorder, Switch
from trussim.envs.summary import EventLog


class Journal:
    """The run's event log and switch log, stamped with the simulation's clock and tick."""

    def __init__(self, data: mujoco.MjData, ledger: PartLedger, recorder: StateRecorder):
        self.data = data
        self.ledger = ledger
        self.recorder = recorder
        self.log = EventLog(6)
        self.tick = 0
        self.last_progress = 0.0

    def event(self, kind: str, **info) -> None:
        self.ledger.check()
        t = float(self.data.time)
        self.last_progress = t
        self.log.add(t, kind, **info)

    def weld(self, kind: Switch, eq: int) -> None:
        self.recorder.weld(self.tick, kind, eq)

    def solidify(self, geom: int) -> None:
        self.recorder.solidify(self.tick, geom)
