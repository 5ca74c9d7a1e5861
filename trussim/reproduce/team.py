"""Beyond the paper (its Sec. III-B future work): the trade-off between robot numbers and
construction time, as a map over N_a and N_d, and for a time budget the team with the
fewest robots whose mean construction time is within it.

"Careful choice of the robot numbers will yield an appropriate tradeoff between robot
numbers and construction time. This will be investigated in the future."
"""

from __future__ import annotations

import csv
import io

import numpy as np

from trussim.reproduce.context import Context
from trussim.reproduce.report import Claim, Section, Verdict
from trussim.sweeps import SweepSpec, run_sweep

STRUCTURE = "a-bridge-plain"
ASSEMBLERS = (1, 2, 3, 4, 6, 8, 10)
DELIVERERS = (1, 2, 4, 6, 8, 12, 16, 20)
ASSEMBLY_TIME = 5.0
BUDGETS = (200.0, 400.0, 800.0, 1600.0)
#: a team of deliverers within this fraction of the fastest for its N_a has enough of them
ENOUGH = 0.10


def spec(runs: int) -> SweepSpec:
    return SweepSpec({"structure": STRUCTURE, "world": "kinematic",
                      "assembly_time": ASSEMBLY_TIME},
                     (("assemblers", ASSEMBLERS), ("deliverers", DELIVERERS)), (),
                     tuple(range(runs)))


def times(rows) -> dict[tuple[int, int], np.ndarray]:
    """(N_a, N_d) -> construction times over the seeds (inf where a build did not end)."""
    out: dict = {}
    for r in rows:
        p = r.point.params
        t = r.summary["construction_time"] if r.summary["completed"] else float("inf")
        out.setdefault((p["assemblers"], p["deliverers"]), []).append(t)
    return {k: np.array(v) for k, v in out.items()}


def smallest_team(mean: dict[tuple[int, int], float], budget: float
                  ) -> tuple[int, int] | None:
    """The team with the fewest robots whose mean time is within `budget`; among those of
    one size, the fastest (None: no team on the map is fast enough)."""
    fits = [(na + nd, t, na, nd) for (na, nd), t in mean.items() if t <= budget]
    if not fits:
        return None
    _, _, na, nd = min(fits)
    return na, nd


def knee_of(mean: dict[tuple[int, int], float], na: int) -> int:
    """The fewest deliverers whose mean time is within ENOUGH of the fastest for N_a."""
    best = min(mean[(na, nd)] for nd in DELIVERERS)
    return min(nd for nd in DELIVERERS if mean[(na, nd)] <= (1 + ENOUGH) * best)


def run(ctx: Context) -> Section:
    folder = ctx.figure_folder("team")
    rows = run_sweep(spec(ctx.runs), folder / "sweep", workers=ctx.workers)
    t = times(rows)
    mean = {k: float(v.mean()) for k, v in t.items()}
    best = {b: smallest_team(mean, b) for b in BUDGETS}
    (folder / "team.csv").write_text(_csv(t), encoding="utf-8")
    _plot(mean, best, folder / "team.png")
    shown = "; ".join(
        f"{b:g} s: " + ("none" if best[b] is None else
                        f"{best[b][0]} + {best[b][1]} ({mean[best[b]]:.0f} s)")
        for b in BUDGETS)
    largest = (max(ASSEMBLERS), max(DELIVERERS))
    trade = all(v is not None and sum(v) < sum(largest) for v in best.values())
    knee = {na: knee_of(mean, na) for na in ASSEMBLERS}
    first = float(np.mean([1 - mean[(na, DELIVERERS[1])] / mean[(na, DELIVERERS[0])]
                           for na in ASSEMBLERS]))
    last = float(np.mean([1 - mean[(na, DELIVERERS[-1])] / mean[(na, DELIVERERS[-3])]
                          for na in ASSEMBLERS]))
    claims = (
        Claim("Careful choice of the robot numbers yields a trade-off between robot numbers "
              "and construction time", "Sec. III-B (future work)",
              f"the fewest robots (N_a + N_d) whose mean construction time is within the "
              f"budget, over {len(mean)} teams: {shown}; the largest team, {largest[0]} + "
              f"{largest[1]}, takes {mean[largest]:.0f} s",
              Verdict.HOLDS if trade else Verdict.FAILS),
        Claim("Too many delivery robots do not reduce the construction time much (the "
              "slopes become flat)", "Sec. III-B",
              f"time saved from {DELIVERERS[0]} to {DELIVERERS[1]} deliverers "
              f"{100 * first:.0f} %, from {DELIVERERS[-3]} to {DELIVERERS[-1]} "
              f"{100 * last:.0f} % (means over N_a); the fewest deliverers within "
              f"{100 * ENOUGH:.0f} % of the fastest for each N_a: " + ", ".join(
                  f"{knee[na]} (N_a = {na})" for na in ASSEMBLERS),
              Verdict.HOLDS if last < first else Verdict.FAILS),
    )
    return Section(
        "team", "Beyond the paper: robot numbers against construction time",
        f"`{STRUCTURE}`, T_a = {ASSEMBLY_TIME:g} s, N_a in {ASSEMBLERS}, N_d in {DELIVERERS}, "
        f"{ctx.runs} seeds each: {len(rows)} kinematic builds (one `trussim sweep`, table in "
        f"team/sweep/). {ctx.machine}.", claims,
        ("team/team.png", "team/team.csv", "team/sweep/results.csv"))


def _csv(t: dict) -> str:
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["assemblers", "deliverers", "robots", "runs", "time_mean", "time_sd",
                "time_q90"])
    for (na, nd), v in sorted(t.items()):
        w.writerow([na, nd, na + nd, v.size, repr(float(v.mean())), repr(float(v.std())),
                    repr(float(np.quantile(v, 0.9)))])
    return out.getvalue()


def _plot(mean: dict, best: dict, path) -> None:
    """The map (log colour, numbers in s) with each budget's smallest team ringed."""
    from matplotlib.colors import LogNorm
    from matplotlib.figure import Figure

    from trussim.render.figures import save_figure

    fig = Figure(figsize=(9.0, 5.6), dpi=100)
    ax = fig.add_subplot(1, 1, 1)
    grid = np.array([[mean[(na, nd)] for nd in DELIVERERS] for na in ASSEMBLERS])
    im = ax.imshow(grid, cmap="viridis_r", norm=LogNorm(), origin="lower", aspect="auto")
    for i in range(len(ASSEMBLERS)):
        for j in range(len(DELIVERERS)):
            ax.text(j, i, f"{grid[i, j]:.0f}", ha="center", va="center", fontsize=7,
                    color="white" if grid[i, j] > np.sqrt(grid.min() * grid.max()) else "k")
    for b, team in best.items():
        if team is not None:
            i, j = ASSEMBLERS.index(team[0]), DELIVERERS.index(team[1])
            ax.add_patch(_ring(j, i))
            ax.annotate(f"<= {b:g} s", (j, i), xytext=(6, 8), textcoords="offset points",
                        fontsize=7, color="#d62728")
    ax.set_xticks(range(len(DELIVERERS)), [str(n) for n in DELIVERERS])
    ax.set_yticks(range(len(ASSEMBLERS)), [str(n) for n in ASSEMBLERS])
    ax.set_xlabel("N_d (delivering robots)")
    ax.set_ylabel("N_a (assembling robots)")
    ax.set_title(f"mean construction time [s], T_a = {ASSEMBLY_TIME:g} s; ringed: the "
                 "fewest robots within each budget", fontsize=9)
    fig.colorbar(im, ax=ax)
    fig.tight_layout()
    save_figure(fig, path)


def _ring(x: float, y: float):
    from matplotlib.patches import Rectangle

    return Rectangle((x - 0.5, y - 0.5), 1.0, 1.0, fill=False, ec="#d62728", lw=2.0)
