"""Figs. 5-6: one of 4 assembling robots fails during the build (the paper: at time 500);
its neighbours take its region over and finish (Fig. 5's snapshots), and the cost H rises
at the failure and settles down again under the equal-mass controller (Fig. 6).

Kinematic world, the Sec. III bridge, 4 + 4, T_a = 20 s (a build of about 1000 s, so that
500 s falls mid-way), one spare part of each type (the failed robot's part is lost).
"""

from __future__ import annotations

import csv
import io
from concurrent.futures import ProcessPoolExecutor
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


def _build(job: tuple[int, bool]) -> dict:
    """One build, with or without the failure: its figures and H over time."""
    from trussim.envs.failures import parse_failure
    from trussim.envs.kinematic import KinematicConfig, KinematicWorld
    from trussim.models.truss import load_structure

    seed, fail = job
    cfg = KinematicConfig(assemblers=TEAM, deliverers=TEAM, assembly_time=ASSEMBLY_TIME,
                          spares=1, failures=(parse_failure(FAILURE),) if fail else ())
    result = KinematicWorld(load_structure(STRUCTURE), cfg, np.random.default_rng(seed)).run()
    s = result.summary
    return {"seed": seed, "fail": fail, "completed": bool(s["completed"]),
            "time": float(s["construction_time"]), "lost": s["parts_lost"],
            "t": result.trace["t"], "H": result.trace["H"]}


def recovery(t: np.ndarray, H: np.ndarray) -> tuple[float, float, float]:
    """(H just before the failure, its peak after, seconds until it is back within
    SETTLED of the first; inf if never)."""
    before = float(H[t < FAIL_AT][-1])
    after = t >= FAIL_AT
    peak = float(H[after].max())
    back = np.flatnonzero(after & (before + SETTLED >= H) & (t > t[after][np.argmax(H[after])]))
    return before, peak, float(t[back[0]] - FAIL_AT) if back.size else float("inf")


def run(ctx: Context) -> Section:
    import trussim

    folder = ctx.figure_folder("fig5")
    six = ctx.figure_folder("fig6")
    jobs = [(s, fail) for fail in (True, False) for s in range(ctx.runs)]
    with ProcessPoolExecutor(ctx.workers) as pool:
        rows = list(pool.map(_build, jobs))
    run0 = folder / "run-s0"  # (seed 0's run folder, for the snapshots)
    trussim.build(STRUCTURE, assemblers=TEAM, deliverers=TEAM, assembly_time=ASSEMBLY_TIME,
                  spares=1, seed=0, failures=[FAILURE], out=run0)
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
    settle = [s for _, _, s in rec]
    rose = all(p > b for b, p, _ in rec)
    claims = (
        Claim("The neighbouring robots adapt their Voronoi regions to fill the region of the "
              "failed robot while continuing construction, and finish it", "Fig. 5",
              f"{done}/{ctx.runs} builds complete with assembler 1 failing at {FAIL_AT:g} s; "
              f"they take {cost:.2f} times as long as without the failure (mean)",
              Verdict.HOLDS if done == ctx.runs else Verdict.FAILS),
        Claim("At the failure the cost rises, and settles down under the equal-mass "
              "partitioning controller", "Fig. 6",
              f"H rises in {sum(p > b for b, p, _ in rec)}/{ctx.runs} runs (peak "
              f"{np.mean([p for _, p, _ in rec]):.3f} from {np.mean([b for b, _, _ in rec]):.2g}"
              f"), and is back within {SETTLED:g} of its level before in "
              f"{np.median(settle):.1f} s (median; worst {max(settle):.1f} s)",
              Verdict.HOLDS if rose and np.isfinite(max(settle)) else Verdict.FAILS),
    )
    return Section(
        "fig5", "Figs. 5-6: an assembling robot fails",
        f"`{STRUCTURE}`, {TEAM} + {TEAM}, T_a = {ASSEMBLY_TIME:g} s, `--fail {FAILURE} --spares "
        f"1`, {ctx.runs} seeds, each also built without the failure. Fig. 5: seed 0 before, "
        f"just after and long after the failure; Fig. 6: H over the builds. {ctx.machine}.",
        claims, ("fig5/fig5.png", "fig6/fig6.png", "fig6/fig6.csv", "fig5/run-s0"))


def _plot_cost(failed: list[dict], path: Path) -> None:
    from matplotlib.figure import Figure

    from trussim.render.figures import save_figure

    fig = Figure(figsize=(7.0, 4.0), dpi=100)
    ax = fig.add_subplot(1, 1, 1)
    for r in failed:
        ax.plot(r["t"], np.maximum(r["H"], 1e-8), lw=0.8 if r["seed"] else 1.6,
                color="#d62728" if r["seed"] == 0 else "#999999", alpha=1 if r["seed"] == 0
                else 0.6)
    ax.axvline(FAIL_AT, ls=":", color="black", label=f"failure at {FAIL_AT:g} s")
    ax.set_yscale("log")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("cost H")
    ax.set_title("cost H over the build (seed 0 red, the others grey)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)
