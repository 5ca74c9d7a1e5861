"""Pictures like the paper's figures: density heat map, Voronoi regions, robots, parts.

Matplotlib on an Agg canvas (no pyplot state), written atomically so a failed run leaves no
half-written PNG.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from trussim.controllers.voronoi import region_polygon
from trussim.models.density import Density
from trussim.render.files import publish

#: One colour per assembling robot (cycled), shared by every picture and video.
ROBOT_COLOURS = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
    "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#7f7f7f",
)


def robot_colour(i: int) -> str:
    return ROBOT_COLOURS[i % len(ROBOT_COLOURS)]


def voronoi_polygons(density: Density, centres: np.ndarray) -> list[np.ndarray]:
    """Each robot's region in the x-y plane of Q (all robots known: a picture, not a robot)."""
    return voronoi_cells(density.site.lower, density.site.upper, centres)


def voronoi_cells(lower: np.ndarray, upper: np.ndarray, centres: np.ndarray
                  ) -> list[np.ndarray]:
    """Voronoi cells of the centres' x-y projections, clipped to the box [lower, upper]."""
    pts = np.asarray(centres, dtype=float)[:, :2]
    out = []
    for i, p in enumerate(pts):
        others = np.delete(np.arange(len(pts)), i)
        diff = pts[others] - p
        offsets = 0.5 * ((pts[others] ** 2).sum(axis=1) - p @ p)
        verts, _ = region_polygon(np.asarray(lower)[:2], np.asarray(upper)[:2], diff, offsets,
                                  others)
        out.append(verts)
    return out


def save_figure(fig: Figure, path: str | os.PathLike) -> Path:
    """Write fig to path via a temporary file in the same folder."""
    path = Path(path)
    FigureCanvasAgg(fig)
    fd, tmp = tempfile.mkstemp(suffix=".png", dir=path.parent if str(path.parent) else ".")
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=fig.dpi)
        publish(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def density_grid(density: Density, resolution: int = 160
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """phi_t on a grid over Q: xs, ys and the values (summed along z for 3D densities)."""
    site = density.site
    xs = np.linspace(site.lower[0], site.upper[0], resolution)
    ys = np.linspace(site.lower[1], site.upper[1], resolution)
    X, Y = np.meshgrid(xs, ys)
    if density.dim == 2:
        Z = density(np.stack([X, Y], axis=-1))
    else:
        zs = np.linspace(site.lower[2], site.upper[2], 24)
        Z = sum(density(np.stack([X, Y, np.full_like(X, z)], axis=-1)) for z in zs)
    return xs, ys, Z


def draw_density(ax, density: Density, resolution: int = 160):
    """phi_t as a heat map over Q (projected on x-y; summed along z for 3D densities); the
    image, for a caller that redraws a density that changes."""
    xs, ys, Z = density_grid(density, resolution)
    return ax.imshow(Z, origin="lower", extent=(xs[0], xs[-1], ys[0], ys[-1]), cmap="YlOrBr",
                     aspect="equal", interpolation="bilinear")


def draw_regions(ax, density: Density, centres: np.ndarray, masses=None) -> None:
    for i, poly in enumerate(voronoi_polygons(density, centres)):
        if len(poly) < 3:
            continue
        closed = np.vstack([poly, poly[:1]])
        ax.fill(closed[:, 0], closed[:, 1], color=robot_colour(i), alpha=0.12, lw=0)
        ax.plot(closed[:, 0], closed[:, 1], color="#333333", lw=1.0)
        c = poly.mean(axis=0)
        label = f"{i}" if masses is None else f"{i}: {masses[i]:.3f}"
        ax.text(c[0], c[1], label, fontsize=7, ha="center", va="center", color="#222222",
                bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.6})


def plot_partition(density: Density, positions: np.ndarray, masses: np.ndarray,
                   path: str | os.PathLike, *, title: str = "",
                   trajectory: np.ndarray | None = None) -> Path:
    """Fig. 1: the density, the equal-mass Voronoi regions and the robots."""
    fig = Figure(figsize=(7.0, 5.5), dpi=110)
    ax = fig.add_subplot(1, 1, 1)
    draw_density(ax, density)
    draw_regions(ax, density, positions, masses)
    if trajectory is not None:
        for i in range(trajectory.shape[1]):
            ax.plot(trajectory[:, i, 0], trajectory[:, i, 1], color=robot_colour(i), lw=0.8,
                    alpha=0.8)
    ax.scatter(positions[:, 0], positions[:, 1], s=60, facecolors="none",
               edgecolors="#0033cc", linewidths=1.8, zorder=5, label="assembling robots")
    site = density.site
    ax.set_xlim(site.lower[0], site.upper[0])
    ax.set_ylim(site.lower[1], site.upper[1])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)
