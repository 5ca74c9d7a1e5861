"""Time plots of one run folder (kinematic or physics): :func:`plot_run`.

* ``masses.png``: each assembler's normalised region mass over the whole build (the
  partition is live: Algorithm 2), with the equal share (1 with the masses normalised as in
  Eq. 5: the target of equal-mass coverage) and the end of the first coverage;
* ``demand.png``: each assembler's demanding mass D_i (Sec. II-B, mass units) over the build
  (a reconfiguration: both, Delta M^a and Delta M^d of Eqs. 17-18),
  like the paper's Fig. 2;
* ``cost.png``: the coverage cost H of the team over the build (the paper's Fig. 6);
  robot failures are marked on it and on ``masses.png`` (where a failed robot's line ends);
* ``centres.png``: the virtual centres' x and y over the build;
* ``parts_placed.png``: parts placed over time;
* ``difference.png`` (a reconfiguration): the difference density of Eq. 16 and the regions it
  was partitioned into (the paper's Fig. 9(c)).

The first three need ``trace.npz`` (a kinematic run, or a physics run that writes one); parts
placed comes from ``trace.npz`` or ``states.npz``. A plot whose data the folder lacks is
skipped and reported, never drawn empty.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from trussim.errors import ConfigError
from trussim.render.figures import robot_colour, save_figure
from trussim.render.runs import PLACED, Run, open_run

PLOTS = ("masses.png", "demand.png", "cost.png", "centres.png", "parts_placed.png")


@dataclass
class PlotResult:
    written: list[Path] = field(default_factory=list)
    skipped: dict[str, str] = field(default_factory=dict)
    """File name -> why it was not drawn."""


def _figure(title: str, ylabel: str, xlabel: str = "time [s]"):
    fig = Figure(figsize=(6.4, 3.8), dpi=110)
    ax = fig.add_subplot(1, 1, 1)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, lw=0.3, alpha=0.6)
    return fig, ax


def _finish(fig: Figure, ax, path: Path, legend: bool = True) -> Path:
    if legend and ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, ncol=2 if len(ax.lines) > 6 else 1, loc="best")
    fig.tight_layout()
    return save_figure(fig, path)


def _first_coverage_end(run: Run, ax) -> None:
    end = run.summary.get("coverage_time")
    if end:
        ax.axvline(float(end), color="#888888", ls=":", lw=1.0, label="first coverage ends")


def _failures(run: Run, ax) -> None:
    """A line at each robot failure (Sec. IV-A), named."""
    for n, f in enumerate(run.summary.get("failures") or ()):
        ax.axvline(float(f["at"]), color="#b22222", ls="--", lw=0.9,
                   label="failure" if n == 0 else None)
        ax.annotate(f["robot"], (float(f["at"]), 1.0), xycoords=("data", "axes fraction"),
                    xytext=(2, -10), textcoords="offset points", fontsize=6, color="#b22222")


def _masses(run: Run, trace: dict, path: Path) -> Path:
    m = np.array(trace["masses"], dtype=float)
    t = np.asarray(trace["t"], dtype=float)
    for f in run.summary.get("failures") or ():  # (a failed robot's region is no one's)
        if f["robot"].startswith("assembler"):
            m[t > float(f["at"]), int(f["robot"][len("assembler"):])] = np.nan
    fig, ax = _figure(f"{run.name}: region masses", "normalised mass M_i")
    for i in range(m.shape[1]):
        ax.step(t, m[:, i], where="post", color=robot_colour(i), lw=1.2,
                label=f"assembler {i}")
    ax.axhline(1.0, color="#444444", ls="--", lw=1.0, label="equal share (1)")
    _first_coverage_end(run, ax)
    _failures(run, ax)
    return _finish(fig, ax, path)


def _demand(run: Run, trace: dict, path: Path) -> Path:
    d = np.asarray(trace["demand"], dtype=float)
    t = np.asarray(trace["t"], dtype=float)
    removal = np.asarray(trace.get("removal_demand", np.zeros_like(d)), dtype=float)
    if not removal.any():
        fig, ax = _figure(f"{run.name}: demanding mass per assembler", "demand D_i [mass units]")
        for i in range(d.shape[1]):
            ax.step(t, d[:, i], where="post", color=robot_colour(i), lw=1.2,
                    label=f"assembler {i}")
        return _finish(fig, ax, path)
    # a reconfiguration: Delta M^a solid, Delta M^d dashed (Eqs. 17-18)
    fig, ax = _figure(f"{run.name}: demanding masses per assembler",
                      "Delta M^a (solid), Delta M^d (dashed) [mass units]")
    for i in range(d.shape[1]):
        ax.step(t, d[:, i], where="post", color=robot_colour(i), lw=1.2, label=f"assembler {i}")
        ax.step(t, removal[:, i], where="post", color=robot_colour(i), lw=1.0, ls="--")
    _failures(run, ax)
    return _finish(fig, ax, path)


def _cost(run: Run, trace: dict, path: Path) -> Path:
    h = np.asarray(trace["H"], dtype=float)
    t = np.asarray(trace["t"], dtype=float)
    fig, ax = _figure(f"{run.name}: coverage cost H of the team", "H")
    ax.step(t, h, where="post", color="#1f3b73", lw=1.5, label="H")
    _first_coverage_end(run, ax)
    _failures(run, ax)
    return _finish(fig, ax, path)


def _centres(run: Run, trace: dict, path: Path) -> Path:
    c = np.asarray(trace["centres"], dtype=float)
    t = np.asarray(trace["t"], dtype=float)
    fig, ax = _figure(f"{run.name}: virtual centres", "position [m]")
    for i in range(c.shape[1]):
        ax.plot(t, c[:, i, 0], color=robot_colour(i), lw=1.2, label=f"assembler {i} x")
        ax.plot(t, c[:, i, 1], color=robot_colour(i), lw=1.2, ls="--", label=f"{i} y")
    _first_coverage_end(run, ax)
    return _finish(fig, ax, path)


def _placed(run: Run, t: np.ndarray, placed: np.ndarray, path: Path) -> Path:
    total = int(run.summary.get("parts_required") or 0)
    fig, ax = _figure(f"{run.name}: parts placed", "parts placed")
    ax.step(t, placed, where="post", color="#2a7f3f", lw=1.6, label="placed")
    if total:
        ax.axhline(total, color="#444444", ls="--", lw=1.0, label=f"required ({total})")
    return _finish(fig, ax, path)


def _placed_series(run: Run, trace: dict | None) -> tuple[np.ndarray, np.ndarray] | None:
    if run.kind == "physics":
        st = run.states()
        return st.t, np.asarray(st.parts_placed)
    if trace is None:
        return None
    if "slot_placed" in trace:
        return trace["t"], trace["slot_placed"].sum(axis=1)
    if "part_status" in trace:
        return trace["t"], (trace["part_status"] == PLACED).sum(axis=1)
    return None


def plot_run(run_dir: str | os.PathLike, out_dir: str | os.PathLike) -> PlotResult:
    """Write the PNGs of :data:`PLOTS` that the run folder has data for into ``out_dir``."""
    run = open_run(run_dir)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a folder")
    trace = run.trace()
    placed = _placed_series(run, trace)  # reads states.npz of a physics run: checked first
    out.mkdir(parents=True, exist_ok=True)
    result = PlotResult()
    jobs = (("masses.png", ("masses", "t"), _masses),
            ("demand.png", ("demand", "t"), _demand),
            ("cost.png", ("H", "t"), _cost),
            ("centres.png", ("centres", "t"), _centres))
    for name, keys, draw in jobs:
        missing = [k for k in keys if trace is None or k not in trace]
        if missing:
            where = "no trace.npz" if trace is None else f"trace.npz lacks {', '.join(missing)}"
            result.skipped[name] = where
        elif len(trace[keys[0]]) == 0:
            result.skipped[name] = f"{keys[0]} is empty"
        else:
            result.written.append(draw(run, trace, out / name))
    if placed is None:
        result.skipped["parts_placed.png"] = "no record of placed parts"
    else:
        result.written.append(_placed(run, *placed, out / "parts_placed.png"))
    if run.reconfiguration is not None and trace is not None and "centres" in trace:
        result.written.append(_difference(run, trace, out / "difference.png"))
    return result


def _difference(run: Run, trace: dict, path: Path) -> Path:
    """A reconfiguration (Fig. 9(c)): the difference density it was partitioned by and the
    regions once the first coverage had ended (with --switch-at: once the new target was
    given and the team had partitioned again, 30 s on)."""
    from trussim.render.figures import plot_partition

    rb = run.reconfiguration
    alpha = float(run.info.get("config", {}).get("alpha", 1.0))
    t = np.asarray(trace["t"], dtype=float)
    switch_at = run.info.get("reconfiguration", {}).get("switch_at")
    when = float(run.summary.get("coverage_time") or 0.0) if switch_at is None else \
        float(switch_at) + 30.0
    row = min(int(np.searchsorted(t, when, side="right")) - 1, len(t) - 1)
    if switch_at is not None:
        placed = np.asarray(trace["slot_placed"])[int(np.searchsorted(t, float(switch_at)))]
        rb = rb.at(frozenset(np.flatnonzero(placed).tolist()))
    centres = np.asarray(trace["centres"])[max(row, 0)][:, :2]
    masses = np.asarray(trace["masses"])[max(row, 0)]
    return plot_partition(rb.difference_density(run.dim, alpha), centres, masses, path,
                          title=f"{run.name}: |phi_t2 - phi_t1| (Eq. 16) and the regions at "
                                f"t = {t[max(row, 0)]:.1f} s")
