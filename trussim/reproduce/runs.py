"""The builds of the report's figures: run through `trussim sweep` with their run folders
kept (a reproduction stopped part-way resumes where it stopped, and one run again builds
nothing), read back from those folders; snapshots of a physics run are its build video's
frames.

The physics rows build `a-bridge-3d` and its kin (the paper's Sec. IV structures in 3D),
with fewer runs than the kinematic rows: each is minutes of MuJoCo.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trussim.reproduce.context import Context

#: the folder, inside a figure's, of its physics sweep (results table and run folders)
SWEEP = "physics-sweep"
#: ... and of its kinematic builds
BUILDS = "builds"
#: snapshot size, as the build video's frames
FRAME = (640, 480)


def write_records(path: Path, keys: Sequence[str], records: Iterable[Mapping]) -> None:
    """A figure's table of `records` by `keys`, floats in full (`repr`: the CSV holds the
    numbers the report quotes, not roundings of them)."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(keys)
    for r in records:
        w.writerow([repr(r[k]) if isinstance(r[k], float) else r[k] for k in keys])
    path.write_text(out.getvalue(), encoding="utf-8")


@dataclass(frozen=True)
class KeptRun:
    """One kept build: its sweep parameters, seed, summary and run folder."""

    params: Mapping[str, object]
    seed: int
    summary: Mapping[str, object]
    folder: Path

    @property
    def wall_s(self) -> float:
        """The wall seconds the build took (its timing.json), whenever it ran."""
        import json

        return float(json.loads((self.folder / "timing.json").read_text())["wall_s"])

    def trace(self) -> dict[str, np.ndarray]:
        from trussim.envs.trace import read_trace

        return read_trace(self.folder / "trace.npz")


def kept_runs(ctx: Context, fig: str, fixed: Mapping[str, object],
              grid: Sequence[tuple[str, tuple]] = (), lists: Sequence[tuple[str, tuple]] = (),
              folder: str = BUILDS) -> list[KeptRun]:
    """The figure's builds (`fixed`, `grid` and `lists` over ctx.runs seeds), run or resumed
    through the sweep engine into <fig>/<folder>, in the sweep's order."""
    from trussim.sweeps.engine import run_sweep
    from trussim.sweeps.spec import SweepSpec

    spec = SweepSpec(dict(fixed), tuple(grid), tuple(lists), tuple(range(ctx.runs)),
                     keep_runs=True)
    where = ctx.figure_folder(fig) / folder
    rows = run_sweep(spec, where, workers=ctx.workers)
    return [KeptRun(dict(r.point.params), r.point.seed, r.summary,
                    where / str(r.summary["run"])) for r in rows]


def physics_runs(ctx: Context, fig: str, fixed: Mapping[str, object],
                 grid: Sequence[tuple[str, tuple]] = ()) -> list[KeptRun]:
    """A figure's physics row: its builds in MuJoCo, into <fig>/physics-sweep."""
    return kept_runs(ctx, fig, {"world": "physics", **fixed}, grid, folder=SWEEP)


def video_frames(run_dir: Path, times: Sequence[float], path: Path, columns: int) -> None:
    """The build video's frames at `times` (the overview camera, as `trussim render` draws
    them; a time past the record's end is its last frame), `columns` to a row, as one PNG."""
    import imageio.v3 as iio

    from trussim.render.movie import open_source
    from trussim.render.runs import open_run

    source = open_source(open_run(run_dir), FRAME, "overview", "fast")
    try:
        source.prepare()
        frames = [source.frame(float(min(max(t, source.t0), source.t1)))[..., :3]
                  for t in times]
    finally:
        source.close()
    rows = [np.concatenate(frames[i:i + columns], axis=1)
            for i in range(0, len(frames), columns)]
    width = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0)), constant_values=255)
            for r in rows]
    iio.imwrite(path, np.concatenate(rows, axis=0))


def mean_of(runs: Sequence[KeptRun], key: str) -> float:
    return float(np.mean([float(r.summary[key]) for r in runs]))


def completed(runs: Sequence[KeptRun]) -> int:
    return sum(bool(r.summary.get("completed")) for r in runs)


def setting(runs: Sequence[KeptRun], command: str, ctx: Context) -> str:
    """The section's first paragraph for a physics row: what ran and where."""
    return (f"Physics world (MuJoCo), {ctx.runs} seeds: `{command}` (through `trussim sweep`, "
            f"run folders kept in `{SWEEP}/runs/`; the builds' own wall times, from their "
            f"timing.json, sum to {sum(r.wall_s for r in runs):.0f} s). Snapshots: frames of "
            f"seed 0's build video. {ctx.machine}.")
