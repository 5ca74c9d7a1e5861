"""Runs the coverage phase for a team of point robots: the world side of Algorithm 1, line 2.

Each robot runs its own `VirtualCentre`, as an assembler does inside a build; the runner only
carries broadcasts (within communication range) in synchronous rounds at each tick, until
no broadcast changes. `coverage_round` is one tick's regions and commands for a whole team
at once (benchmarks and gradient tests).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from trussim.controllers.coverage import (
    CoverageObservation,
    EqualMassCoverage,
    Heard,
    cost,
)
from trussim.controllers.virtual_centre import Roster, VirtualCentre
from trussim.controllers.voronoi import Cell, team_cells
from trussim.errors import ConfigError, InternalError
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
    end: float | None = None  # when it ended, if not after `steps` ticks of dt

    @property
    def steps(self) -> int:
        return int(self.cost.size - 1)

    @property
    def duration(self) -> float:
        return self.steps * self.dt if self.end is None else self.end

    @property
    def final_positions(self) -> np.ndarray:
        return self.positions[-1]

    @property
    def final_masses(self) -> np.ndarray:
        return self.masses[-1]

    @property
    def final_cost(self) -> float:
        """H when the phase ended (NaN for a phase without a single tick)."""
        return float(self.cost[-1]) if self.cost.size else float("nan")


@dataclass
class FirstCoverage:
    """A build's first coverage (Algorithm 1, line 2), recorded tick by tick until every
    assembler has left IDLE: what a CoverageRun of the coverage phase alone would hold."""

    dt: float
    positions: list[np.ndarray] = field(default_factory=list)
    masses: list[np.ndarray] = field(default_factory=list)
    end: float | None = None  # when the last assembler left IDLE
    wall: float = 0.0  # s of wall clock until then

    @property
    def done(self) -> bool:
        return self.end is not None

    def record(self, centres: np.ndarray, masses: np.ndarray) -> None:
        self.positions.append(np.array(centres, dtype=float))
        self.masses.append(np.array(masses, dtype=float))

    def run(self, reason: str | None = None) -> CoverageRun:
        masses = np.array(self.masses)
        return CoverageRun(np.array(self.positions), masses,
                           np.array([cost(m) for m in masses]), self.done and reason is None,
                           self.dt, reason if self.done else "the first coverage did not end",
                           self.end)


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


@dataclass(frozen=True)
class CentreNews:
    """A point robot's coverage broadcast (it stands at its virtual centre)."""

    id: int
    centre: np.ndarray
    position: np.ndarray
    mass: float
    team: frozenset[int]
    gone: frozenset[int]
    settled: bool
    resting: bool = False
    said_at: float = 0.0

    def same_as(self, other: CentreNews) -> bool:
        return (self.centre.tobytes() == other.centre.tobytes() and self.mass == other.mass
                and self.team == other.team and self.gone == other.gone
                and self.settled == other.settled and self.resting == other.resting)


#: Rounds at one instant before a coverage run gives up (a tick takes three).
MAX_ROUNDS = 50


def run_coverage(controller: EqualMassCoverage, initial: np.ndarray, *, comm_range: float,
                 max_steps: int = 3000, max_speed: float | None = None) -> CoverageRun:
    """Point robots, each running its own `VirtualCentre`, until every one is settled (or
    max_steps ticks): the coverage phase alone, as the assemblers run it inside a build."""
    if max_steps < 0:
        raise ConfigError(f"coverage needs max_steps >= 0, got {max_steps}")
    dt = controller.params.dt
    speed = controller.params.max_speed if max_speed is None else max_speed
    robots = [VirtualCentre(i, controller, p, Roster(i, comm_range, speed))
              for i, p in enumerate(np.array(initial, dtype=float))]
    n = len(robots)
    news = [CentreNews(i, r.centre.copy(), r.centre.copy(), 0.0, frozenset({i}), frozenset(),
                       False) for i, r in enumerate(robots)]
    history_p, history_m = [], []
    settled = False
    for k in range(max_steps + 1):
        news = _instant(controller, robots, news, k * dt, comm_range)
        history_p.append(np.array([r.centre for r in robots]))
        # (over the team's true size: a robot that hears no one takes its share to be Q)
        history_m.append(np.array([r.cell.mass for r in robots]) / controller.unit_mass(n))
        if all(b.resting for b in news):
            settled = True  # every robot says so; whether it is a partition is checked below
            break
    masses_arr = np.array(history_m)
    reason = unsettled_reason(masses_arr[-1], comm_range) if settled else \
        f"max_steps: {max_steps} ticks without every robot settled"
    return CoverageRun(np.array(history_p), masses_arr,
                       np.array([cost(m) for m in masses_arr]), reason is None, dt, reason)


def _instant(controller: EqualMassCoverage, robots: list[VirtualCentre],
             news: list[CentreNews], t: float, comm_range: float) -> list[CentreNews]:
    """Synchronous rounds at time t until no broadcast changes."""
    for _ in range(MAX_ROUNDS):
        centres = np.array([b.centre for b in news])
        heard = [[news[j] for j in ids] for ids in within_range(centres, comm_range)]
        for r, h in zip(robots, heard, strict=True):
            r.roster.hear(t, r.centre, h)
        heard = [[b for b in h if b.id in r.roster.team] for r, h in zip(robots, heard,
                                                                           strict=True)]
        controller.prefetch([r.observation(h) for r, h in zip(robots, heard, strict=True)])
        fresh = []
        for r, h in zip(robots, heard, strict=True):
            r.update(t, h)
            fresh.append(CentreNews(r.id, r.centre.copy(), r.centre.copy(), r.mass,
                                    r.roster.team, r.roster.gone, r.settled, r.resting, t))
        if all(a.same_as(b) for a, b in zip(fresh, news, strict=True)):
            return fresh
        news = fresh
    raise InternalError(f"coverage did not come to rest within {MAX_ROUNDS} rounds at "
                        f"t = {t:.3f} s")


def unsettled_reason(masses: np.ndarray, comm_range: float) -> str | None:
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
