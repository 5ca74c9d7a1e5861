"""Equal-mass partitioning: the decentralized coverage controller of Eqs. 4-7.

Each assembling robot i knows the target density phi_t, the team size n it has learnt from
messages (so that an equal split has mass 1), its own position and what the robots within
communication range broadcast: their positions and their masses. From the positions it
builds its own Voronoi region (`voronoi.voronoi_cell`); from the region's shared faces it
gets dM_j/dp_i for itself and each Voronoi neighbour j;
with the neighbours' broadcast masses it forms

    J_i = sum_{j in {i} u N_i} dM_j/dp_i * prod_{k in {i} u N_i, k != j} M_k        (Eq. 6)

and moves with p_i' = k J_i / (|J_i|^2 + lambda^2) (Eq. 7), capped at its top speed. J_i is
the part of -dH/dp_i that robot i can know, for H = H0 - prod_i M_i (Eq. 4) with normalised
masses, so H0 = 1 (Eq. 5).

Nothing here is numerical differentiation, and nothing reads another robot's state except
through the `Heard` records passed in.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from trussim.controllers.reveal import DensityRate
from trussim.controllers.voronoi import (
    Cell,
    cells_for,
    polygon_area,
    polygon_gaussian_mass,
    voronoi_cell,
)
from trussim.errors import ConfigError
from trussim.models.density import Density


class Heard(NamedTuple):
    """One robot's coverage broadcast: where it is and its normalised mass (a named tuple:
    a robot makes one per neighbour per round)."""

    id: int
    position: np.ndarray
    mass: float
    #: its own term of dH/dt (Eq. 14, in local-product units), as it last said: what a robot
    #: choosing its gain by Eq. 15 takes from a neighbour (0 while the density is constant)
    cost_rate: float = 0.0


@dataclass(frozen=True)
class CoverageObservation:
    """What robot `id` knows when it computes its coverage command. `density`: the density
    it partitions by, if not the controller's own (the revealed phi_t of construction in
    order), with its time derivative `rate` and `density_key`, the exact bytes both are
    made from."""

    id: int
    position: np.ndarray
    heard: tuple[Heard, ...]
    team_size: int | None = None  # as the robot has learnt it (None: the controller's own)
    density: Density | None = None
    rate: DensityRate | None = None
    density_key: bytes = b""

    @functools.cached_property
    def cell_key(self) -> tuple:
        """The inputs its region depends on, exactly (the cell memo's key)."""
        heard = self.heard
        return (self.position.tobytes(), tuple([h.id for h in heard]),
                b"".join([h.position.tobytes() for h in heard]), self.density_key)

    @functools.cached_property
    def command_key(self) -> tuple:
        """The inputs its command depends on, exactly."""
        return (*self.cell_key, tuple([h.mass for h in self.heard]), self.team_size,
                tuple([h.cost_rate for h in self.heard]) if self.rate is not None else ())


@dataclass(frozen=True)
class CoverageParams:
    """Gains of Eq. 7 and the settling rule. Defaults tuned on the built-in bridges."""

    gain: float = 2.0  # k: the local log-product falls at about this rate (1/s) far out
    lam: float = 0.1  # lambda, keeps the command finite where |J| = 0
    max_speed: float = 1.0  # m/s, the robot's top speed
    settle_speed: float = 1e-5  # m/s: below this a robot reports itself settled (stuck) ...
    #: ... or when its own and its neighbours' masses are all within this of 1 (normalised
    #: by the team size it has learnt)
    settle_imbalance: float = 0.02
    dt: float = 0.1  # s, the control period the command will be held for
    #: discrete-time safeguard: a tick moves at most this fraction of the step that would
    #: maximise the robot's linearised local product (see `local_step_limit`); 1/2 because a
    #: neighbour corrects the same shared face in the same tick. inf gives the bare Eq. 7.
    step_fraction: float = 0.5
    #: Eq. 12's feed-forward F_i for a density that changes (False: the ablation without it)
    feed_forward: bool = True

    def __post_init__(self) -> None:
        for name in ("gain", "lam", "max_speed", "settle_speed", "settle_imbalance", "dt",
                     "step_fraction"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"coverage parameter {name} must be a positive number, got "
                                  f"{value}")


@dataclass(frozen=True)
class CoverageCommand:
    """A robot's velocity and the quantities it used (kept for traces and tests)."""

    velocity: np.ndarray
    J: np.ndarray
    mass: float
    settled: bool
    #: F_i of Eq. 11 (normalised masses; 0 while the density is constant) and the robot's own
    #: term of dH/dt with the velocity it moves at, -J_i . p_i' + F_i (Eqs. 10, 14)
    feed_forward: float = 0.0
    cost_rate: float = 0.0


#: Regions and commands remembered by inputs; past this many the memo starts afresh.
MEMO_SIZE = 20_000


class EqualMassCoverage:
    """The coverage brain; one object serves every robot of a team. It remembers regions and
    commands by their exact inputs (a pure function's memo: the same inputs give the same
    bytes, so a result is the same whether computed now, earlier or by a batch)."""

    def __init__(self, density: Density, n_robots: int, params: CoverageParams | None = None):
        if n_robots < 1:
            raise ConfigError(f"need at least one assembling robot, got {n_robots}")
        self.density = density
        self.n_robots = n_robots
        self.params = params or CoverageParams()
        self._memo: dict[tuple, object] = {}
        self._total_mass = density.total_mass
        #: what worlds sharing this brain keep for one another (a kinematic world: the
        #: build as its first coverage ended, by what that coverage follows from)
        self.starts: dict[tuple, object] = {}

    def unit_mass(self, team_size: int | None = None, density: Density | None = None
                  ) -> float:
        """Mass of an equal share; dividing by it makes an equal split 1 each."""
        total = self._total_mass if density is None else density.total_mass
        return total / (team_size or self.n_robots)

    def remembered(self) -> list:
        """Every region and command it remembers (what a copy of a robot that holds one must
        share, not copy: robots tell regions apart by identity)."""
        return list(self._memo.values())

    def _remember(self, key: tuple, value):
        if len(self._memo) >= MEMO_SIZE:
            self._memo.clear()
        self._memo[key] = value
        return value

    def region(self, obs: CoverageObservation) -> Cell:
        """V_i from the robot's own position and the positions it heard."""
        key = ("cell", *obs.cell_key)
        cell = self._memo.get(key)
        if cell is not None:
            return cell
        ids = np.array([h.id for h in obs.heard], dtype=int)
        pos = (np.array([h.position for h in obs.heard], dtype=float)
               if obs.heard else np.zeros((0, self.density.dim)))
        if obs.density is None:
            return self._remember(key, voronoi_cell(self.density, obs.position, ids, pos))
        return self._remember(key, voronoi_cell(obs.density, obs.position, ids, pos,
                                                per_gaussian=True))

    def prefetch(self, observations: list[CoverageObservation]) -> None:
        """Work out the regions of many robots in one batch (for speed): each is the cell its
        robot would compute itself, bit for bit, and `region` then finds it remembered."""
        todo = [o for o in observations if ("cell", *o.cell_key) not in self._memo]
        if not todo:
            return
        requests = [(o.position, np.array([h.id for h in o.heard], dtype=int),
                     np.array([h.position for h in o.heard], dtype=float).reshape(
                         len(o.heard), self.density.dim)) for o in todo]
        for o, cell in zip(todo, cells_for(self.density, requests), strict=True):
            self._remember(("cell", *o.cell_key), cell)

    def partition_masses(self, centres: list[np.ndarray], quiet: frozenset[int],
                         density: Density, density_key: bytes) -> np.ndarray:
        """A world's measure of a partition by a density the robots each hold a view of:
        the masses of the live centres' Voronoi regions over an equal share (the silent get
        0). A region a robot computed from the same inputs comes from the memo."""
        live = [i for i in range(len(centres)) if i not in quiet]
        out = np.zeros(len(centres))
        if not live:
            return out
        unit = density.total_mass / len(live)
        for i in live:
            obs = CoverageObservation(i, centres[i], tuple(
                [Heard(j, centres[j], 0.0) for j in live if j != i]), density=density,
                density_key=density_key)
            out[i] = self.region(obs).mass / unit
        return out

    def mass(self, cell: Cell, team_size: int | None = None, density: Density | None = None
             ) -> float:
        """Normalised mass M_Vi (1 = an equal share)."""
        return cell.mass / self.unit_mass(team_size, density)

    def command(self, obs: CoverageObservation, cell: Cell | None = None) -> CoverageCommand:
        """Eq. 7 from the robot's own region and its Voronoi neighbours' broadcast masses."""
        key = ("command", *obs.command_key)
        known = self._memo.get(key)
        if known is not None:
            return known
        return self._remember(key, self._command(obs, cell or self.region(obs)))

    def _command(self, obs: CoverageObservation, cell: Cell) -> CoverageCommand:
        heard_mass = {h.id: h.mass for h in obs.heard}
        unit = self.unit_mass(obs.team_size, obs.density)
        own = cell.mass / unit
        masses = np.array([own] + [heard_mass[j] for j in cell.neighbours])
        grads = np.concatenate([cell.mass_gradient_self()[None, :] if cell.neighbours
                                else np.zeros((1, self.density.dim)),
                                -cell.face_integrals]) / unit
        # prod_{k != j} M_k for every j, without dividing (a mass may be zero)
        before = np.concatenate([[1.0], np.cumprod(masses)[:-1]])
        after = np.concatenate([np.cumprod(masses[::-1])[-2::-1], [1.0]])
        J = (before * after) @ grads
        p = self.params
        # Eq. 7 with the per-robot gain k_i = k P_i and regulariser lambda_i = lambda P_i, where
        # P_i is the local product of masses: the same direction J_i (so dH/dt <= 0 still), but
        # a speed that does not vanish when the robot and its neighbours all hold little mass,
        # as they do right after deployment beside the depot.
        local = float(np.prod(masses))
        if obs.rate is None:
            scale = J @ J + (p.lam * local) ** 2
            velocity = p.gain * local * J / scale if scale > 0.0 else self._into_site(obs)
            feed_forward = 0.0
        else:
            velocity, feed_forward = self._tracking(obs, cell, masses, J, local, unit)
        speed = math.sqrt(velocity @ velocity)  # (np.linalg.norm's own arithmetic)
        if speed > p.max_speed:
            velocity *= p.max_speed / speed
        # Eq. 7 holds in continuous time; held for a tick it can overshoot where the masses
        # are very sensitive to p_i, so the step is capped by a line search on the robot's own
        # linearised local product (all local quantities, direction unchanged).
        speed = math.sqrt(velocity @ velocity)
        if speed > 0.0 and math.isfinite(p.step_fraction):
            limit = p.step_fraction * local_step_limit(masses, grads @ (velocity / speed))
            if speed * p.dt > limit:
                velocity *= limit / (speed * p.dt)
                speed = limit / p.dt
        imbalance = float(np.abs(masses - 1.0).max())
        # (a density that changes is never settled: the partition must follow it)
        settled = obs.rate is None and (speed < p.settle_speed
                                        or imbalance < p.settle_imbalance)
        return CoverageCommand(velocity, J, own, settled, feed_forward,
                               feed_forward - float(J @ velocity))

    def _into_site(self, obs: CoverageObservation) -> np.ndarray:
        """A robot whose region is empty (it stands outside Q, beyond robots nearer to every
        point of it) has no gradient: Eq. 7 is 0/0. It drives straight towards Q, at top
        speed, until it holds a region (its own position and Q are all it needs)."""
        site = self.density.site
        gap = np.clip(obs.position, site.lower, site.upper) - obs.position
        far = math.sqrt(gap @ gap)
        return gap * (self.params.max_speed / far) if far > 0.0 else np.zeros_like(gap)

    def _tracking(self, obs: CoverageObservation, cell: Cell, masses: np.ndarray,
                  J: np.ndarray, local: float, unit: float) -> tuple[np.ndarray, float]:
        """Eq. 12 for a density that changes: p_i' = J_i (k_i + F_i) / (|J_i|^2 + lambda_i^2),
        with F_i of Eq. 11 and the gain k_i chosen by Eq. 15. Returns p_i' and F_i.

        Sign: with F_i = -prod_{N_i} M_j dM_i/dt (Eq. 11), robot i's term of dH/dt (Eq. 10,
        over the product of the masses outside its neighbourhood) is -J_i . p_i' + F_i, which
        this velocity makes (-k_i |J_i|^2 + lambda_i^2 F_i) / (|J_i|^2 + lambda_i^2) (the form
        of Eq. 14; Eq. 12 as printed, with k - F_i, would add the density's term twice). The
        masses are normalised by the revealed total, so dM_i/dt counts the share growing too.
        """
        p = self.params
        rate = obs.rate
        n = obs.team_size or self.n_robots
        inflow = 0.0
        if cell.polygon is not None and len(cell.polygon) >= 3:
            inflow = _inflow(cell, obs.density, rate)
        own = masses[0]
        dm_dt = (inflow - own * rate.total / n) / unit
        feed_forward = -float(np.prod(masses[1:])) * dm_dt if p.feed_forward else 0.0
        jj = float(J @ J)
        lam2 = (p.lam * local) ** 2
        gain = p.gain * local
        if jj > 0.0 and p.feed_forward:
            # Eq. 15: its own term plus what its Voronoi neighbours last said of theirs is not
            # positive (the masses beyond the neighbourhood, unknown to it, taken as equal)
            said = {h.id: h.cost_rate for h in obs.heard}
            others = sum(said.get(j, 0.0) for j in cell.neighbours)
            gain = max(gain, (lam2 * feed_forward + others * (jj + lam2)) / jj)
        if jj + lam2 == 0.0:
            return self._into_site(obs), feed_forward
        return J * (gain + feed_forward) / (jj + lam2), feed_forward


def _inflow(cell: Cell, density: Density, rate: DensityRate) -> float:
    """The integral over the region of d phi_t / dt, in closed form: a Gaussian being brought
    in contributes its revealed mass in the region times its rate over its revealed weight
    (the same Gaussian), one not yet begun its whole weight's content, times its rate."""
    rising = rate.weights > 0.0
    shown = rising & (density.weights > 0.0)
    flow = float(cell.gaussian_mass[shown] @ (rate.weights[shown] / density.weights[shown]))
    unseen = np.flatnonzero(rising & ~shown)
    if unseen.size:
        flow += polygon_gaussian_mass(cell.polygon, density.centres[unseen],
                                      rate.weights[unseen], density.sigma)
    return flow + rate.floor * polygon_area(cell.polygon)


def local_step_limit(masses: np.ndarray, slopes: np.ndarray) -> float:
    """The step s > 0 maximising prod_k (M_k + s g_k): the root of sum_k g_k / (M_k + s g_k).

    `slopes` are g_k = dM_k/ds along the chosen direction. The sum falls monotonically in s,
    so bisection safeguarded Newton finds the root; without a falling mass it is inf.
    """
    m = [float(x) for x in masses]
    g = [float(x) for x in slopes]
    falling = [-mk / gk for mk, gk in zip(m, g, strict=True) if gk < 0.0]
    if not falling:
        return float("inf")
    lo, hi = 0.0, min(falling)
    s = 0.5 * hi
    for _ in range(60):
        terms = [gk / (mk + s * gk) for mk, gk in zip(m, g, strict=True)]
        f = sum(terms)
        if abs(f) < 1e-14:  # s is the root: judged before it is replaced by the next step
            break
        if f > 0.0:
            lo = s
        else:
            hi = s
        df = -sum(t * t for t in terms)
        nxt = s - f / df if df < 0.0 else 0.5 * (lo + hi)
        s = nxt if lo < nxt < hi else 0.5 * (lo + hi)
        if hi - lo < 1e-12 * (hi + lo):
            break
    return s


def cost(masses: np.ndarray) -> float:
    """H = H0 - prod M_i with normalised masses, so H0 = 1 and a perfect split gives 0."""
    return float(1.0 - np.prod(masses))


def relative_spread(masses: np.ndarray) -> float:
    m = np.asarray(masses, dtype=float)
    return float((m.max() - m.min()) / m.mean())
