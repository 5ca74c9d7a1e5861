"""The target density phi_t of the paper's Eq. 1, as a Gaussian mixture over a box site Q.

phi_t(q) = floor + sum_k w_k * N(q; c_k, sigma^2 I)

with one isotropic Gaussian per connector node (weight beta_connector * degree, "proportional
to the number of possible truss connections at the point") and one per link midpoint (weight
beta_u of the link's type). Each Gaussian integrates to its weight over R^N, so with the
default margin almost all of it lies inside Q. The small constant `floor` keeps every region
of Q at non-zero mass, so a robot far from the structure still has a gradient to follow.

A mixture of Gaussians is chosen because its integral over a convex polygon has a closed form
(Owen's T function), which makes region masses exact and smooth in the robot positions.

3D structures are projected along z for ground robots (dim = 2); dim = 3 keeps z for
free-flying robots (the paper allows N = 3).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr

from trussim.errors import ConfigError

#: Default Gaussian width, as a fraction of the shortest nominal link length.
SIGMA_PER_LINK = 0.3
#: Default floor: this fraction of the mean density of the Gaussians over Q.
FLOOR_FRACTION = 0.02
#: Default margin of Q around the structure, as a multiple of the longest nominal link.
MARGIN_PER_LINK = 1.0


@dataclass(frozen=True)
class Site:
    """The bounded box Q in which the robots work (dim 2: x-y, dim 3: x-y-z)."""

    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        lo = np.asarray(self.lower, dtype=float)
        hi = np.asarray(self.upper, dtype=float)
        if lo.shape != hi.shape or lo.ndim != 1 or lo.size not in (2, 3):
            raise ConfigError(f"site bounds must be two vectors of length 2 or 3, got {lo}, {hi}")
        if not np.all(hi > lo):
            raise ConfigError(f"site upper bound {hi} must exceed lower bound {lo}")
        lo.flags.writeable = False
        hi.flags.writeable = False
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    @property
    def dim(self) -> int:
        return int(self.lower.size)

    @property
    def volume(self) -> float:
        return float(np.prod(self.upper - self.lower))

    def contains(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    def clip(self, q: np.ndarray) -> np.ndarray:
        return np.clip(q, self.lower, self.upper)


@dataclass(frozen=True, eq=False)
class Density:
    """A Gaussian mixture plus a constant floor, restricted to the site Q."""

    centres: np.ndarray  # (G, dim)
    weights: np.ndarray  # (G,)
    sigma: float
    floor: float  # density per unit area (dim 2) or volume (dim 3)
    site: Site

    def __post_init__(self) -> None:
        c = np.asarray(self.centres, dtype=float).reshape(-1, self.site.dim)
        w = np.asarray(self.weights, dtype=float).reshape(-1)
        if c.shape[0] != w.shape[0]:
            raise ConfigError(f"{c.shape[0]} centres but {w.shape[0]} weights")
        if not (np.isfinite(c).all() and np.isfinite(w).all()) or (w < 0).any():
            raise ConfigError("density centres and weights must be finite, weights >= 0")
        if not self.sigma > 0 or not self.floor >= 0:
            raise ConfigError(f"sigma must be > 0 and floor >= 0, got {self.sigma}, {self.floor}")
        c.flags.writeable = False
        w.flags.writeable = False
        object.__setattr__(self, "centres", c)
        object.__setattr__(self, "weights", w)

    @property
    def dim(self) -> int:
        return self.site.dim

    @functools.cached_property
    def total_mass(self) -> float:
        """Integral of phi_t over Q, in closed form (a box is a product of 1D intervals)."""
        hi = ndtr((self.site.upper - self.centres) / self.sigma)
        lo = ndtr((self.site.lower - self.centres) / self.sigma)
        return float(np.prod(hi - lo, axis=1) @ self.weights + self.floor * self.site.volume)

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """phi_t at points q (..., dim); zero outside Q."""
        q = np.asarray(q, dtype=float)
        flat = q.reshape(-1, self.dim)
        d2 = ((flat[:, None, :] - self.centres[None, :, :]) ** 2).sum(-1)
        norm = (2.0 * np.pi * self.sigma**2) ** (-self.dim / 2.0)
        val = self.floor + norm * (np.exp(-0.5 * d2 / self.sigma**2) @ self.weights)
        inside = np.all((flat >= self.site.lower) & (flat <= self.site.upper), axis=1)
        return np.where(inside, val, 0.0).reshape(q.shape[:-1])

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """Draw one point q ~ phi_t restricted to Q (rejection on the box for the Gaussians)."""
        gauss_mass = float(self.weights.sum())
        floor_mass = self.floor * self.site.volume
        total = gauss_mass + floor_mass
        if not total > 0:
            raise ConfigError("the density has no mass to sample from")
        for _ in range(10_000):
            if rng.random() * total < floor_mass:
                return rng.uniform(self.site.lower, self.site.upper)
            # (one Gaussian by its weight: what rng.choice(G, p=w / sum w) draws, the same
            # double consumed, its cumulative weights worked out once)
            k = int(self._weight_cdf.searchsorted(rng.random(), side="right"))
            q = self.centres[k] + self.sigma * rng.standard_normal(self.dim)
            if self.site.contains(q):
                return q
        raise ConfigError("could not sample the density inside the site")  # pragma: no cover

    @functools.cached_property
    def _weight_cdf(self) -> np.ndarray:
        cdf = (self.weights / float(self.weights.sum())).cumsum()
        cdf /= cdf[-1]
        return cdf

    def with_weights(self, weights: np.ndarray, floor: float | None = None) -> Density:
        """The same mixture with new weights (time-varying and difference densities)."""
        return Density(self.centres, weights, self.sigma, self.floor if floor is None else floor,
                       self.site)


def site_for(points: np.ndarray, margin: float) -> Site:
    """The box around `points` (P, dim) plus `margin` on every side."""
    pts = np.asarray(points, dtype=float)
    return Site(pts.min(axis=0) - margin, pts.max(axis=0) + margin)


def target_density(
    truss,
    dim: int = 2,
    *,
    sigma: float | None = None,
    floor_fraction: float = FLOOR_FRACTION,
    margin: float | None = None,
    site: Site | None = None,
) -> Density:
    """phi_t of a truss (Eq. 1): connectors weighted by degree, links by their type's beta.

    `truss` is a `trussim.models.truss.Truss`. dim = 2 projects the structure along z onto the
    ground plane; dim = 3 keeps it whole.
    """
    if dim not in (2, 3):
        raise ConfigError(f"dim must be 2 (ground robots) or 3 (free-flying), got {dim}")
    lengths = [lt.length for lt in truss.link_types.values()]
    if sigma is None:
        sigma = SIGMA_PER_LINK * min(lengths)
    if margin is None:
        margin = MARGIN_PER_LINK * max(lengths)
    centres, weights = density_sources(truss, dim)
    if site is None:
        site = site_for(truss.nodes[:, :dim], margin)
    floor = floor_fraction * weights.sum() / site.volume
    return Density(centres, weights, float(sigma), float(floor), site)


def density_sources(truss, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian centres and weights, one per slot in the truss's slot order."""
    degree = truss.degree
    centres = []
    weights = []
    for slot in truss.slots:
        centres.append(slot.position[:dim])
        if len(slot.nodes) == 1:
            weights.append(truss.connector_weight * float(degree[slot.nodes[0]]))
        else:
            weights.append(truss.link_types[slot.part_type].weight)
    return np.asarray(centres, dtype=float), np.asarray(weights, dtype=float)


def same_density(a: Density, b: Density) -> bool:
    """The same function over the same site (two builds of one structure make equal ones)."""
    return (a.sigma == b.sigma and a.floor == b.floor
            and np.array_equal(a.centres, b.centres) and np.array_equal(a.weights, b.weights)
            and np.array_equal(a.site.lower, b.site.lower)
            and np.array_equal(a.site.upper, b.site.upper))
