"""Figs. 5-6: one of 4 assembling robots fails during the build (the paper: at time 500);
its neighbours take its region over and finish (Fig. 5's snapshots), and the cost H rises
at the failure and settles down again under the equal-mass controller (Fig. 6).

Kinematic world, the Sec. III bridge, 4 + 4, T_a = 20 s (a build of about 1000 s, so that
500 s falls mid-way), one spare part of each type (the failed robot's part is lost).
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from trussim.reproduce.context import Context
from trussim.reproduce.pictures import snapshot_grid
from trussim.reproduce.report import Claim, Section, Verdict

STRUCTURE = "a-bridge-plain"
TEAM = 4
ASSEMBLY_TIME = 20.0
FAIL_AT = 500.0
FAILURE = f"assembler:1@{FAIL_AT:g}"
#: H counts as settled again once it is back within this of where it was before the failure
SETTLED = 1e-3


def _row(r) -> dict:
    """One kept build, with or without the failure: its figures and H over time."""
    s, tr = r.summary, r.trace()
    return {"seed": r.seed, "fail": r.params["failures"] != "none",
            "completed": bool(s["completed"]), "time": float(s["construction_time"]),
            "lost": s["parts_lost"], "t": tr["t"], "H": tr["H"]}


def recovery(t: np.ndarray, H: np.ndarray, fail_at: float = FAIL_AT
             ) -> tuple[float, float, float]:
    """(H just before the failure, its peak after, seconds until it is back within
    SETTLED of the first; inf if never)."""
    before = float(H[t < fail_at][-1])
    after = t >= fail_at
    peak = float(H[after].max())
    back = np.flatnonzero(after & (before + SETTLED >= H) & (t > t[after][np.argmax(H[after])]))
    return before, peak, float(t[back[0]] - fail_at) if back.size else float("inf")


def run(ctx: Context) -> Section:
    from trussim.reproduce.runs import kept_runs

    folder = ctx.figure_folder("fig5")
    six = ctx.figure_folder("fig6")
    runs = kept_runs(ctx, "fig5", {"structure": STRUCTURE, "world": "kinematic",
                                   "assemblers": TEAM, "deliverers": TEAM,
                                   "assembly_time": ASSEMBLY_TIME, "spares": 1},
                     (("failures", (FAILURE, "none")),))
    rows = [_row(r) for r in runs]
    run0 = runs[0].folder  # (seed 0 with the failure, for the snapshots)
    failed = [r for r in rows if r["fail"]]
    plain = {r["seed"]: r for r in rows if not r["fail"]}
    rec = [recovery(r["t"], r["H"]) for r in failed]
    # (the paper's (a)-(c): before, just after and long after the failure)
    snapshot_grid(run0, (FAIL_AT - 10.0, FAIL_AT + 5.0, FAIL_AT + 200.0), folder / "fig5.png", 3)
    _plot_cost(failed, six / "fig6.png")
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["seed", "completed", "time_s", "time_without_failure_s", "parts_lost",
                "H_before", "H_peak", "settle_s"])
    for r, (b, p, s) in zip(failed, rec, strict=True):
        w.writerow([r["seed"], r["completed"], repr(r["time"]), repr(plain[r["seed"]]["time"]),
                    r["lost"], repr(b), repr(p), repr(s)])
    (six / "fig6.csv").write_text(out.getvalue(), encoding="utf-8")
    done = sum(r["completed"] for r in failed)
    cost = np.mean([r["time"] / plain[r["seed"]]["time"] for r in failed])
    claims = _claims(done, ctx.runs, FAIL_AT, rec, f"they take {cost:.2f} times as long as "
                     "without the failure (mean)")
    return Section(
        "fig5", "Figs. 5-6: an assembling robot fails",
        f"`{STRUCTURE}`, {TEAM} + {TEAM}, T_a = {ASSEMBLY_TIME:g} s, `--fail {FAILURE} --spares "
        f"1`, {ctx.runs} seeds, each also built without the failure. Fig. 5: seed 0 before, "
        f"just after and long after the failure; Fig. 6: H over the builds (one `trussim "
        f"sweep`, run folders kept in fig5/builds/runs/). {ctx.machine}.",
        claims, ("fig5/fig5.png", "fig6/fig6.png", "fig6/fig6.csv", "fig5/builds/results.csv"))


def _claims(done: int, runs: int, fail_at: float, rec: list[tuple[float, float, float]],
            took: str) -> tuple[Claim, ...]:
    """Fig. 5's and Fig. 6's claims from the builds with the failure (`took`: their time)."""
    settle = [s for _, _, s in rec]
    rose = all(p > b for b, p, _ in rec)
    return (
        Claim("The neighbouring robots adapt their Voronoi regions to fill the region of the "
              "failed robot while continuing construction, and finish it", "Fig. 5",
              f"{done}/{runs} builds complete with assembler 1 failing at {fail_at:g} s; "
              f"{took}", Verdict.HOLDS if done == runs else Verdict.FAILS),
        Claim("At the failure the cost rises, and settles down under the equal-mass "
              "partitioning controller", "Fig. 6",
              f"H rises in {sum(p > b for b, p, _ in rec)}/{runs} runs (peak "
              f"{np.mean([p for _, p, _ in rec]):.3f} from {np.mean([b for b, _, _ in rec]):.2g}"
              f"), and is back within {SETTLED:g} of its level before in "
              f"{np.median(settle):.1f} s (median; worst {max(settle):.1f} s)",
              Verdict.HOLDS if rose and np.isfinite(max(settle)) else Verdict.FAILS),
    )


#: the physics build of a-bridge-3d 4 + 4 takes about 1900 s: the failure falls mid-way
PHYSICS_STRUCTURE = "a-bridge-3d"
PHYSICS_FAIL_AT = 900.0
PHYSICS_FAILURE = f"assembler:1@{PHYSICS_FAIL_AT:g}"
PHYSICS_TIME = 9000.0


def run_physics(ctx: Context) -> Section:
    from trussim.reproduce.runs import completed, mean_of, physics_runs, setting, video_frames

    runs = physics_runs(ctx, "fig5", {"structure": PHYSICS_STRUCTURE, "assemblers": TEAM,
                                      "deliverers": TEAM, "spares": 1,
                                      "failures": PHYSICS_FAILURE, "max_time": PHYSICS_TIME})
    folder, six = ctx.figure_folder("fig5"), ctx.figure_folder("fig6")
    traces = [r.trace() for r in runs]
    rec = [recovery(tr["t"], tr["H"], PHYSICS_FAIL_AT) for tr in traces]
    video_frames(runs[0].folder, (PHYSICS_FAIL_AT - 10.0, PHYSICS_FAIL_AT + 30.0, math.inf),
                 folder / "fig5-physics.png", 3)
    _plot_cost([{"seed": r.seed, "t": tr["t"], "H": tr["H"]} for r, tr in
                zip(runs, traces, strict=True)], six / "fig6-physics.png", PHYSICS_FAIL_AT)
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["seed", "completed", "time_s", "parts_lost", "H_before", "H_peak", "settle_s"])
    for r, (b, p, s) in zip(runs, rec, strict=True):
        w.writerow([r.seed, r.summary["completed"], repr(r.summary["construction_time"]),
                    r.summary["parts_lost"], repr(b), repr(p), repr(s)])
    (six / "fig6-physics.csv").write_text(out.getvalue(), encoding="utf-8")
    claims = _claims(completed(runs), ctx.runs, PHYSICS_FAIL_AT, rec,
                     f"in {mean_of(runs, 'construction_time'):.0f} s (mean); parts lost "
                     f"{mean_of(runs, 'parts_lost'):.1f} (mean; what the robot held)")
    return Section(
        "fig5-physics", "Figs. 5-6 in MuJoCo: an assembling robot fails",
        setting(runs, f"trussim build {PHYSICS_STRUCTURE} --world physics --assemblers {TEAM} "
                      f"--deliverers {TEAM} --spares 1 --fail {PHYSICS_FAILURE} --max-time "
                      f"{PHYSICS_TIME:g}", ctx) +
        " Fig. 5: 10 s before, 30 s after the failure, and the end.", claims,
        ("fig5/fig5-physics.png", "fig6/fig6-physics.png", "fig6/fig6-physics.csv"))


def _plot_cost(failed: list[dict], path: Path, fail_at: float = FAIL_AT) -> None:
    from matplotlib.figure import Figure

    from trussim.render.figures import save_figure

    fig = Figure(figsize=(7.0, 4.0), dpi=100)
    ax = fig.add_subplot(1, 1, 1)
    for r in failed:
        ax.plot(r["t"], np.maximum(r["H"], 1e-8), lw=0.8 if r["seed"] else 1.6,
                color="#d62728" if r["seed"] == 0 else "#999999", alpha=1 if r["seed"] == 0
                else 0.6)
    ax.axvline(fail_at, ls=":", color="black", label=f"failure at {fail_at:g} s")
    ax.set_yscale("log")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("cost H")
    ax.set_title("cost H over the build (seed 0 red, the others grey)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)
