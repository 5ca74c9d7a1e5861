"""Fig. 9: the A-shaped bridge reconfigured into the M-shaped one (Sec. IV-C), 4 + 4:
partitioned by the difference density |phi_t2 - phi_t1| (Eq. 16), the redundant parts taken
out and carried to where the M is not filled yet.
"""

from __future__ import annotations

import csv
import io
import shutil
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from trussim.reproduce.context import Context
from trussim.reproduce.pictures import run_end, snapshot_grid
from trussim.reproduce.report import Claim, Section, Verdict

SOURCE, TARGET = "a-bridge", "m-bridge"
TEAM = 4


def _build(job: tuple[int, bool]) -> dict:
    import trussim

    seed, rebuild = job
    s = trussim.build(TARGET, rebuild_from=SOURCE if rebuild else None, assemblers=TEAM,
                      deliverers=TEAM, order="grounded", seed=seed)
    r = s.get("reconfiguration") or {}
    return {"seed": seed, "rebuild": rebuild, "completed": bool(s["completed"]),
            "time": float(s["construction_time"]), "spread": float(s["relative_spread"]),
            **{k: r.get(k) for k in ("kept", "moved", "returned", "from_depot", "taken_out")}}


def run(ctx: Context) -> Section:
    import trussim

    folder = ctx.figure_folder("fig9")
    jobs = [(s, rb) for rb in (True, False) for s in range(ctx.runs)]
    with ProcessPoolExecutor(ctx.workers) as pool:
        rows = list(pool.map(_build, jobs))
    run0 = folder / "run-s0"
    trussim.build(TARGET, rebuild_from=SOURCE, assemblers=TEAM, deliverers=TEAM, seed=0,
                  out=run0)
    _pictures(run0, folder)
    keys = ("seed", "rebuild", "completed", "time", "spread", "kept", "moved", "returned",
            "from_depot", "taken_out")
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(keys)
    for r in rows:
        w.writerow([repr(r[k]) if isinstance(r[k], float) else r[k] for k in keys])
    (folder / "fig9.csv").write_text(out.getvalue(), encoding="utf-8")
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
        f"reconfiguration builds). Pictures: seed 0. {ctx.machine}.", claims,
        ("fig9/fig9.png", "fig9/difference.png", "fig9/fig9.csv", "fig9/run-s0"))


def _pictures(run_dir: Path, folder: Path) -> None:
    """(a) the A at the start, with the parts to come out, (d-f) the reconfiguration; the
    difference density and its partition (Fig. 9(c)) apart."""
    from trussim.render.plots import plot_run

    end = run_end(run_dir)
    snapshot_grid(run_dir, (0.0, 0.3 * end, 0.7 * end, end), folder / "fig9.png", 2)
    with tempfile.TemporaryDirectory() as tmp:
        plot_run(run_dir, Path(tmp) / "plots")
        shutil.copy(Path(tmp) / "plots" / "difference.png", folder / "difference.png")
