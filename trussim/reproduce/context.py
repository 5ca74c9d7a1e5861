"""What every figure's reproduction is given: where to write, how many runs, which world."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Context:
    out: Path  # the report's folder; each figure writes into out/<fig>/
    runs: int  # seeds per configuration
    world: str  # "kinematic" or "physics"
    workers: int  # processes
    machine: str  # the machine line the report quotes

    def figure_folder(self, fig: str) -> Path:
        folder = self.out / fig
        folder.mkdir(parents=True, exist_ok=True)
        return folder
