"""Fig. 10: the A-shaped bridge with two types of truss element, side and diagonal (and
connectors), built by 4 + 4 robots that can each assemble every type; the density is the
simple sum of each type's.
"""

from __future__ import annotations

import csv
import io
import json
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from trussim.reproduce.context import Context
from trussim.reproduce.pictures import run_end, snapshot_grid
from trussim.reproduce.report import Claim, Section, Verdict

STRUCTURE = "a-bridge"
TEAM = 4


def type_sum_error() -> float:
    """max |phi_t - sum over part types of that type's density| on a grid over Q (each type
    its slots' Gaussians and its share of the floor)."""
    from trussim.models.density import target_density
    from trussim.models.truss import load_structure

    truss = load_structure(STRUCTURE)
    phi = target_density(truss, 2)
    types = np.array([s.part_type for s in truss.slots])
    share = {t: float(phi.weights[types == t].sum() / phi.weights.sum()) for t in set(types)}
    grid = np.stack(np.meshgrid(np.linspace(phi.site.lower[0], phi.site.upper[0], 90),
                                np.linspace(phi.site.lower[1], phi.site.upper[1], 70)), -1)
    total = sum(phi.with_weights(np.where(types == t, phi.weights, 0.0),
                                 floor=phi.floor * share[t])(grid) for t in share)
    return float(np.abs(phi(grid) - total).max() / phi(grid).max())


def _build(seed: int) -> dict:
    import trussim

    with tempfile.TemporaryDirectory() as tmp:
        s = trussim.build(STRUCTURE, assemblers=TEAM, deliverers=TEAM, seed=seed, out=tmp)
        placed: dict[str, set[str]] = {}
        for line in (Path(tmp) / "events.jsonl").read_text().splitlines():
            e = json.loads(line)
            if e["event"] == "placed":
                placed.setdefault(e["robot"], set()).add(e["type"])
    return {"seed": seed, "completed": bool(s["completed"]),
            "time": float(s["construction_time"]),
            "every_type": all(len(v) == 3 for v in placed.values()) and len(placed) == TEAM,
            "types": {k: sorted(v) for k, v in sorted(placed.items())}}


def run(ctx: Context) -> Section:
    import trussim

    folder = ctx.figure_folder("fig10")
    with ProcessPoolExecutor(ctx.workers) as pool:
        rows = list(pool.map(_build, range(ctx.runs)))
    run0 = folder / "run-s0"
    trussim.build(STRUCTURE, assemblers=TEAM, deliverers=TEAM, seed=0, out=run0)
    end = run_end(run0)
    snapshot_grid(run0, (0.25 * end, 0.6 * end, end), folder / "fig10.png", 3)
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["seed", "completed", "time", "every_assembler_placed_every_type"])
    for r in rows:
        w.writerow([r["seed"], r["completed"], repr(r["time"]), r["every_type"]])
    (folder / "fig10.csv").write_text(out.getvalue(), encoding="utf-8")
    done = sum(r["completed"] for r in rows)
    every = sum(r["every_type"] for r in rows)
    err = type_sum_error()
    claims = (
        Claim("4 + 4 robots build the A-shaped bridge of two link types", "Fig. 10",
              f"{done}/{ctx.runs} complete, in {np.mean([r['time'] for r in rows]):.0f} s "
              "(mean)", Verdict.HOLDS if done == ctx.runs else Verdict.FAILS),
        Claim("The density function is a simple sum of that for side and that for diagonal",
              "Sec. IV-D", f"max |phi_t - (phi_connector + phi_side + phi_diagonal)| / max "
              f"phi_t on a 90 x 70 grid: {err:.1e}",
              Verdict.HOLDS if err < 1e-12 else Verdict.FAILS),
        Claim("Each assembling robot is capable of assembling every type", "Sec. IV-D",
              f"in {every}/{ctx.runs} builds every assembler placed connectors, sides and "
              "diagonals", Verdict.HOLDS if every == ctx.runs else Verdict.FAILS),
    )
    return Section(
        "fig10", "Fig. 10: two types of truss element",
        f"`{STRUCTURE}` (connectors, side and diagonal links), {TEAM} + {TEAM}, kinematic, "
        f"{ctx.runs} seeds. Pictures: seed 0. {ctx.machine}.", claims,
        ("fig10/fig10.png", "fig10/fig10.csv", "fig10/run-s0"))
