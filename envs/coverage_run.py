"""Runs the coverage phase for a team of point robots: the world side of Algorithm 1, line 2.

Each tick has the two rounds a real team would have: every robot computes its region and
mass from the positions it hears and broadcasts the mass; then every robot computes its
command from its own Observation. The runner only carries messages (within communication
range) and integrates the velocities; all decisions are the controller's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trussim.controllers.coverage import (
    CoverageObservation,
    EqualMassCoverage,
    Heard,
    cost,
)
from trussim.controllers.voronoi import Cell, team_cells
from trussim.errors import ConfigError
from trussim.models.density import Site

#: The team leaves the depot in a row along the front edge of Q (the low-y side, where the
#: depot is), this far apart (metres), each jittered by up to DEPLOY_JITTER; a row keeps the
#: starting Voronoi regions well shaped strips instead of thin wedges around a cluster.
DEPLOY_SPACING = 0.5
DEPLOY_JITTER = 0.1
#: Normalised masses of a partition add up to the team's size within this relative error
#: (the closed-form integrals agree to ~1e-11; overlapping regions are off by whole shares).
MASS_SUM_TOLERANCE = 1e-6


@dataclass(frozen=True)
class CoverageRun:
    """History of one coverage phase (index 0 is the initial deployment)."""

    positions: np.ndarray  # (T+1, n, dim)
    masses: np.ndarray  # (T+1, n), normalised
    cost: np.ndarray  # (T+1,)
    settled: bool
    dt: float
    reason: str | None = None  # why it did not settle (None when it did)

    @property
    def steps(self) -> int:
        return int(self.cost.size - 1)

    @property
    def duration(self) -> float:
        return self.steps * self.dt

    @property
    def final_positions(self) -> np.ndarray:
        return self.positions[-1]

    @property
    def final_masses(self) -> np.ndarray:
        return self.masses[-1]


def within_range(positions: np.ndarray, comm_range: float) -> list[np.ndarray]:
    """For each robot, the ids of the others it hears (sorted)."""
    d = np.linalg.norm(positions[:, None, :] - positions[None, :, :], axis=-1)
    np.fill_diagonal(d, np.inf)
    return [np.flatnonzero(row <= comm_range) for row in d]


def initial_deployment(site: Site, depot: np.ndarray, n: int, rng: np.random.Generator,
                       spacing: float = DEPLOY_SPACING, jitter: float = DEPLOY_JITTER
                       ) -> np.ndarray:
    """n robots in rows along the front (low-y) edge of Q, centred on the depot's x.

    Rows fill outward from the depot; when a row would leave Q the next row starts behind it.
    A depot beside Q (off its x range) puts the row at Q's nearest end, still spaced: clipping
    every robot onto the boundary would stack them, and robots that hold no mass do not move.
    """
    depot = np.asarray(depot, dtype=float)
    width = float(site.upper[0] - site.lower[0])
    per_row = max(1, int(width // spacing))
    out = np.empty((n, site.dim))
    for i in range(n):
        row, k = divmod(i, per_row)
        count = min(per_row, n - row * per_row)
        half = 0.5 * (count - 1) * spacing + jitter
        centre = float(np.clip(depot[0], site.lower[0] + half, site.upper[0] - half))
        x = centre + (k - 0.5 * (count - 1)) * spacing
        y = depot[1] + (row + 1) * spacing
        p = depot.copy()
        p[0], p[1] = x, y
        p[:2] += rng.uniform(-jitter, jitter, 2)
        out[i] = site.clip(p)
    return out


def coverage_round(controller: EqualMassCoverage, positions: np.ndarray, comm_range: float
                   ) -> tuple[list[Cell], np.ndarray, list[CoverageObservation]]:
    """Round one: each robot's region and normalised mass; the observations for round two."""
    heard_ids = within_range(positions, comm_range)
    # each robot's region from the positions it hears; computed as one batch for speed, and
    # bit-identical to each robot computing its own (controller.region)
    cells = team_cells(controller.density, positions, heard_ids)
    masses = np.array([controller.mass(c) for c in cells])
    observations = [
        CoverageObservation(i, positions[i],
                            tuple(Heard(int(j), positions[j], float(masses[j])) for j in ids))
        for i, ids in enumerate(heard_ids)
    ]
    return cells, masses, observations


def run_coverage(controller: EqualMassCoverage, initial: np.ndarray, *, comm_range: float,
                 max_steps: int = 3000) -> CoverageRun:
    """Move the robots by Eq. 7 until every robot reports itself settled (or max_steps)."""
    if max_steps < 0:
        raise ConfigError(f"coverage needs max_steps >= 0, got {max_steps}")
    dt = controller.params.dt
    site = controller.density.site
    positions = np.array(initial, dtype=float)
    history_p = [positions.copy()]
    cells, masses, observations = coverage_round(controller, positions, comm_range)
    history_m = [masses]
    settled = False
    for _ in range(max_steps):
        commands = [controller.command(obs, cell) for obs, cell in
                    zip(observations, cells, strict=True)]
        if all(c.settled for c in commands):
            settled = True  # every robot says so; whether it is a partition is checked below
            break
        velocity = np.array([c.velocity for c in commands])
        positions = site.clip(positions + dt * velocity)
        cells, masses, observations = coverage_round(controller, positions, comm_range)
        history_p.append(positions.copy())
        history_m.append(masses)
    masses_arr = np.array(history_m)
    reason = _unsettled_reason(masses_arr[-1], comm_range) if settled else \
        f"max_steps: {max_steps} ticks without every robot settled"
    return CoverageRun(np.array(history_p), masses_arr,
                       np.array([cost(m) for m in masses_arr]), reason is None, dt, reason)


def _unsettled_reason(masses: np.ndarray, comm_range: float) -> str | None:
    """Why robots that each report themselves settled do not form a partition, or None.

    Each robot judges its share from the masses it hears; robots that hear no one each take
    the whole site (4.0 each for 4 robots), so equal local shares are no proof. The regions
    partition Q exactly when the normalised masses add up to the team's size.
    """
    n = len(masses)
    total = float(np.sum(masses))
    if abs(total - n) <= MASS_SUM_TOLERANCE * n:
        return None
    return (f"not a partition: the region masses add up to {total:.4g}, not the team's {n} "
            f"(robots that hear no one within --comm-range {comm_range:g} m each claim the "
            "site they see; raise --comm-range)")
