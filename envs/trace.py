"""trace.npz: what both worlds record about the algorithm per frame (robots, states, masses,
demand, parts; the coverage phase), and the balance metric. This module owns the format:
its writer and its reader."""

from __future__ import annotations

import numpy as np

from trussim.controllers.messages import ASSEMBLER_CODES, DELIVERER_CODES
from trussim.envs.ledger import PartLedger
from trussim.envs.npzfile import write_npz
from trussim.errors import ConfigError


def _told(agent):
    """What an assembler last broadcast (one that has not spoken yet says it now)."""
    return agent.told if agent.told is not None else agent.broadcast(agent.centre)


def demand_deviation(assemblers) -> float:
    """max_i |D_i - mean D| over the assemblers, all part types together, in mass units."""
    totals = np.array([_told(a).total_demand for a in assemblers], dtype=float)
    return float(np.abs(totals - totals.mean()).max())


def count_deviation(assemblers) -> float:
    """max_i |parts still wanted by i - mean| over the assemblers, in parts counted."""
    counts = np.array([sum(_told(a).demand_parts) for a in assemblers], dtype=float)
    return float(np.abs(counts - counts.mean()).max())


def team_masses(assemblers, total_mass: float, quiet=frozenset()) -> np.ndarray:
    """Each region's mass over an equal share of the team as it is now, the silent left out
    (the world's view: each robot's own `mass` is over the team it knows)."""
    n = len(assemblers) - len(quiet)
    raw = np.array([a.cover.cell.mass if a.cover.cell is not None else 0.0
                    for a in assemblers])
    return raw * n / total_mass


def algorithm_row(t: float, positions: np.ndarray, assemblers, deliverers,
                  centres: np.ndarray, masses: np.ndarray, H: float, ledger: PartLedger
                  ) -> dict:
    """One trace.npz frame: robots (assemblers first), states, masses, demand, parts."""
    told = [_told(a) for a in assemblers]
    demand = np.array([b.demand for b in told], dtype=float)
    parts = np.array([b.demand_parts for b in told], dtype=int)
    return {
        "t": t,
        "positions": positions,
        "states": np.array([ASSEMBLER_CODES[a.state] for a in assemblers]
                           + [DELIVERER_CODES[x.state] for x in deliverers]),
        "masses": masses,
        "demand": demand.sum(axis=1),
        "demand_by_type": demand,
        "demand_parts": parts.sum(axis=1),
        # (a reconfiguration's Delta M^d; a build from nothing has none to store)
        **({"removal_demand": np.array([b.removal_demand for b in told], dtype=float)}
           if assemblers and assemblers[0].rules.rebuilding else {}),
        "H": H,
        "centres": centres,
        "part_status": ledger.status.copy(),
        "slot_placed": ledger.slot_placed.copy(),
    }


def trace_arrays(rows: list[dict], coverage) -> dict[str, np.ndarray]:
    """trace.npz's arrays: the frames stacked, then the coverage phase."""
    trace = {k: np.array([r[k] for r in rows]) for k in rows[0]} if rows else {}
    trace["coverage_positions"] = coverage.positions
    trace["coverage_masses"] = coverage.masses
    trace["coverage_cost"] = coverage.cost
    return trace


def write_trace(arrays: dict[str, np.ndarray], path) -> None:
    """trace.npz, compressed, in a fixed entry order (equal runs, equal bytes)."""
    write_npz(path, {k: arrays[k] for k in sorted(arrays)})


KEYS = ("t", "positions", "states", "centres", "part_status", "slot_placed", "demand",
        "masses", "H", "demand_parts", "depot", "coverage_positions", "coverage_masses",
        "coverage_cost", "removal_demand")
"""What readers use (a trace may hold more: ``demand_by_type``)."""
PER_FRAME = ("positions", "states", "centres", "part_status", "slot_placed", "demand", "masses",
             "H", "demand_parts", "removal_demand")


def read_trace(path) -> dict[str, np.ndarray]:
    """The arrays of KEYS that the file has, read now and checked: one ConfigError naming the
    file for a truncated or corrupt one, or rows that disagree with ``t``."""
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: np.asarray(z[k]) for k in z.files if k in KEYS}
    except Exception as exc:  # zipfile, CRC and OS errors all mean the same here
        raise ConfigError(f"{path}: not a readable .npz file ({type(exc).__name__}: {exc})"
                          ) from None
    for key in ("t", "positions", "states"):
        if key not in arrays:
            raise ConfigError(f"{path}: missing array '{key}'")
    t = arrays["t"]
    if t.ndim != 1 or len(t) == 0 or not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        raise ConfigError(f"{path}: 't' must be a non-empty, finite, non-decreasing 1-D array")
    for key in PER_FRAME:
        if key in arrays and arrays[key].shape[:1] != t.shape:
            raise ConfigError(f"{path}: '{key}' has {arrays[key].shape[0]} rows, 't' {len(t)}")
    return arrays
