"""Fig. 9: the A-shaped bridge reconfigured into the M-shaped one (Sec. IV-C), 4 + 4:
partitioned by the difference density |phi_t2 - phi_t1| (Eq. 16), the redundant parts taken
out and carried to where the M is not filled yet.
"""

from __future__ import annotations

import csv
import io
import math
import shutil
import tempfile
from pathlib import Path

import numpy as np

from trussim.reproduce.context import Context
from trussim.reproduce.pictures import run_end, snapshot_grid
from trussim.reproduce.report import Claim, Section, Verdict

SOURCE, TARGET = "a-bridge", "m-bridge"
TEAM = 4


def _row(seed: int, s) -> dict:
    r = s.get("reconfiguration") or {}
    return {"seed": seed, "rebuild": bool(r), "completed": bool(s["completed"]),
            "time": float(s["construction_time"]), "spread": float(s["relative_spread"]),
            **{k: r.get(k) for k in ("kept", "moved", "returned", "from_depot", "taken_out")}}


def run(ctx: Context) -> Section:
    from trussim.reproduce.runs import kept_runs, write_records

    folder = ctx.figure_folder("fig9")
    runs = kept_runs(ctx, "fig9", {"structure": TARGET, "world": "kinematic",
                                   "assemblers": TEAM, "deliverers": TEAM, "order": "grounded"},
                     (("rebuild_from", (SOURCE, None)),))
    rows = [_row(r.seed, r.summary) for r in runs]
    _pictures(next(r.folder for r in runs if r.seed == 0 and r.params["rebuild_from"]), folder)
    write_records(folder / "fig9.csv", ("seed", "rebuild", "completed", "time", "spread", "kept",
                                        "moved", "returned", "from_depot", "taken_out"), rows)
    re = [r for r in rows if r["rebuild"]]
    scratch = [r for r in rows if not r["rebuild"]]
    done = sum(r["completed"] for r in re)
    reused = all(r["moved"] == r["taken_out"] and r["returned"] == 0 for r in re)

    def mean(rs: list[dict], k: str) -> float:
        return float(np.mean([r[k] for r in rs]))

    claims = (
        Claim("The A-shaped bridge is reconfigured into the M-shaped bridge by 4 + 4 robots",
              "Fig. 9(d-f)",
              f"{done}/{ctx.runs} complete, in {mean(re, 'time'):.0f} s (mean) against "
              f"{mean(scratch, 'time'):.0f} s for the M from nothing",
              Verdict.HOLDS if done == ctx.runs else Verdict.FAILS),
        Claim("The partitioning by the difference density gives new Voronoi regions of equal "
              "mass", "Fig. 9(c)",
              f"relative spread of the first coverage's masses: {mean(re, 'spread'):.3f} "
              f"(mean), worst {max(r['spread'] for r in re):.3f}",
              Verdict.HOLDS if max(r["spread"] for r in re) <= 0.05 else Verdict.FAILS),
        Claim("The delivering robots carry truss elements from the redundant truss to the "
              "region not yet filled", "Sec. IV-C",
              f"parts taken out {mean(re, 'taken_out'):.1f}, moved into the M "
              f"{mean(re, 'moved'):.1f}, returned to the depot {mean(re, 'returned'):.1f}, "
              f"from the depot {mean(re, 'from_depot'):.1f}, kept {mean(re, 'kept'):.0f} (means)",
              Verdict.HOLDS if reused else Verdict.FAILS),
    )
    return Section(
        "fig9", "Fig. 9: reconfiguration from the A to the M",
        f"`{SOURCE}` standing, reconfigured into `{TARGET}` (Algorithms 4-6), {TEAM} + {TEAM}, "
        f"kinematic, {ctx.runs} seeds; each M also built from nothing (order grounded, as a "
        f"reconfiguration builds; one `trussim sweep`, run folders kept in fig9/builds/runs/). "
        f"Pictures: seed 0. {ctx.machine}.", claims,
        ("fig9/fig9.png", "fig9/difference.png", "fig9/fig9.csv", "fig9/builds/results.csv"))


def _pictures(run_dir: Path, folder: Path) -> None:
    """(a) the A at the start, with the parts to come out, (d-f) the reconfiguration; the
    difference density and its partition (Fig. 9(c)) apart."""
    from trussim.render.plots import plot_run

    end = run_end(run_dir)
    snapshot_grid(run_dir, (0.0, 0.3 * end, 0.7 * end, end), folder / "fig9.png", 2)
    with tempfile.TemporaryDirectory() as tmp:
        plot_run(run_dir, Path(tmp) / "plots")
        shutil.copy(Path(tmp) / "plots" / "difference.png", folder / "difference.png")


PHYSICS_SOURCE, PHYSICS_TARGET = "a-bridge-3d", "m-bridge-3d"
PHYSICS_TIME = 12000.0


def run_physics(ctx: Context) -> Section:
    from trussim.reproduce.runs import completed, physics_runs, setting, video_frames

    runs = physics_runs(ctx, "fig9", {"structure": PHYSICS_TARGET,
                                      "rebuild_from": PHYSICS_SOURCE, "assemblers": TEAM,
                                      "deliverers": TEAM, "max_time": PHYSICS_TIME})
    folder = ctx.figure_folder("fig9")
    rc = [dict(r.summary.get("reconfiguration") or {}) for r in runs]
    first = float(rc[0].get("first_build_time", 0.0))
    end = float(runs[0].summary["construction_time"])
    video_frames(runs[0].folder, (first, first + 0.3 * (end - first),
                                  first + 0.7 * (end - first), math.inf),
                 folder / "fig9-physics.png", 2)
    keys = ("kept", "moved", "returned", "from_depot", "taken_out", "removals",
            "max_removal_drift_mm", "first_build_time")
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["seed", "completed", "time", "max_position_error_mm", *keys])
    for r, c in zip(runs, rc, strict=True):
        w.writerow([r.seed, r.summary["completed"], repr(r.summary["construction_time"]),
                    r.summary.get("max_position_error_mm"), *(c.get(k) for k in keys)])
    (folder / "fig9-physics.csv").write_text(out.getvalue(), encoding="utf-8")
    done = completed(runs)
    reused = all(c.get("moved") == c.get("taken_out") and c.get("returned") == 0 for c in rc)

    def mean(k: str) -> float:
        return float(np.mean([float(c.get(k) or 0.0) for c in rc]))

    times = [float(r.summary["construction_time"]) - float(c.get("first_build_time", 0.0))
             for r, c in zip(runs, rc, strict=True)]
    claims = (
        Claim("The A-shaped bridge is reconfigured into the M-shaped bridge by 4 + 4 robots",
              "Fig. 9(d-f)",
              f"{done}/{ctx.runs} complete: the A stands at {mean('first_build_time'):.0f} s "
              f"and the M {np.mean(times):.0f} s later (means); worst position error "
              f"{max(float(r.summary.get('max_position_error_mm') or 0) for r in runs):.3f} mm",
              Verdict.HOLDS if done == ctx.runs else Verdict.FAILS),
        Claim("The delivering robots carry truss elements from the redundant truss to the "
              "region not yet filled", "Sec. IV-C",
              f"parts taken out {mean('taken_out'):.1f}, moved into the M {mean('moved'):.1f}, "
              f"returned to the depot {mean('returned'):.1f}, from the depot "
              f"{mean('from_depot'):.1f}, kept {mean('kept'):.0f} (means); worst drift of a "
              f"standing part during a removal {max(mean('max_removal_drift_mm'), 0):.3f} mm "
              "(mean of the runs' worst)",
              Verdict.HOLDS if reused else Verdict.FAILS),
    )
    return Section(
        "fig9-physics", "Fig. 9 in MuJoCo: reconfiguration from the A to the M",
        setting(runs, f"trussim build {PHYSICS_TARGET} --from {PHYSICS_SOURCE} --world physics "
                      f"--assemblers {TEAM} --deliverers {TEAM} --max-time {PHYSICS_TIME:g}",
                ctx) + " The A is built first, then reconfigured; pictures: the A standing, "
        "30 % and 70 % of the way, the M.", claims,
        ("fig9/fig9-physics.png", "fig9/fig9-physics.csv"))
