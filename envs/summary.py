"""What both worlds report the same way: the events of a run and the summary keys they
share. One place, so that a key or an event field means the same in both worlds."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from trussim.envs.coverage_run import CoverageRun
from trussim.envs.ledger import PartLedger


@dataclass
class EventLog:
    """events.jsonl as it grows: one dict per event, its time rounded to `digits` (the
    kinematic world's event times are exact sums, the physics world's a tick count)."""

    digits: int
    events: list[dict] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)

    def add(self, t: float, kind: str, **info) -> None:
        self.events.append({"t": round(t, self.digits), "event": kind, **info})
        self.counts[kind] = self.counts.get(kind, 0) + 1

    def count(self, kind: str) -> int:
        return self.counts.get(kind, 0)


@dataclass(frozen=True)
class BuildFacts:
    """The inputs of the summary keys both worlds write."""

    world: str
    structure: str
    policy: str
    order: str
    assemblers: int
    deliverers: int
    construction_time: float  # already rounded as the world reports it
    coverage: CoverageRun
    final_cost: float
    ledger: PartLedger
    deliveries: int
    travel: np.ndarray  # metres driven by each deliverer
    initial_deviation: float | None
    max_deviation: float | None  # None: no hand-over, the initial deviation stands


def shared_summary(facts: BuildFacts, completed: bool, reason: str | None) -> dict:
    """summary.json's keys common to both worlds (a run that did not complete always has a
    reason)."""
    f = facts
    masses = f.coverage.final_masses
    initial = float(f.initial_deviation or 0.0)
    return {
        "completed": completed,
        **({} if completed else {"reason": reason or "unfinished"}),
        "structure": f.structure,
        "world": f.world,
        "policy": f.policy,
        "order": f.order,
        "assemblers": f.assemblers,
        "deliverers": f.deliverers,
        "construction_time": f.construction_time,
        "coverage_time": round(f.coverage.duration, 9),
        "coverage_steps": f.coverage.steps,
        "final_cost": float(f.final_cost),
        "relative_spread": float(np.ptp(masses) / masses.mean()),
        "parts_required": f.ledger.total,
        "parts_placed": f.ledger.placed_count(),
        "parts_lost": f.ledger.lost_count(),
        "deliveries": f.deliveries,
        "mean_delivery_travel": float(np.mean(f.travel)),
        "initial_demand_deviation": initial,
        "max_demand_deviation": float(initial if f.max_deviation is None else f.max_deviation),
    }
