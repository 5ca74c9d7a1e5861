"""Kinematic runs seen from above, like the paper's figures: a video and PNG snapshots.

Each frame (a matplotlib Figure on an Agg canvas, no pyplot state): the density phi_t as a
heat map, the Voronoi regions of the assemblers' virtual centres (tinted, robot colours of
:func:`trussim.render.figures.robot_colour`), the structure (placed links and connectors
dark, the rest as faint dashes; in a reconfiguration the parts still to come out in red, the
density the difference density of Eq. 16), the depot, and the robots: assemblers circles, deliverers
squares, filled with their state's colour (:mod:`trussim.render.style`); an assembler's
outline is its region's colour. Everything is projected on x-y (a 3D run's regions are the
cells of the projected centres, a picture, not the robots' 3D cells).

Between recorded events every kinematic robot moves in a straight line at constant speed, so
linear interpolation of the trace is exact; the coverage phase before construction comes from
``coverage_positions`` (one row per controller tick).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Polygon

from trussim.controllers.construction import BuildRules
from trussim.controllers.messages import (
    ASSEMBLER_CODES,
    DELIVERER_CODES,
    AssemblerState,
    DelivererState,
)
from trussim.controllers.reveal import RevealedDensity
from trussim.errors import ConfigError
from trussim.models.density import target_density
from trussim.models.reconfig import SlotKind
from trussim.render.figures import (
    density_grid,
    draw_density,
    robot_colour,
    save_figure,
    voronoi_cells,
)
from trussim.render.interp import earlier_index, lerp_rows
from trussim.render.runs import PLACED, Run, open_run
from trussim.render.style import FAILED_CODE, REMOVE_HEX, legend_entries, state_colour

BUILT, TODO = "#1b1b1b", "#8a8a8a"
REMOVE = REMOVE_HEX  # a part still to come out (reconfiguration)
A_IDLE = ASSEMBLER_CODES[AssemblerState.IDLE]
D_IDLE = DELIVERER_CODES[DelivererState.IDLE]


class TopDown:
    """Frames of one kinematic run at any sim time (a frame source for the movie writer)."""

    def __init__(self, run: Run, size: tuple[int, int] = (640, 480), dpi: float = 100.0):
        truss = run.truss
        if truss is None:
            raise ConfigError(f"{run.path}: run.json holds no 'structure'; cannot draw the run")
        trace = run.trace()
        if trace is None:
            raise ConfigError(f"{run.path}: no trace.npz")
        self.run, self.truss, self.size = run, truss, size
        self.tr = trace
        self.t = np.asarray(trace["t"], dtype=float)
        self.na = int(trace["centres"].shape[1]) if "centres" in trace else int(
            run.info.get("config", {}).get("assemblers", 0))
        self.n_robots = trace["positions"].shape[1]
        self.cov = trace.get("coverage_positions")
        steps = int(run.summary.get("coverage_steps") or 0)
        cov_time = float(run.summary.get("coverage_time") or 0.0)
        self.cov_t = None
        if self.cov is not None and steps > 0 and len(self.cov) > 1:
            self.cov_t = np.arange(len(self.cov)) * (cov_time / steps)
        self.t0 = 0.0 if self.cov_t is not None else float(self.t[0])
        self.t1 = float(self.t[-1])
        self.depot = np.asarray(trace.get("depot", np.zeros(2)), dtype=float)[:2]
        self.phases = self._phases(run, truss)
        self.density, self.start, self.to_remove, self.work, self.wanted = self.phases[0][1:]
        self._phase = 0
        self.reveal = self._revealing(run, truss)
        self._shown: bytes | None = None  # the revealed density on show
        self.total = len(truss.slots)
        self._cells_key: bytes | None = None
        #: robot column -> when it failed (assemblers first, then deliverers)
        self.failed_at = {}
        for f in run.summary.get("failures") or ():
            kind = "assembler" if f["robot"].startswith("assembler") else "deliverer"
            k = int(f["robot"][len(kind):])
            self.failed_at[k if kind == "assembler" else self.na + k] = float(f["at"])
        self._build_figure(dpi)

    def _phases(self, run: Run, truss) -> list[tuple]:
        """(from when, density, standing at the start, to come out, slots to work on, slots
        of the structure being built): one
        phase, or in a run given a new target during the build (--switch-at) the build of the
        first structure, then the reconfiguration of what stood at the switch."""
        n = len(truss.slots)
        rebuild = run.reconfiguration
        if rebuild is None:
            return [(-np.inf, target_density(truss, run.dim), np.zeros(n, bool),
                     np.zeros(n, bool), n, np.ones(n, bool))]
        config = run.info.get("config", {})
        alpha = float(config.get("alpha", 1.0))
        switch_at = run.info.get("reconfiguration", {}).get("switch_at")
        phases = []
        if switch_at is not None:
            source = np.zeros(n, bool)
            source[list(rebuild.source_slots)] = True
            phases.append((-np.inf, rebuild.source_density(run.dim), np.zeros(n, bool),
                           np.zeros(n, bool), len(rebuild.source_slots), source))
            row = earlier_index(self.t, float(switch_at))
            rebuild = rebuild.at(frozenset(np.flatnonzero(self.tr["slot_placed"][row])
                                           .tolist()))
        kept = rebuild.mask(SlotKind.KEPT)
        phases.append((-np.inf if switch_at is None else float(switch_at),
                       rebuild.difference_density(run.dim, alpha), rebuild.mask(SlotKind.ADDED)
                       == 0, rebuild.mask(SlotKind.REMOVED), int((~kept).sum()),
                       kept | rebuild.mask(SlotKind.ADDED)))
        return phases

    def _enter_phase(self, tau: float) -> None:
        k = max(i for i, p in enumerate(self.phases) if p[0] <= tau)
        if k != self._phase:
            self._phase = k
            self.density, self.start, self.to_remove, self.work, self.wanted = \
                self.phases[k][1:]
            grid = density_grid(self.density, 120)[2]
            self.image.set_data(grid)
            self.image.set_clim(0.0, float(grid.max()))

    def _revealing(self, run: Run, truss) -> RevealedDensity | None:
        """Construction in order: the density is drawn as revealed at each frame (Fig. 7),
        from the placements in the trace and the assemblies' starts in events.jsonl."""
        if run.summary.get("order") != "connected":
            return None
        t_a = float(run.info.get("config", {}).get("assembly_time", 0.0))
        index = {s.key: k for k, s in enumerate(truss.slots)}
        self.begun = [(float(e["t"]), index[e["slot"]]) for e in run.events()
                      if e.get("event") == "assembling" and e.get("slot") in index]
        return RevealedDensity(self.density, BuildRules(truss, "connected"), t_a)

    def _show_revealed(self, tau: float, placed: np.ndarray) -> None:
        done = frozenset(np.flatnonzero(placed).tolist())
        starts = {k: t for t, k in self.begun if t <= tau}
        view = self.reveal.view(tau, done, starts)
        if view.key != self._shown:
            self.image.set_data(density_grid(view.density, 120)[2])
            self.image.set_clim(0.0, self._top)
            self._shown = view.key

    # -- figure --------------------------------------------------------------------------

    def _build_figure(self, dpi: float) -> None:
        w, h = self.size
        self.fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        fs = max(5.0, 7.0 * h / 480)
        self.fig.subplots_adjust(left=0.11, right=0.98, top=0.91, bottom=0.24)
        ax = self.ax = self.fig.add_subplot(1, 1, 1)
        self.image = draw_density(ax, self.density, resolution=120)
        self._top = float(self.image.get_array().max())  # (one colour scale for every frame)
        site = self.density.site
        ax.set_xlim(site.lower[0], site.upper[0])
        ax.set_ylim(site.lower[1], site.upper[1])
        ax.tick_params(labelsize=fs)
        ax.set_xlabel("x [m]", fontsize=fs, labelpad=1)
        ax.set_ylabel("y [m]", fontsize=fs, labelpad=1)
        self.regions = [Polygon(np.zeros((3, 2)), closed=True, fc=robot_colour(i), alpha=0.22,
                                ec="#333333", lw=0.8, zorder=2) for i in range(self.na)]
        for p in self.regions:
            ax.add_patch(p)
        edges = np.array(self.truss.edges, dtype=int).reshape(-1, 2)
        nodes = self.truss.nodes[:, :2]
        self.n_nodes = len(nodes)
        self.links = LineCollection(nodes[edges], zorder=3)
        ax.add_collection(self.links)
        self.hubs = ax.scatter(nodes[:, 0], nodes[:, 1], s=9 * fs / 7, zorder=4, lw=0.6)
        ax.scatter([self.depot[0]], [self.depot[1]], marker="D", s=40 * fs / 7, c="#222222",
                   zorder=5)
        scale = (fs / 7) ** 2
        self.asm = ax.scatter(np.zeros(self.na), np.zeros(self.na), marker="o", s=70 * scale,
                              lw=2.0, zorder=7,
                              edgecolors=[robot_colour(i) for i in range(self.na)])
        nd = self.n_robots - self.na
        self.dlv = ax.scatter(np.zeros(nd), np.zeros(nd), marker="s", s=45 * scale, lw=0.8,
                              edgecolors="#111111", zorder=6)
        self.title = self.fig.text(0.5, 0.965, "", ha="center", va="center", fontsize=fs + 1)
        states = self.tr["states"]
        handles = [Line2D([], [], color=BUILT, lw=2, label="built"),
                   Line2D([], [], color=TODO, lw=1, ls="--", label="not built"),
                   Line2D([], [], marker="D", ls="", color="#222222", label="depot")]
        if any(p[3].any() for p in self.phases):
            handles.insert(2, Line2D([], [], color=REMOVE, lw=2, label="to come out"))
        for kind, cols, marker in (("assembler", slice(0, self.na), "o"),
                                   ("deliverer", slice(self.na, None), "s")):
            codes = states[:, cols].ravel()
            if self.cov_t is not None:  # every robot is idle while the assemblers cover
                codes = np.append(codes, A_IDLE if kind == "assembler" else D_IDLE)
            if any((c < self.na) == (kind == "assembler") for c in self.failed_at):
                codes = np.append(codes, FAILED_CODE)
            for label, colour in legend_entries(kind, codes):
                handles.append(Line2D([], [], marker=marker, ls="", mfc=colour, mec="#111111",
                                      label=f"{kind[0].upper()}: {label}"))
        self.fig.legend(handles=handles, loc="lower center", ncol=5, fontsize=fs,
                        frameon=False, handletextpad=0.3, columnspacing=0.9)

    # -- state ---------------------------------------------------------------------------

    def state_at(self, tau: float) -> dict:
        """Positions, centres, state codes and placed slots at sim time tau."""
        tr, na = self.tr, self.na
        if self.cov_t is not None and tau < self.t[0]:
            a = lerp_rows(self.cov, self.cov_t, tau)[:, :2]
            d = np.tile(self.depot, (self.n_robots - na, 1))
            codes = np.array([A_IDLE] * na + [D_IDLE] * (self.n_robots - na))
            return {"positions": np.vstack([a, d]), "centres": a, "codes": codes,
                    "placed": self.start.copy()}
        i = earlier_index(self.t, tau)
        if "slot_placed" in tr:
            placed = tr["slot_placed"][i].astype(bool)
        elif "part_status" in tr:
            placed = tr["part_status"][i] == PLACED
        else:
            placed = np.zeros(self.total, dtype=bool)
        centres = tr["centres"][i][:, :2] if "centres" in tr else tr["positions"][i][:na, :2]
        codes = tr["states"][i].copy()
        for column, at in self.failed_at.items():  # (a failed robot is shown failed)
            if tau >= at:
                codes[column] = FAILED_CODE
        return {"positions": lerp_rows(tr["positions"], self.t, tau)[:, :2], "centres": centres,
                "codes": codes, "placed": placed}

    def draw(self, tau: float) -> None:
        s = self.state_at(tau)
        live = [i for i in range(self.na) if s["codes"][i] != FAILED_CODE]
        key = np.round(s["centres"][live], 6).tobytes()
        if key != self._cells_key:  # (the regions of the live assemblers: Fig. 5)
            site = self.density.site
            cells = dict(zip(live, voronoi_cells(site.lower, site.upper, s["centres"][live]),
                             strict=True))
            for i, poly in enumerate(self.regions):
                cell = cells.get(i, ())
                poly.set_xy(cell if len(cell) >= 3 else np.zeros((3, 2)))
            self._cells_key = key
        placed = s["placed"]
        if self.reveal is not None:
            self._show_revealed(tau, placed)
        if len(self.phases) > 1:
            self._enter_phase(tau)
        colour = np.where(placed, np.where(self.to_remove, REMOVE, BUILT),
                          np.where(self.wanted, TODO, "none"))
        built_edges, n = placed[self.n_nodes:], self.n_nodes
        self.links.set_colors(colour[n:].tolist())
        self.links.set_linewidths([2.0 if b else 0.7 for b in built_edges])
        self.links.set_linestyles(["-" if b else (0, (3, 2)) for b in built_edges])
        hubs = placed[:n]
        self.hubs.set_facecolors([c if b else "none" for c, b in zip(colour[:n], hubs,
                                                                        strict=True)])
        self.hubs.set_edgecolors(colour[:n].tolist())
        pos, codes, na = s["positions"], s["codes"], self.na
        self.asm.set_offsets(pos[:na])
        self.asm.set_facecolors([state_colour("assembler", c) for c in codes[:na]])
        self.dlv.set_offsets(pos[na:])
        self.dlv.set_facecolors([state_colour("deliverer", c) for c in codes[na:]])
        if len(self.phases) > 1 or self.start.any():
            done = int((placed != self.start).sum())
            self.title.set_text(f"{self.run.name}   t = {tau:.1f} s   parts in or out "
                                f"{done}/{self.work}")
        else:
            self.title.set_text(f"{self.run.name}   t = {tau:.1f} s   parts placed "
                                f"{int(placed.sum())}/{self.total}")

    def prepare(self) -> None:
        """Nothing to open: matplotlib's Agg canvas needs no display."""

    def frame(self, tau: float, video_time: float = 0.0) -> np.ndarray:
        self.draw(tau)
        self.canvas.draw()
        img = np.asarray(self.canvas.buffer_rgba())[:, :, :3]
        h, w = self.size[1], self.size[0]
        if img.shape[:2] != (h, w):  # dpi rounding: pad or crop to the exact size
            out = np.full((h, w, 3), 255, dtype=np.uint8)
            hh, ww = min(h, img.shape[0]), min(w, img.shape[1])
            out[:hh, :ww] = img[:hh, :ww]
            return out
        return img.copy()

    def close(self) -> None:
        self.fig.clear()


def snapshot(run_dir: str | os.PathLike, path: str | os.PathLike, t: float | None = None,
             size: tuple[int, int] = (1100, 800)) -> Path:
    """A PNG of a kinematic run at sim time ``t`` (default: the end), like the paper's figures."""
    run = open_run(run_dir)
    if run.kind != "kinematic":
        raise ConfigError(f"{run_dir}: snapshot draws kinematic runs; use render for physics")
    view = TopDown(run, size, dpi=130)
    tau = view.t1 if t is None else float(np.clip(t, view.t0, view.t1))
    view.draw(tau)
    return save_figure(view.fig, path)
