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

import functools
import math
from dataclasses import dataclass, field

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


@dataclass(frozen=True, eq=False)
class Cell:
    """Robot i's region: raw mass, the neighbours it shares faces with, and F_ij per face
    (cells compare by identity: the coverage memo hands out one object per set of inputs)."""

    mass: float
    neighbours: tuple[int, ...]
    face_integrals: np.ndarray  # (len(neighbours), dim)
    polygon: np.ndarray | None = None  # (V, 2) vertices, counter-clockwise (2D only)
    #: (3D: per-Gaussian masses, from the slices; 2D: the density, to work them out)
    source: np.ndarray | Density | None = field(default=None, repr=False, compare=False)

    @functools.cached_property
    def gaussian_mass(self) -> np.ndarray | None:
        """w_k times the probability content of Gaussian k in the region, per Gaussian of
        the density (the floor left out): with one Gaussian per slot, what a robot's
        demanding mass integrates (Sec. II-B), slot by slot. Worked out when first asked
        (a robot wants it once its region has stopped moving)."""
        if not isinstance(self.source, Density):
            return self.source
        d = self.source
        return polygon_gaussian_masses(self.polygon, d.centres, d.weights, d.sigma)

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


def _successors(a: np.ndarray) -> np.ndarray:
    """Each vertex's successor around the polygon: np.roll(a, -1, axis=0), the same numbers,
    without np.roll's general-purpose set-up (three calls per robot per coverage step)."""
    return np.concatenate((a[1:], a[:1]))


def _cycled(a: np.ndarray, times: int) -> np.ndarray:
    """A 1-D array repeated end to end: np.tile(a, times), the same numbers, by the two
    array methods np.tile itself uses, without its general-purpose set-up."""
    return a.reshape(1, -1).repeat(times, axis=0).reshape(-1)


def polygon_area(verts: np.ndarray) -> float:
    if len(verts) < 3:
        return 0.0
    x, y = verts[:, 0], verts[:, 1]
    return 0.5 * float(np.dot(x, _successors(y)) - np.dot(_successors(x), y))


def _right_triangle_mass(h_signed: np.ndarray, t_a: np.ndarray, t_b: np.ndarray
                         ) -> np.ndarray:
    """Signed standard-normal mass of triangles (centre, A, B), in sigma units, where h is the
    signed distance of the centre from line AB and t_a, t_b the positions of A, B along it."""
    h = np.abs(h_signed)
    out = np.zeros_like(h)
    live = h > 1e-13
    hl, ta, tb = h[live], t_a[live], t_b[live]
    w = (np.arctan(tb / hl) - np.arctan(ta / hl)) / (2.0 * np.pi)
    near = hl < _FAR
    if near.any():
        hn = hl[near]
        w[near] -= owens_t(hn, tb[near] / hn) - owens_t(hn, ta[near] / hn)
    out[live] = np.sign(h_signed[live]) * w
    return out


def _pair_geometry(a: np.ndarray, b: np.ndarray, c: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per (segment a->b, centre c) pair: unit direction, length, foot position s0, h^2."""
    seg = b - a
    length = np.sqrt((seg**2).sum(axis=1))
    d = seg / np.maximum(length, 1e-300)[:, None]
    rel = c - a
    s0 = (rel * d).sum(axis=1)
    h2 = np.maximum((rel**2).sum(axis=1) - s0**2, 0.0)
    return d, length, s0, h2


@dataclass(frozen=True)
class _Region:
    """One convex region to integrate: Q's rectangle cut by half-planes, with its own
    Gaussian weights (a 3D slice scales them by the Gaussians' z profile)."""

    normals: np.ndarray
    offsets: np.ndarray
    ids: np.ndarray
    origin: np.ndarray  # the robot's x-y position (face moments are about it)
    weights: np.ndarray


def _integrate_regions(lower: np.ndarray, upper: np.ndarray, regions: list[_Region],
                       centres: np.ndarray, sigma: float, floor: float,
                       per_gaussian: bool = False
                       ) -> list[tuple[float, dict[int, tuple[np.ndarray, float]], np.ndarray,
                                       np.ndarray]]:
    """Mass, per-face (moment, plain integral), polygon and per-Gaussian mass of many
    regions in one vectorised pass.

    A region's pairs (edge x nearby Gaussian) form one contiguous block and every sum runs in
    the same order whether a region is integrated alone or with others, so a robot computing
    its own region gets bit-for-bit what a team computation gives it.
    """
    polys = [region_polygon(lower, upper, r.normals, r.offsets, r.ids) for r in regions]
    live = [r for r, (verts, _) in enumerate(polys) if len(verts) >= 3]
    near_all = _near_gaussians([polys[r][0] for r in live], [regions[r].weights for r in live],
                               centres, _FAR * sigma)
    pe, pk, pw, ea, eb, e_reg, e_lab = [], [], [], [], [], [], []
    n_edges = 0
    for r, near in zip(live, near_all, strict=True):
        verts, labels = polys[r]
        w = regions[r].weights
        m = len(verts)
        ea.append(verts)
        eb.append(_successors(verts))
        e_reg.append(np.full(m, r))
        e_lab.append(labels)
        pe.append(np.repeat(np.arange(n_edges, n_edges + m), near.size))
        pk.append(_cycled(near, m))
        pw.append(_cycled(w[near], m))
        n_edges += m
    n_gauss = len(centres)
    out: list = [(0.0, {}, verts, np.zeros(n_gauss)) for verts, _ in polys]
    if not n_edges:
        return out
    ea_, eb_ = np.concatenate(ea), np.concatenate(eb)
    e_reg_, e_lab_ = np.concatenate(e_reg), np.concatenate(e_lab)
    pe_, pk_, pw_ = np.concatenate(pe), np.concatenate(pk), np.concatenate(pw)
    a, b, c = ea_[pe_], eb_[pe_], centres[pk_]
    d, length, s0, h2 = _pair_geometry(a, b, c)
    # mass: each edge with each centre bounds a signed triangle (centre, A, B)
    rel = (a - c) / sigma
    h_signed = rel[:, 0] * d[:, 1] - rel[:, 1] * d[:, 0]
    t_a = -s0 / sigma
    tri = _right_triangle_mass(h_signed, t_a, t_a + length / sigma)
    weighted = pw_ * tri
    gauss = np.bincount(e_reg_[pe_], weights=weighted, minlength=len(regions))
    by_gaussian = (np.bincount(e_reg_[pe_] * n_gauss + pk_, weights=weighted,
                               minlength=len(regions) * n_gauss).reshape(len(regions), n_gauss)
                   if per_gaussian else np.zeros((len(regions), 0)))
    # faces: closed-form line integrals along every edge shared with a neighbour
    inner = e_lab_[pe_] != _BOX_LABEL
    amp = pw_[inner] / (2.0 * np.pi * sigma**2) * np.exp(-0.5 * h2[inner] / sigma**2)
    si, li = s0[inner], length[inner]
    i0 = amp * sigma * np.sqrt(2.0 * np.pi) * (ndtr((li - si) / sigma) - ndtr(-si / sigma))
    i1 = amp * sigma**2 * (np.exp(-0.5 * (si / sigma) ** 2)
                           - np.exp(-0.5 * ((li - si) / sigma) ** 2))
    edge_i0 = np.bincount(pe_[inner], weights=i0, minlength=n_edges)
    edge_along = np.bincount(pe_[inner], weights=si * i0 + i1, minlength=n_edges)
    faces_of = _face_moments(ea_, eb_, e_reg_, e_lab_, edge_i0, edge_along, floor,
                             np.array([r.origin for r in regions]), len(regions))
    for r in live:
        verts = polys[r][0]
        mass = float(gauss[r]) + floor * polygon_area(verts)
        out[r] = (mass, faces_of[r], verts, by_gaussian[r])
    return out


def _near_gaussians(polygons: list[np.ndarray], weights: list[np.ndarray], centres: np.ndarray,
                    reach: float) -> list[np.ndarray]:
    """Per polygon, the Gaussians with weight that lie within `reach` of its bounding box
    (the others' edge terms are below 1e-14), for all polygons in one pass."""
    if not polygons:
        return []
    lo = np.array([v.min(axis=0) for v in polygons]) - reach
    hi = np.array([v.max(axis=0) for v in polygons]) + reach
    inside = ((centres[None, :, :] >= lo[:, None, :])
              & (centres[None, :, :] <= hi[:, None, :])).all(axis=2)
    mask = inside & (np.array(weights) > 0.0)
    return [np.flatnonzero(row) for row in mask]


def _face_moments(ea: np.ndarray, eb: np.ndarray, e_reg: np.ndarray, e_lab: np.ndarray,
                  edge_i0: np.ndarray, edge_along: np.ndarray, floor: float,
                  origins: np.ndarray, n_regions: int
                  ) -> list[dict[int, tuple[np.ndarray, float]]]:
    """Per region, per neighbour label: the face's first moment about the robot's position
    and its plain integral, from the edges' Gaussian line integrals plus the floor."""
    faces: list[dict[int, tuple[np.ndarray, float]]] = [{} for _ in range(n_regions)]
    shared = np.flatnonzero(e_lab != _BOX_LABEL)
    if not shared.size:
        return faces
    seg = eb[shared] - ea[shared]
    ell = np.sqrt(seg[:, 0] * seg[:, 0] + seg[:, 1] * seg[:, 1])
    keep = ell > 1e-15
    shared, seg, ell = shared[keep], seg[keep], ell[keep]
    plain = edge_i0[shared] + floor * ell
    along = edge_along[shared] + floor * 0.5 * ell**2
    moment = ((ea[shared] - origins[e_reg[shared]]) * plain[:, None]
              + (seg / ell[:, None]) * along[:, None])
    for reg, key, mom, pl in zip(e_reg[shared].tolist(), e_lab[shared].tolist(), moment,
                                 plain.tolist(), strict=True):
        known = faces[reg].get(key)
        faces[reg][key] = (mom, pl) if known is None else (known[0] + mom, known[1] + pl)
    return faces


def polygon_gaussian_mass(verts: np.ndarray, centres: np.ndarray, weights: np.ndarray,
                          sigma: float) -> float:
    """Exact integral of sum_k w_k N(c_k, sigma^2 I) over a convex CCW polygon."""
    if len(verts) < 3:
        return 0.0
    a = np.repeat(verts, len(centres), axis=0)
    b = np.repeat(_successors(verts), len(centres), axis=0)
    c = np.tile(centres, (len(verts), 1))
    d, length, s0, _ = _pair_geometry(a, b, c)
    rel = (a - c) / sigma
    h_signed = rel[:, 0] * d[:, 1] - rel[:, 1] * d[:, 0]
    t_a = -s0 / sigma
    tri = _right_triangle_mass(h_signed, t_a, t_a + length / sigma)
    return float(tri @ np.tile(weights, len(verts)))


def polygon_gaussian_masses(verts: np.ndarray, centres: np.ndarray, weights: np.ndarray,
                            sigma: float) -> np.ndarray:
    """w_k times the exact integral of N(c_k, sigma^2 I) over a convex CCW polygon, for
    every k (`polygon_gaussian_mass` is their sum)."""
    out = np.zeros(len(centres))
    if len(verts) < 3:
        return out
    reach = _FAR * sigma
    near = np.flatnonzero((weights > 0.0) & np.all((centres >= verts.min(axis=0) - reach)
                                                   & (centres <= verts.max(axis=0) + reach),
                                                   axis=1))
    m = len(verts)
    a = np.repeat(verts, near.size, axis=0)
    b = np.repeat(_successors(verts), near.size, axis=0)
    k = _cycled(near, m)
    d, length, s0, _ = _pair_geometry(a, b, centres[k])
    rel = (a - centres[k]) / sigma
    h_signed = rel[:, 0] * d[:, 1] - rel[:, 1] * d[:, 0]
    t_a = -s0 / sigma
    tri = _right_triangle_mass(h_signed, t_a, t_a + length / sigma)
    out += np.bincount(k, weights=weights[k] * tri, minlength=len(centres))
    return out


def _bisectors(p: np.ndarray, ids: np.ndarray, others: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ids = np.asarray(ids, dtype=int).reshape(-1)
    others = np.asarray(others, dtype=float).reshape(len(ids), p.size)
    diff = others - p
    offsets = 0.5 * ((others**2).sum(axis=1) - p @ p)
    return ids, diff, offsets


def team_cells(density: Density, positions: np.ndarray, heard: list[np.ndarray]) -> list[Cell]:
    """Every robot's own region, computed together for speed: robot i uses only its own
    position and those of the robots it hears (`heard[i]`), exactly as `voronoi_cell`."""
    positions = np.asarray(positions, dtype=float)
    return cells_for(density, [(positions[i], np.asarray(ids, dtype=int), positions[ids])
                               for i, ids in enumerate(heard)])


def cells_for(density: Density, requests: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
              ) -> list[Cell]:
    """Many regions in one batch, each from (own position, heard ids, heard positions),
    bit for bit as `voronoi_cell` computes it alone."""
    if density.dim == 3:
        return [voronoi_cell(density, p, ids, others) for p, ids, others in requests]
    site = density.site
    origins = [np.asarray(p, dtype=float) for p, _, _ in requests]
    parts = [_bisectors(p, ids, others) for p, (_, ids, others) in zip(origins, requests,
                                                                         strict=True)]
    regions = [_Region(diff, offsets, ids, origins[i], density.weights)
               for i, (ids, diff, offsets) in enumerate(parts)]
    results = _integrate_regions(site.lower, site.upper, regions, density.centres,
                                 density.sigma, density.floor)
    return [_assemble(mass, faces, parts[i][1], parts[i][0], 2, verts, density)
            for i, (mass, faces, verts, _) in enumerate(results)]


def voronoi_cell(
    density: Density, position: np.ndarray, neighbour_ids: np.ndarray,
    neighbour_positions: np.ndarray, per_gaussian: bool = False,
) -> Cell:
    """Robot i's region V_i from its own position and the positions it heard (Eq. 2).
    `per_gaussian`: work out the per-Gaussian masses in the same pass (a robot that wants
    them for every region it computes: construction in order's changing density)."""
    p = np.asarray(position, dtype=float)
    ids, diff, offsets = _bisectors(p, neighbour_ids, neighbour_positions)
    site = density.site
    if density.dim == 2:
        ((mass, faces, verts, by_gaussian),) = _integrate_regions(
            site.lower, site.upper, [_Region(diff, offsets, ids, p, density.weights)],
            density.centres, density.sigma, density.floor, per_gaussian)
        return _assemble(mass, faces, diff, ids, dim=2, polygon=verts,
                         source=by_gaussian if per_gaussian else density)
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
    normals = diff[:, :2]
    regions = []
    for z in zs:
        w_slice = np.where(np.abs(cz - z) < _Z_CUTOFF * sigma,
                           density.weights * norm1 * np.exp(-0.5 * ((cz - z) / sigma) ** 2), 0.0)
        regions.append(_Region(normals, offsets - diff[:, 2] * z, ids, p[:2], w_slice))
    results = _integrate_regions(site.lower[:2], site.upper[:2], regions, density.centres[:, :2],
                                 sigma, density.floor, per_gaussian=True)
    mass = 0.0
    per_gaussian = np.zeros(len(density.centres))
    faces: dict[int, np.ndarray] = {}
    for z, wz, (m, slice_faces, _, slice_gaussians) in zip(zs, zw, results, strict=True):
        mass += wz * m
        per_gaussian += wz * slice_gaussians
        for lab, (mom, i0) in slice_faces.items():
            vec = np.array([mom[0], mom[1], (z - p[2]) * i0]) * wz
            faces[lab] = faces.get(lab, 0.0) + vec
    return _assemble(mass, {k: (v, 0.0) for k, v in faces.items()}, diff, ids, dim=3,
                     source=per_gaussian)


def _assemble(
    mass: float, faces: dict, diff: np.ndarray, ids: np.ndarray, dim: int,
    polygon: np.ndarray | None = None, source: np.ndarray | Density | None = None,
) -> Cell:
    neighbours = tuple(sorted(faces))
    integrals = np.zeros((len(neighbours), dim))
    index = {int(j): m for m, j in enumerate(ids)}
    for r, j in enumerate(neighbours):
        d = diff[index[j], :2]
        integrals[r] = faces[j][0] / math.sqrt(d @ d)  # (np.linalg.norm's own arithmetic)
    return Cell(float(mass), neighbours, integrals, polygon, source)
