"""A robot's Voronoi region in Q, its mass M_Vi (Eq. 3) and the face integrals of dM/dp.

Everything a robot computes here uses only its own position and the positions of the robots
it hears: the region is the site box clipped by one bisector half-space per heard robot.

Masses are exact in 2D: the mixture's Gaussians are integrated over the convex region in
closed form with Owen's T function (each edge of the polygon splits, at the foot of the
perpendicular from a Gaussian's centre, into two right triangles whose probability content is
atan(a)/(2 pi) - T(h, a)). In 3D the region is cut into horizontal slices on a composite
Gauss-Legendre rule in z, and each slice is a 2D region integrated exactly.

The derivatives are the paper's: moving p_i moves only the faces that V_i shares with its
neighbours, so

    dM_i/dp_i = sum_j F_ij,   dM_j/dp_i = -F_ij,
    F_ij = integral over face ij of phi(q) (q - p_i) / |p_j - p_i| dq,

and the face integrals of a Gaussian along a straight segment have closed forms (erf and
exp). In 3D, slicing the face gives the same integrand with |(p_j - p_i)_xy| in the
denominator, integrated over the same z rule as the mass, so the derivative is the exact
derivative of the computed mass.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr, owens_t

from trussim.models.density import Density

#: Beyond this many sigmas from an edge's line, Owen's T is below 1e-14: skip it.
_FAR = 8.0
#: Gauss-Legendre points per z panel, and the panel width in sigmas (3D slicing).
_Z_POINTS = 4
_Z_PANEL_SIGMAS = 1.0
#: Gaussians further than this many sigmas from a slice are left out of it.
_Z_CUTOFF = 7.0

_BOX_LABEL = -1


@dataclass(frozen=True)
class Cell:
    """Robot i's region: raw mass, the neighbours it shares faces with, and F_ij per face."""

    mass: float
    neighbours: tuple[int, ...]
    face_integrals: np.ndarray  # (len(neighbours), dim)
    polygon: np.ndarray | None = None  # (V, 2) vertices, counter-clockwise (2D only)

    def mass_gradient_self(self) -> np.ndarray:
        """dM_i/dp_i."""
        dim = self.face_integrals.shape[1] if self.face_integrals.size else 0
        return self.face_integrals.sum(axis=0) if dim else np.zeros(0)


def clip_polygon(
    verts: list[tuple[float, float]], labels: list[int], a: tuple[float, float], b: float,
    label: int,
) -> tuple[list[tuple[float, float]], list[int]]:
    """Clip a convex polygon to a . q <= b; edge k runs verts[k] -> verts[k+1] with labels[k].

    The new edge along the cutting line gets `label`. Plain Python floats: the polygons have a
    handful of vertices, where numpy's per-call overhead would dominate.
    """
    ax, ay = a
    s = [ax * x + ay * y - b for x, y in verts]
    if max(s) <= 0.0:
        return verts, labels
    out_v: list[tuple[float, float]] = []
    out_l: list[int] = []
    n = len(verts)
    for k in range(n):
        j = k + 1 if k + 1 < n else 0
        sk, sj = s[k], s[j]
        if sk <= 0.0:
            out_v.append(verts[k])
            out_l.append(labels[k])
            if sj > 0.0:
                t = sk / (sk - sj)
                (xk, yk), (xj, yj) = verts[k], verts[j]
                out_v.append((xk + (xj - xk) * t, yk + (yj - yk) * t))
                out_l.append(label)
        elif sj <= 0.0:
            t = sk / (sk - sj)
            (xk, yk), (xj, yj) = verts[k], verts[j]
            out_v.append((xk + (xj - xk) * t, yk + (yj - yk) * t))
            out_l.append(labels[k])
    return out_v, out_l


def region_polygon(
    lower: np.ndarray, upper: np.ndarray, normals: np.ndarray, offsets: np.ndarray,
    labels: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The rectangle [lower, upper] clipped by the half-planes normals[m] . q <= offsets[m].

    Half-planes are applied nearest robot first (the normals are p_j - p_i), so the polygon
    shrinks quickly and far-away robots cost one cheap test each.
    """
    x0, y0, x1, y1 = float(lower[0]), float(lower[1]), float(upper[0]), float(upper[1])
    verts = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    vlabels = [_BOX_LABEL] * 4
    if len(offsets):
        order = np.argsort((normals**2).sum(axis=1), kind="stable")
        for m in order.tolist():
            verts, vlabels = clip_polygon(verts, vlabels, (float(normals[m, 0]),
                                          float(normals[m, 1])), float(offsets[m]),
                                          int(labels[m]))
            if not verts:
                break
    return np.asarray(verts, dtype=float).reshape(-1, 2), np.asarray(vlabels, dtype=int)


def polygon_area(verts: np.ndarray) -> float:
    if len(verts) < 3:
        return 0.0
    x, y = verts[:, 0], verts[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def polygon_gaussian_mass(
    verts: np.ndarray, centres: np.ndarray, weights: np.ndarray, sigma: float
) -> float:
    """Exact integral of sum_k w_k N(c_k, sigma^2 I) over a convex CCW polygon."""
    if len(verts) < 3 or len(weights) == 0:
        return 0.0
    a = verts
    b = np.roll(verts, -1, axis=0)
    seg = b - a
    length = np.linalg.norm(seg, axis=1)
    keep = length > 1e-15
    a, seg, length = a[keep], seg[keep], length[keep]
    d = seg / length[:, None]
    # per (edge, Gaussian), in units of sigma
    rel = (a[:, None, :] - centres[None, :, :]) / sigma
    h_signed = rel[..., 0] * d[:, None, 1] - rel[..., 1] * d[:, None, 0]
    t_a = rel[..., 0] * d[:, None, 0] + rel[..., 1] * d[:, None, 1]
    t_b = t_a + (length / sigma)[:, None]
    h = np.abs(h_signed)
    live = h > 1e-13
    contrib = np.zeros_like(h)
    hl, ta, tb = h[live], t_a[live], t_b[live]
    w = (np.arctan(tb / hl) - np.arctan(ta / hl)) / (2.0 * np.pi)
    near = hl < _FAR
    if near.any():
        hn = hl[near]
        w[near] -= owens_t(hn, tb[near] / hn) - owens_t(hn, ta[near] / hn)
    contrib[live] = np.sign(h_signed[live]) * w
    return float(contrib.sum(axis=0) @ weights)


def segment_moments(
    a: np.ndarray, b: np.ndarray, centres: np.ndarray, weights: np.ndarray, sigma: float,
    floor: float, origin: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Per segment a[e] -> b[e] (2D): integral of phi(q)(q - origin) ds, and of phi ds.

    Along a line a Gaussian is a 1D Gaussian times exp(-h^2 / 2 sigma^2), so both moments are
    closed forms in erf and exp.
    """
    seg = b - a
    length = np.linalg.norm(seg, axis=1)
    d = seg / np.maximum(length, 1e-300)[:, None]
    rel = centres[None, :, :] - a[:, None, :]  # (E, G, 2)
    s0 = (rel * d[:, None, :]).sum(axis=2)
    h2 = np.maximum((rel**2).sum(axis=2) - s0**2, 0.0)
    amp = weights[None, :] / (2.0 * np.pi * sigma**2) * np.exp(-0.5 * h2 / sigma**2)
    L = length[:, None]
    i0 = amp * sigma * np.sqrt(2.0 * np.pi) * (ndtr((L - s0) / sigma) - ndtr(-s0 / sigma))
    i1 = amp * sigma**2 * (np.exp(-0.5 * (s0 / sigma) ** 2) - np.exp(-0.5 * ((L - s0) / sigma) ** 2))
    plain = i0.sum(axis=1) + floor * length
    along = (s0 * i0).sum(axis=1) + i1.sum(axis=1) + floor * 0.5 * length**2
    moment = (a - origin) * plain[:, None] + d * along[:, None]
    return moment, plain


def _slice_cell(
    lower: np.ndarray, upper: np.ndarray, normals: np.ndarray, offsets: np.ndarray,
    ids: np.ndarray, centres: np.ndarray, weights: np.ndarray, sigma: float, floor: float,
    origin_xy: np.ndarray,
) -> tuple[float, dict[int, tuple[np.ndarray, float]], np.ndarray]:
    """Mass of one 2D region and, per neighbour face, its moment and plain integral."""
    verts, labels = region_polygon(lower, upper, normals, offsets, ids)
    if len(verts) < 3:
        return 0.0, {}, verts
    # Gaussians more than _FAR sigmas outside the region's bounding box put less than
    # Phi(-_FAR) ~ 1e-15 of their weight in it or on its faces: leave them out
    reach = _FAR * sigma
    near = np.all((centres >= verts.min(axis=0) - reach) & (centres <= verts.max(axis=0) + reach),
                  axis=1)
    centres, weights = centres[near], weights[near]
    mass = polygon_gaussian_mass(verts, centres, weights, sigma) + floor * polygon_area(verts)
    faces: dict[int, tuple[np.ndarray, float]] = {}
    lab = np.asarray(labels)
    inner = np.flatnonzero(lab != _BOX_LABEL)
    if inner.size:
        nxt = (inner + 1) % len(verts)
        moments, plain = segment_moments(verts[inner], verts[nxt], centres, weights, sigma,
                                         floor, origin_xy)
        for r, k in enumerate(inner):
            key = int(lab[k])
            if key in faces:
                faces[key] = (faces[key][0] + moments[r], faces[key][1] + plain[r])
            else:
                faces[key] = (moments[r], float(plain[r]))
    return mass, faces, verts


def voronoi_cell(
    density: Density, position: np.ndarray, neighbour_ids: np.ndarray,
    neighbour_positions: np.ndarray,
) -> Cell:
    """Robot i's region V_i from its own position and the positions it heard (Eq. 2)."""
    p = np.asarray(position, dtype=float)
    ids = np.asarray(neighbour_ids, dtype=int).reshape(-1)
    others = np.asarray(neighbour_positions, dtype=float).reshape(-1, density.dim)
    diff = others - p
    offsets = 0.5 * ((others**2).sum(axis=1) - p @ p)
    site = density.site
    if density.dim == 2:
        mass, faces, verts = _slice_cell(
            site.lower, site.upper, diff, offsets, ids, density.centres, density.weights,
            density.sigma, density.floor, p)
        return _assemble(mass, faces, diff, ids, dim=2, polygon=verts)
    return _voronoi_cell_3d(density, p, ids, diff, offsets)


def z_rule(lower: float, upper: float, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Composite Gauss-Legendre nodes and weights on [lower, upper], panels about sigma wide."""
    panels = max(1, int(np.ceil((upper - lower) / (_Z_PANEL_SIGMAS * sigma))))
    x, w = np.polynomial.legendre.leggauss(_Z_POINTS)
    edges = np.linspace(lower, upper, panels + 1)
    half = 0.5 * np.diff(edges)
    mid = 0.5 * (edges[:-1] + edges[1:])
    nodes = (mid[:, None] + half[:, None] * x[None, :]).ravel()
    weights = (half[:, None] * w[None, :]).ravel()
    return nodes, weights


def _voronoi_cell_3d(
    density: Density, p: np.ndarray, ids: np.ndarray, diff: np.ndarray, offsets: np.ndarray
) -> Cell:
    site = density.site
    sigma = density.sigma
    zs, zw = z_rule(site.lower[2], site.upper[2], sigma)
    cz = density.centres[:, 2]
    norm1 = 1.0 / (np.sqrt(2.0 * np.pi) * sigma)
    mass = 0.0
    faces: dict[int, np.ndarray] = {}
    normals = diff[:, :2]
    for z, wz in zip(zs, zw, strict=True):
        near = np.abs(cz - z) < _Z_CUTOFF * sigma
        w_slice = density.weights[near] * norm1 * np.exp(-0.5 * ((cz[near] - z) / sigma) ** 2)
        m, slice_faces, _ = _slice_cell(
            site.lower[:2], site.upper[:2], normals, offsets - diff[:, 2] * z, ids,
            density.centres[near, :2], w_slice, sigma, density.floor, p[:2])
        mass += wz * m
        for lab, (mom, i0) in slice_faces.items():
            vec = np.array([mom[0], mom[1], (z - p[2]) * i0]) * wz
            faces[lab] = faces.get(lab, 0.0) + vec
    return _assemble(mass, {k: (v, 0.0) for k, v in faces.items()}, diff, ids, dim=3)


def _assemble(
    mass: float, faces: dict, diff: np.ndarray, ids: np.ndarray, dim: int,
    polygon: np.ndarray | None = None,
) -> Cell:
    neighbours = tuple(sorted(faces))
    integrals = np.zeros((len(neighbours), dim))
    index = {int(j): m for m, j in enumerate(ids)}
    for r, j in enumerate(neighbours):
        sep = float(np.linalg.norm(diff[index[j], :2]))
        integrals[r] = faces[j][0] / sep
    return Cell(float(mass), neighbours, integrals, polygon)
