"""Beyond the paper (its Sec. III-B future work): a delivery policy that weighs the expected
travel distance, `local-travel`, against `local-max` on Fig. 4's grid.

"If the assembly time is small, we may modify the criteria for a delivery robot to select an
assembly robot by incorporating expected traveling distance." `local-travel` keeps
`local-max`'s candidates (the owner of the target and its Voronoi neighbours) and ranks them
by demanding mass less the leg to them, one part's mass per distance covered in one assembly
time (`trussim.controllers.deliverer`). Its sweep runs beside Fig. 4's, whose table it
shares (fig4/sweep/: run again, neither builds again).
"""

from __future__ import annotations

import csv
import io

import numpy as np

from trussim.reproduce import fig4
from trussim.reproduce.context import Context
from trussim.reproduce.report import Claim, Section, Verdict
from trussim.sweeps import SweepSpec, run_sweep

POLICY = "local-travel"


def spec(runs: int) -> SweepSpec:
    base = fig4.spec(runs)
    return SweepSpec({**base.fixed, "policy": POLICY}, base.grid, (), base.seeds)


def _deviations(rows) -> dict[tuple, np.ndarray]:
    out: dict = {}
    for r in rows:
        p = r.point.params
        key = (p["assemblers"], p["deliverers_per_assembler"], float(p["assembly_time"]))
        out.setdefault(key, []).append(r.summary["max_demand_deviation_parts"])
    return {k: np.array(v) for k, v in out.items()}


def run(ctx: Context) -> Section:
    folder = ctx.figure_folder("travel")
    base_rows = run_sweep(fig4.spec(ctx.runs), ctx.figure_folder("fig4") / "sweep",
                          workers=ctx.workers)
    rows = run_sweep(spec(ctx.runs), folder / "sweep", workers=ctx.workers)
    old, new = fig4.table(base_rows), fig4.table(rows)
    dev_old, dev_new = _deviations(base_rows), _deviations(rows)
    ratio = {k: float(new[k]["time"].mean() / old[k]["time"].mean()) for k in old}
    travel = {k: float(new[k]["travel"].mean() / old[k]["travel"].mean()) for k in old}
    (folder / "travel.csv").write_text(_csv(old, new, dev_old, dev_new), encoding="utf-8")
    _plot(ratio, travel, folder / "travel.png")

    def mean_at(d: dict, ta: float) -> float:
        return float(np.mean([v for k, v in d.items() if k[2] == ta]))

    by_ta = {ta: mean_at(ratio, ta) for ta in fig4.ASSEMBLY_TIMES}
    wins = {ta: sum(v < 1.0 for k, v in ratio.items() if k[2] == ta)
            for ta in fig4.ASSEMBLY_TIMES}
    n_per = len(fig4.ASSEMBLERS) * len(fig4.RATIOS)
    done = sum(int(d["completed"].sum()) for d in new.values())
    dev = (float(np.mean([v.mean() for v in dev_old.values()])),
           float(np.mean([v.mean() for v in dev_new.values()])))
    claims = (
        Claim("If the assembly time is small, a delivering robot that weighs the expected "
              "travel distance when it selects an assembling robot shortens the build",
              "Sec. III-B (future work)",
              "construction time of `local-travel` over `local-max`, mean of the per-"
              "configuration ratios: " + ", ".join(
                  f"{by_ta[ta]:.3f} at T_a = {ta:g} s (faster in {wins[ta]}/{n_per})"
                  for ta in fig4.ASSEMBLY_TIMES) + f"; {done}/{len(rows)} builds complete",
              Verdict.HOLDS if by_ta[1.0] < 1.0 and by_ta[1.0] < by_ta[20.0]
              else Verdict.FAILS),
        Claim("Its cost: the demanding masses are less balanced (what local-max's choice "
              "keeps small, Theorem 2)", "Sec. II-D",
              f"maximum deviation of the demanding mass from the mean, in parts, mean over "
              f"the grid: {dev[0]:.2f} (`local-max`), {dev[1]:.2f} (`local-travel`); mean "
              f"delivery travel {mean_at(travel, 1.0):.3f} of local-max's at T_a = 1 s",
              Verdict.HOLDS if dev[1] >= dev[0] else Verdict.FAILS),
    )
    return Section(
        "travel", "Beyond the paper: a delivery policy that weighs travel",
        f"`{fig4.STRUCTURE}`, Fig. 4's grid ({len(rows)} kinematic builds with `--policy "
        f"{POLICY}`, {ctx.runs} seeds each), against Fig. 4's own builds (`local-max`). "
        f"{ctx.machine}.", claims,
        ("travel/travel.png", "travel/travel.csv", "travel/sweep/results.csv"))


def _csv(old: dict, new: dict, dev_old: dict, dev_new: dict) -> str:
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["assemblers", "deliverers_per_assembler", "assembly_time", "runs",
                "time_local_max", "time_local_travel", "travel_local_max",
                "travel_local_travel", "deviation_parts_local_max",
                "deviation_parts_local_travel"])
    for k in sorted(old):
        w.writerow([*k, old[k]["time"].size, repr(float(old[k]["time"].mean())),
                    repr(float(new[k]["time"].mean())), repr(float(old[k]["travel"].mean())),
                    repr(float(new[k]["travel"].mean())), repr(float(dev_old[k].mean())),
                    repr(float(dev_new[k].mean()))])
    return out.getvalue()


def _plot(ratio: dict, travel: dict, path) -> None:
    """Per T_a, a grid of N_a x N_d/N_a: the time ratio (colour and number)."""
    from matplotlib.figure import Figure

    from trussim.render.figures import save_figure

    fig = Figure(figsize=(13.0, 4.0), dpi=100)
    for c, ta in enumerate(fig4.ASSEMBLY_TIMES):
        ax = fig.add_subplot(1, len(fig4.ASSEMBLY_TIMES), c + 1)
        grid = np.array([[ratio[(na, r, ta)] for r in fig4.RATIOS] for na in fig4.ASSEMBLERS])
        im = ax.imshow(grid, cmap="RdBu_r", vmin=0.7, vmax=1.3, origin="lower")
        for i, na in enumerate(fig4.ASSEMBLERS):
            for j, r in enumerate(fig4.RATIOS):
                ax.text(j, i, f"{grid[i, j]:.2f}\n({travel[(na, r, ta)]:.2f})", ha="center",
                        va="center", fontsize=8)
        ax.set_xticks(range(len(fig4.RATIOS)), [str(r) for r in fig4.RATIOS])
        ax.set_yticks(range(len(fig4.ASSEMBLERS)), [str(n) for n in fig4.ASSEMBLERS])
        ax.set_xlabel("N_d / N_a")
        ax.set_ylabel("N_a")
        ax.set_title(f"T_a = {ta:g} s", fontsize=10)
    fig.suptitle("construction time (and delivery travel) of local-travel over local-max, "
                 "mean over the seeds; blue: local-travel faster", fontsize=10)
    fig.colorbar(im, ax=fig.axes, shrink=0.8)
    save_figure(fig, path)
