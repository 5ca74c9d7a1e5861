"""Fig. 10: the A-shaped bridge with two types of truss element, side and diagonal (and
connectors), built by 4 + 4 robots that can each assemble every type; the density is the
simple sum of each type's.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import numpy as np

from trussim.reproduce.context import Context
from trussim.reproduce.pictures import run_end, snapshot_grid
from trussim.reproduce.report import Claim, Section, Verdict

STRUCTURE = "a-bridge"
TEAM = 4


def type_sum_error(structure: str = STRUCTURE) -> float:
    """max |phi_t - sum over part types of that type's density| on a grid over Q (each type
    its slots' Gaussians and its share of the floor)."""
    from trussim.models.density import target_density
    from trussim.models.truss import load_structure

    truss = load_structure(structure)
    phi = target_density(truss, 2)
    types = np.array([s.part_type for s in truss.slots])
    share = {t: float(phi.weights[types == t].sum() / phi.weights.sum()) for t in set(types)}
    grid = np.stack(np.meshgrid(np.linspace(phi.site.lower[0], phi.site.upper[0], 90),
                                np.linspace(phi.site.lower[1], phi.site.upper[1], 70)), -1)
    total = sum(phi.with_weights(np.where(types == t, phi.weights, 0.0),
                                 floor=phi.floor * share[t])(grid) for t in share)
    return float(np.abs(phi(grid) - total).max() / phi(grid).max())


def _placed_types(run_dir: Path) -> dict[str, set[str]]:
    """Per robot, the part types it placed (from the run's events)."""
    placed: dict[str, set[str]] = {}
    for line in (run_dir / "events.jsonl").read_text().splitlines():
        e = json.loads(line)
        if e["event"] == "placed":
            placed.setdefault(e["robot"], set()).add(e["type"])
    return placed


def _row(seed: int, s, placed: dict[str, set[str]]) -> dict:
    return {"seed": seed, "completed": bool(s["completed"]),
            "time": float(s["construction_time"]),
            "every_type": all(len(v) == 3 for v in placed.values()) and len(placed) == TEAM,
            "types": {k: sorted(v) for k, v in sorted(placed.items())}}


def run(ctx: Context) -> Section:
    from trussim.reproduce.runs import kept_runs

    folder = ctx.figure_folder("fig10")
    runs = kept_runs(ctx, "fig10", {"structure": STRUCTURE, "world": "kinematic",
                                    "assemblers": TEAM, "deliverers": TEAM})
    rows = [_row(r.seed, r.summary, _placed_types(r.folder)) for r in runs]
    end = run_end(runs[0].folder)
    snapshot_grid(runs[0].folder, (0.25 * end, 0.6 * end, end), folder / "fig10.png", 3)
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["seed", "completed", "time", "every_assembler_placed_every_type"])
    for r in rows:
        w.writerow([r["seed"], r["completed"], repr(r["time"]), r["every_type"]])
    (folder / "fig10.csv").write_text(out.getvalue(), encoding="utf-8")
    claims = _claims(rows, ctx.runs, type_sum_error(), "")
    return Section(
        "fig10", "Fig. 10: two types of truss element",
        f"`{STRUCTURE}` (connectors, side and diagonal links), {TEAM} + {TEAM}, kinematic, "
        f"{ctx.runs} seeds (one `trussim sweep`, run folders kept in fig10/builds/runs/). "
        f"Pictures: seed 0. {ctx.machine}.", claims,
        ("fig10/fig10.png", "fig10/fig10.csv", "fig10/builds/results.csv"))


def _claims(rows: list[dict], runs: int, err: float, more: str) -> tuple[Claim, ...]:
    done = sum(r["completed"] for r in rows)
    every = sum(r["every_type"] for r in rows)
    return (
        Claim("4 + 4 robots build the A-shaped bridge of two link types", "Fig. 10",
              f"{done}/{runs} complete, in {np.mean([r['time'] for r in rows]):.0f} s "
              f"(mean){more}", Verdict.HOLDS if done == runs else Verdict.FAILS),
        Claim("The density function is a simple sum of that for side and that for diagonal",
              "Sec. IV-D", f"max |phi_t - (phi_connector + phi_side + phi_diagonal)| / max "
              f"phi_t on a 90 x 70 grid: {err:.1e}",
              Verdict.HOLDS if err < 1e-12 else Verdict.FAILS),
        Claim("Each assembling robot is capable of assembling every type", "Sec. IV-D",
              f"in {every}/{runs} builds every assembler placed connectors, sides and "
              "diagonals", Verdict.HOLDS if every == runs else Verdict.FAILS),
    )


PHYSICS_STRUCTURE = "a-bridge-3d"
PHYSICS_TIME = 9000.0


def run_physics(ctx: Context) -> Section:
    from trussim.reproduce.runs import physics_runs, setting, video_frames

    runs = physics_runs(ctx, "fig10", {"structure": PHYSICS_STRUCTURE, "assemblers": TEAM,
                                       "deliverers": TEAM, "max_time": PHYSICS_TIME})
    folder = ctx.figure_folder("fig10")
    rows = [_row(r.seed, r.summary, _placed_types(r.folder)) for r in runs]
    end = rows[0]["time"]
    video_frames(runs[0].folder, (0.25 * end, 0.6 * end, math.inf),
                 folder / "fig10-physics.png", 3)
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["seed", "completed", "time", "every_assembler_placed_every_type",
                "max_position_error_mm", "max_placement_gate_error_mm"])
    for r, run in zip(rows, runs, strict=True):
        w.writerow([r["seed"], r["completed"], repr(r["time"]), r["every_type"],
                    run.summary.get("max_position_error_mm"),
                    run.summary.get("max_placement_gate_error_mm")])
    (folder / "fig10-physics.csv").write_text(out.getvalue(), encoding="utf-8")
    worst = max(float(r.summary.get("max_position_error_mm") or 0) for r in runs)
    claims = _claims(rows, ctx.runs, type_sum_error(PHYSICS_STRUCTURE),
                     f"; worst position error {worst:.3f} mm")
    return Section(
        "fig10-physics", "Fig. 10 in MuJoCo: two types of truss element",
        setting(runs, f"trussim build {PHYSICS_STRUCTURE} --world physics --assemblers {TEAM} "
                      f"--deliverers {TEAM} --max-time {PHYSICS_TIME:g}", ctx), claims,
        ("fig10/fig10-physics.png", "fig10/fig10-physics.csv"))
