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
    initial_deviation: float | None  # max_i |D_i - mean D| in mass units, at the start
    max_deviation: float | None  # ... its largest at a hand-over (None: no hand-over)
    mean_part_weight: float  # a part's mean weight in phi_t: mass units per part
    max_count_deviation: float | None  # the same balance in parts counted, at hand-overs


def shared_summary(facts: BuildFacts, completed: bool, reason: str | None) -> dict:
    """summary.json's keys common to both worlds (a run that did not complete always has a
    reason). The demand balance is in mass units (D_i, Sec. II-B), in parts as the
    Theorems count them (mass over the mean part weight), and in parts counted."""
    f = facts
    masses = f.coverage.final_masses if f.coverage.masses.size else np.full(1, np.nan)
    initial = float(f.initial_deviation or 0.0)
    worst = float(initial if f.max_deviation is None else f.max_deviation)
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
        "max_demand_deviation": worst,
        "mean_part_weight": f.mean_part_weight,
        "max_demand_deviation_parts": worst / f.mean_part_weight,
        "max_demand_deviation_part_counts": float(f.max_count_deviation or 0.0),
    }


def reconfiguration_summary(rb, ledger, alpha: float, switch_at: float | None = None) -> dict:
    """summary.json's `reconfiguration`: what became what, and what was done with the parts
    (`PartLedger.reuse`), in either world."""
    return {"from": rb.source.name, "to": rb.target.name, "alpha": alpha,
            **({} if switch_at is None else {
                "switch_at": switch_at, "standing_at_switch": len(rb.start)}),
            "slots": rb.counts(), "work_required": ledger.work_total(),
            "work_done": ledger.work_done(), **ledger.reuse()}
