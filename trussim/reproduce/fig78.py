"""Figs. 7-8: construction in order (Sec. IV-B). 2 + 2 robots build the bridge from its lower
left corner (`a-bridge-corner`, `--order connected`), partitioning by the density revealed
as the structure grows; the cost H stays almost flat though phi_t changes (Fig. 8(a)), and
the two masses stay almost identical (Fig. 8(b)).

The ablation of the cause the paper names ("the controller incorporates the time varying
density function"): the same builds without Eq. 12's feed-forward F_i.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from trussim.reproduce.context import Context
from trussim.reproduce.pictures import run_end, snapshot_grid
from trussim.reproduce.report import Claim, Section, Verdict

STRUCTURE = "a-bridge-corner"
TEAM = 2
#: "almost flat" and "almost identical", as this report judges them
FLAT_H = 0.01
EQUAL_MASSES = 0.05


def _measures(summary, trace) -> dict:
    """H and the spread of the masses once the first coverage has settled."""
    after = trace["t"] > summary["coverage_time"] + 1e-9
    m = trace["masses"][after]
    spread = (m.max(axis=1) - m.min(axis=1)) / m.mean(axis=1)
    return {"completed": bool(summary["completed"]),
            "time": float(summary["construction_time"]),
            "H_max": float(trace["H"][after].max()), "H_mean": float(trace["H"][after].mean()),
            "spread_max": float(spread.max()), "spread_q95": float(np.quantile(spread, 0.95)),
            "t": trace["t"], "H": trace["H"], "masses": trace["masses"]}


def run(ctx: Context) -> Section:
    from trussim.reproduce.runs import kept_runs, write_records

    seven, eight = ctx.figure_folder("fig7"), ctx.figure_folder("fig8")
    runs = kept_runs(ctx, "fig7", {"structure": STRUCTURE, "world": "kinematic",
                                   "assemblers": TEAM, "deliverers": TEAM,
                                   "order": "connected"}, (("feed_forward", (True, False)),))
    rows = [{"seed": r.seed, "feed_forward": r.params["feed_forward"],
             **_measures(r.summary, r.trace())} for r in runs]
    run0 = runs[0].folder  # (seed 0, with F_i)
    end = run_end(run0)
    snapshot_grid(run0, (0.15 * end, 0.5 * end, end), seven / "fig7.png", 3)
    on = [r for r in rows if r["feed_forward"]]
    off = [r for r in rows if not r["feed_forward"]]
    _plot(on[0], eight / "fig8.png")
    write_records(eight / "fig8.csv", ("seed", "feed_forward", "completed", "time", "H_max",
                                       "H_mean", "spread_max", "spread_q95"), rows)
    done = sum(r["completed"] for r in on)

    def mean(rs: list[dict], k: str) -> float:
        return float(np.mean([r[k] for r in rs]))

    flat = max(r["H_max"] for r in on)
    claims = (
        Claim("Two assembling robots build the bridge from the lower left corner, the "
              "density revealed as the structure grows", "Fig. 7",
              f"{done}/{ctx.runs} builds complete, in {mean(on, 'time'):.0f} s (mean)",
              Verdict.HOLDS if done == ctx.runs else Verdict.FAILS),
        Claim("The cost function is almost flat even though phi_t changes during "
              "construction, since the controller incorporates the time-varying density",
              "Sec. IV-B, Fig. 8(a)",
              f"H after the first coverage: max {flat:.2g} (worst run), mean "
              f"{mean(on, 'H_mean'):.2g}; without the feed-forward F_i (ablation): max "
              f"{max(r['H_max'] for r in off):.2g}, mean {mean(off, 'H_mean'):.2g}" + (
                  "; F_i changes nothing measurable here: Eq. 7's discrete step cap "
                  "(`step_fraction`) re-balances faster than T_a = 5 s reveals"
                  if abs(max(r["H_max"] for r in off) - flat) <= 0.1 * flat else ""),
              Verdict.HOLDS if flat <= FLAT_H else Verdict.FAILS),
        Claim("The masses of the two robots are almost identical at all times during "
              "construction", "Sec. IV-B, Fig. 8(b)",
              f"(max M - min M) / mean M after the first coverage: worst "
              f"{max(r['spread_max'] for r in on):.3f}, 0.95 quantile "
              f"{mean(on, 'spread_q95'):.3f} (mean over runs); without F_i: worst "
              f"{max(r['spread_max'] for r in off):.3f}",
              Verdict.HOLDS if mean(on, "spread_q95") <= EQUAL_MASSES else Verdict.FAILS),
    )
    return Section(
        "fig7", "Figs. 7-8: construction in order",
        f"`{STRUCTURE}` (the A-bridge grounded at its lower left node), {TEAM} + {TEAM}, "
        f"`--order connected`, T_a = 5 s, {ctx.runs} seeds, each also without Eq. 12's F_i. "
        f"\"Almost flat\": H at most {FLAT_H:g}; \"almost identical\": spread at most "
        f"{EQUAL_MASSES:g} (this report's thresholds); one `trussim sweep`, run folders kept in "
        f"fig7/builds/runs/. {ctx.machine}.", claims,
        ("fig7/fig7.png", "fig8/fig8.png", "fig8/fig8.csv", "fig7/builds/results.csv"))


def _plot(r: dict, path: Path) -> None:
    from matplotlib.figure import Figure

    from trussim.render.figures import robot_colour, save_figure

    fig = Figure(figsize=(11.0, 4.0), dpi=100)
    ax = fig.add_subplot(1, 2, 1)
    ax.plot(r["t"], r["H"], color="black", lw=1.0)
    ax.set_title("(a) cost H")
    ax.set_xlabel("time [s]")
    ax.grid(alpha=0.3)
    bx = fig.add_subplot(1, 2, 2)
    for i in range(TEAM):
        bx.plot(r["t"], r["masses"][:, i], color=robot_colour(i), lw=1.0,
                label=f"assembler {i}")
    bx.set_title("(b) masses M_i (normalised)")
    bx.set_xlabel("time [s]")
    bx.legend(fontsize=8)
    bx.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)


PHYSICS_STRUCTURE = "a-bridge-3d"
PHYSICS_TIME = 9000.0


def run_physics(ctx: Context) -> Section:
    from trussim.reproduce.runs import physics_runs, setting, video_frames, write_records

    runs = physics_runs(ctx, "fig7", {"structure": PHYSICS_STRUCTURE, "assemblers": TEAM,
                                      "deliverers": TEAM, "order": "connected",
                                      "max_time": PHYSICS_TIME})
    seven, eight = ctx.figure_folder("fig7"), ctx.figure_folder("fig8")
    rows = [{"seed": r.seed, **_measures(r.summary, r.trace())} for r in runs]
    end = rows[0]["time"]
    video_frames(runs[0].folder, (0.15 * end, 0.5 * end, math.inf), seven / "fig7-physics.png",
                 3)
    _plot(rows[0], eight / "fig8-physics.png")
    write_records(eight / "fig8-physics.csv", ("seed", "completed", "time", "H_max", "H_mean",
                                               "spread_max", "spread_q95"), rows)
    done = sum(r["completed"] for r in rows)
    flat = max(r["H_max"] for r in rows)
    q95 = float(np.mean([r["spread_q95"] for r in rows]))
    claims = (
        Claim("Two assembling robots build the bridge in order, from the ground up, the "
              "density revealed as the structure grows", "Fig. 7",
              f"{done}/{ctx.runs} builds complete, in "
              f"{np.mean([r['time'] for r in rows]):.0f} s (mean)",
              Verdict.HOLDS if done == ctx.runs else Verdict.FAILS),
        Claim("The cost function is almost flat even though phi_t changes during "
              "construction", "Sec. IV-B, Fig. 8(a)",
              f"H after the first coverage: max {flat:.2g} (worst run), mean "
              f"{np.mean([r['H_mean'] for r in rows]):.2g}",
              Verdict.HOLDS if flat <= FLAT_H else Verdict.FAILS),
        Claim("The masses of the two robots are almost identical at all times during "
              "construction", "Sec. IV-B, Fig. 8(b)",
              f"(max M - min M) / mean M after the first coverage: worst "
              f"{max(r['spread_max'] for r in rows):.3f}, 0.95 quantile {q95:.3f} (mean over "
              "runs)", Verdict.HOLDS if q95 <= EQUAL_MASSES else Verdict.FAILS),
    )
    return Section(
        "fig7-physics", "Figs. 7-8 in MuJoCo: construction in order",
        setting(runs, f"trussim build {PHYSICS_STRUCTURE} --world physics --assemblers {TEAM} "
                      f"--deliverers {TEAM} --order connected --max-time {PHYSICS_TIME:g}",
                ctx) + " In 3D, \"in order\" is from the ground up (a part is revealed once "
        "what holds it stands); the thresholds are the kinematic row's.", claims,
        ("fig7/fig7-physics.png", "fig8/fig8-physics.png", "fig8/fig8-physics.csv"))
