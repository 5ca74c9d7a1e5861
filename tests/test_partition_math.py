"""Masses and their derivatives (Eqs. 2-3 and the face integrals) against independent math."""

import numpy as np
import pytest
from scipy.special import ndtr

from trussim.controllers.voronoi import (
    clip_polygon,
    polygon_gaussian_mass,
    region_polygon,
    team_cells,
    voronoi_cell,
)
from trussim.models.density import Density, Site, target_density
from trussim.models.truss import load_structure


def random_density(rng: np.random.Generator, dim: int, n_gauss: int = 30) -> Density:
    site = Site(np.zeros(dim), np.array([6.0, 4.0, 3.0][:dim]))
    centres = rng.uniform(site.lower + 0.3, site.upper - 0.3, (n_gauss, dim))
    return Density(centres, rng.uniform(0.5, 2.0, n_gauss), 0.35, 0.05, site)


def all_cells(density: Density, positions: np.ndarray):
    n = len(positions)
    out = []
    for i in range(n):
        ids = np.array([j for j in range(n) if j != i])
        out.append(voronoi_cell(density, positions[i], ids, positions[ids]))
    return out


def test_clip_keeps_labels_of_the_cut_edge():
    square = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
    verts, labels = clip_polygon(square, [-1, -1, -1, -1], (1.0, 0.0), 0.5, 7)
    assert sorted(verts) == sorted([(0.0, 0.0), (0.5, 0.0), (0.5, 1.0), (0.0, 1.0)])
    assert labels.count(7) == 1
    # the label-7 edge runs along x = 0.5
    k = labels.index(7)
    assert verts[k][0] == pytest.approx(0.5) and verts[(k + 1) % 4][0] == pytest.approx(0.5)


def test_polygon_gaussian_mass_matches_closed_form_on_boxes():
    rng = np.random.default_rng(1)
    centres = rng.uniform(-1.0, 3.0, (12, 2))
    weights = rng.uniform(0.2, 1.5, 12)
    sigma = 0.4
    lo, hi = np.array([0.0, 0.5]), np.array([2.0, 1.7])
    box = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    exact = np.prod(ndtr((hi - centres) / sigma) - ndtr((lo - centres) / sigma), axis=1) @ weights
    assert polygon_gaussian_mass(box, centres, weights, sigma) == pytest.approx(exact, rel=1e-12)


def test_polygon_gaussian_mass_matches_dense_quadrature_on_a_triangle():
    tri = np.array([[0.0, 0.0], [2.0, 0.3], [0.4, 1.6]])
    centres = np.array([[0.5, 0.5], [1.9, 0.2], [-0.5, 1.0], [0.4, 1.6]])
    weights = np.array([1.0, 0.7, 1.3, 0.5])
    sigma = 0.3
    # midpoint rule on a fine grid, points inside the triangle
    h = 0.002
    xs = np.arange(-0.1, 2.1, h) + h / 2
    X, Y = np.meshgrid(xs, xs)
    P = np.stack([X.ravel(), Y.ravel()], axis=1)
    inside = np.ones(len(P), bool)
    for k in range(3):
        a, b = tri[k], tri[(k + 1) % 3]
        inside &= (b[0] - a[0]) * (P[:, 1] - a[1]) - (b[1] - a[1]) * (P[:, 0] - a[0]) >= 0
    P = P[inside]
    d2 = ((P[:, None, :] - centres[None]) ** 2).sum(-1)
    numeric = (np.exp(-0.5 * d2 / sigma**2) @ weights).sum() * h * h / (2 * np.pi * sigma**2)
    assert polygon_gaussian_mass(tri, centres, weights, sigma) == pytest.approx(numeric, rel=2e-3)


@pytest.mark.parametrize("dim", [2, 3])
def test_masses_partition_the_site(dim):
    rng = np.random.default_rng(2)
    density = random_density(rng, dim)
    positions = rng.uniform(density.site.lower, density.site.upper, (7, dim))
    total = sum(c.mass for c in all_cells(density, positions))
    tol = 1e-12 if dim == 2 else 1e-6  # 3D integrates z on a Gauss-Legendre rule
    assert total == pytest.approx(density.total_mass, rel=tol)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_mass_gradients_match_central_differences(dim, seed):
    """dM_j/dp_i from the face integrals against finite differences of the masses."""
    rng = np.random.default_rng(10 + seed)
    density = random_density(rng, dim)
    n = 6
    positions = rng.uniform(density.site.lower + 0.2, density.site.upper - 0.2, (n, dim))
    cells = all_cells(density, positions)
    eps = 1e-5
    for i in range(n):
        cell = cells[i]
        analytic = np.zeros((n, dim))
        analytic[i] = cell.mass_gradient_self()
        for r, j in enumerate(cell.neighbours):
            analytic[j] = -cell.face_integrals[r]
        numeric = np.zeros((n, dim))
        for axis in range(dim):
            plus, minus = positions.copy(), positions.copy()
            plus[i, axis] += eps
            minus[i, axis] -= eps
            mp = np.array([c.mass for c in all_cells(density, plus)])
            mm = np.array([c.mass for c in all_cells(density, minus)])
            numeric[:, axis] = (mp - mm) / (2 * eps)
        scale = np.abs(numeric).max()
        assert scale > 1e-3  # the test can fail: the masses do move
        assert np.abs(analytic - numeric).max() / scale < 1e-4


def test_non_neighbours_do_not_enter_the_gradient():
    rng = np.random.default_rng(3)
    density = random_density(rng, 2)
    positions = rng.uniform(density.site.lower, density.site.upper, (8, 2))
    cell = all_cells(density, positions)[0]
    assert 0 < len(cell.neighbours) < 7
    # a robot that shares no face with robot 0 does not change its mass when it moves a bit
    far = next(j for j in range(1, 8) if j not in cell.neighbours)
    moved = positions.copy()
    moved[far] += 1e-3
    again = all_cells(density, moved)[0]
    assert again.mass == cell.mass


def test_team_cells_are_bit_identical_to_each_robot_computing_its_own():
    truss = load_structure("a-bridge")
    density = target_density(truss)
    rng = np.random.default_rng(4)
    positions = rng.uniform(density.site.lower, density.site.upper, (9, 2))
    heard = [np.array([j for j in range(9) if j != i and np.linalg.norm(positions[j]
                       - positions[i]) < 5.0]) for i in range(9)]
    team = team_cells(density, positions, heard)
    for i in range(9):
        own = voronoi_cell(density, positions[i], heard[i], positions[heard[i]])
        assert own.mass == team[i].mass
        assert own.neighbours == team[i].neighbours
        assert np.array_equal(own.face_integrals, team[i].face_integrals)


def test_region_polygon_is_the_voronoi_cell():
    rng = np.random.default_rng(5)
    pts = rng.uniform(0, 4, (6, 2))
    lo, hi = np.zeros(2), np.full(2, 4.0)
    grid = rng.uniform(0, 4, (4000, 2))
    owner = np.argmin(((grid[:, None] - pts[None]) ** 2).sum(-1), axis=1)
    for i in range(6):
        others = np.array([j for j in range(6) if j != i])
        verts, _ = region_polygon(lo, hi, pts[others] - pts[i],
                                  0.5 * ((pts[others] ** 2).sum(1) - pts[i] @ pts[i]), others)
        inside = np.ones(len(grid), bool)
        for k in range(len(verts)):
            a, b = verts[k], verts[(k + 1) % len(verts)]
            inside &= (b[0] - a[0]) * (grid[:, 1] - a[1]) - (b[1] - a[1]) * (grid[:, 0] - a[0]) \
                >= -1e-12
        assert np.array_equal(inside, owner == i)
