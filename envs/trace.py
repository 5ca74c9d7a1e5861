"""What both worlds record about the algorithm at a frame, and the balance metric."""

from __future__ import annotations

import numpy as np

from trussim.controllers.messages import ASSEMBLER_CODES, DELIVERER_CODES
from trussim.envs.ledger import PartLedger
from trussim.envs.npzfile import write_npz


def demand_deviation(assemblers) -> float:
    """max_i |D_i - mean D| over the assemblers, all part types together, in parts."""
    totals = np.array([sum(a.demand()) for a in assemblers], dtype=float)
    return float(np.abs(totals - totals.mean()).max())


def algorithm_row(t: float, positions: np.ndarray, assemblers, deliverers,
                  centres: np.ndarray, H: float, ledger: PartLedger) -> dict:
    """One trace.npz frame: robots (assemblers first), states, masses, demand, parts."""
    demand = np.array([a.demand() for a in assemblers], dtype=int)
    return {
        "t": t,
        "positions": positions,
        "states": np.array([ASSEMBLER_CODES[a.state] for a in assemblers]
                           + [DELIVERER_CODES[x.state] for x in deliverers]),
        "masses": np.array([a.mass for a in assemblers]),
        "demand": demand.sum(axis=1),
        "demand_by_type": demand,
        "H": H,
        "centres": centres,
        "part_status": ledger.status.copy(),
        "slot_placed": ledger.slot_placed.copy(),
    }


def write_trace(arrays: dict[str, np.ndarray], path) -> None:
    """trace.npz, compressed, in a fixed entry order (equal runs, equal bytes)."""
    write_npz(path, {k: arrays[k] for k in sorted(arrays)})
