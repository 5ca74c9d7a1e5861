"""Pictures of target structures, to check a shape by eye and to document the built-ins.

``python -m trussim.render.structure_plot [FOLDER]`` draws every built-in structure to
``FOLDER/<name>.png`` (default ``docs/structures``).
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from trussim.models.truss import Truss, builtin_names, load_structure
from trussim.render.files import publish

_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink")


def draw_structure(truss: Truss, path: str | Path, *, title: str | None = None) -> None:
    """Draw links by type, connectors as dots and grounded nodes as triangles to a PNG.

    Planar trusses are drawn top-down (x-y, equal aspect), others in 3D. The PNG is written to a
    temporary file beside `path` and moved into place, so a failure leaves no partial file.
    """
    path = Path(path)
    if not path.parent.is_dir():
        raise FileNotFoundError(f"cannot write {path}: folder {path.parent} does not exist")

    nodes = truss.nodes
    planar = truss.planar
    # A bare Figure on an Agg canvas: headless, and no pyplot state (or backend) is touched.
    fig = Figure(figsize=(7.0, 6.0) if planar else (8.0, 6.5), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection=None if planar else "3d")
    dims = 2 if planar else 3
    edges = np.array(truss.edges, dtype=np.int64).reshape(-1, 2)
    types = np.array(truss.edge_types)
    for i, name in enumerate(sorted(truss.link_types)):
        mask = types == name
        colour = _COLOURS[i % len(_COLOURS)]
        label = f"{name} ({int(mask.sum())}, {truss.link_types[name].length:.3g} m)"
        for n, (u, v) in enumerate(edges[mask]):
            ends = nodes[[u, v], :dims].T
            ax.plot(*ends, color=colour, lw=1.6, label=label if n == 0 else None, zorder=1)
        if not mask.any():
            ax.plot([], [], color=colour, lw=1.6, label=f"{name} (0)")
    free = np.setdiff1d(np.arange(len(nodes)), truss.grounded)
    grounded = np.array(truss.grounded, dtype=np.int64)
    ax.scatter(*nodes[free, :dims].T, s=14, c="black", label=f"connector ({len(nodes)})", zorder=3)
    ax.scatter(
        *nodes[grounded, :dims].T,
        s=70,
        marker="^",
        c="tab:red",
        edgecolors="black",
        label=f"grounded ({len(grounded)})",
        zorder=4,
    )
    if planar:
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.margins(0.08)
        ax.grid(True, lw=0.3, alpha=0.5)
    else:
        span = np.ptp(nodes, axis=0)
        ax.set_box_aspect(np.maximum(span, 0.05 * span.max()))
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        # a shallow axis gets only its end ticks, which would otherwise overlap
        for setter, lo, hi, extent in zip(
            (ax.set_xticks, ax.set_yticks, ax.set_zticks),
            nodes.min(axis=0),
            nodes.max(axis=0),
            span,
            strict=True,
        ):
            if extent < 0.25 * span.max():
                setter(sorted({float(lo), float(hi)}))
        ax.view_init(elev=16, azim=-70)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    ax.set_title(title if title is not None else truss.name)
    fig.tight_layout()
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        fig.savefig(tmp, format="png", bbox_inches="tight")
        publish(tmp, path)  # mkstemp makes the file 0600: give it normal permissions
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    folder = Path(args[0]) if args else Path("docs") / "structures"
    folder.mkdir(parents=True, exist_ok=True)
    for name in builtin_names():
        truss = load_structure(name)
        out = folder / f"{name}.png"
        draw_structure(truss, out)
        print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
