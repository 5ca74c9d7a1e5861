"""Fig. 1: equal-mass partitions of the A-shaped bridge (Sec. III: connectors and one link
type, `a-bridge-plain`) for 4, 6 and 10 robots, with their masses.

Two stopping rules: trussim's (a robot settles once its own and its neighbours' masses are
within 2 % of an equal share, `CoverageParams.settle_imbalance`, which caps the spread near
4 %) and the paper's ("the robots end it when the cost function settles down": here, when
every robot moves slower than `settle_speed`); the spread at convergence is the second's.
"""

from __future__ import annotations

import csv
import io
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from trussim.controllers.coverage import CoverageParams, EqualMassCoverage, relative_spread
from trussim.envs.coverage_run import initial_deployment, run_coverage
from trussim.envs.kinematic import KinematicConfig, depot_position
from trussim.models.density import target_density
from trussim.models.truss import load_structure
from trussim.reproduce.context import Context
from trussim.reproduce.report import Claim, Section, Verdict

STRUCTURE = "a-bridge-plain"
TEAMS = (4, 6, 10)
#: the paper's rule: no robot stops for balance, only once it has stopped moving
CONVERGED = CoverageParams(settle_imbalance=1e-9)
MAX_STEPS = 3000


@dataclass(frozen=True)
class Partition:
    robots: int
    seed: int
    rule: str  # "balance" (trussim's) or "converged" (the paper's)
    settled: bool
    steps: int
    spread: float
    final_cost: float
    masses: tuple[float, ...]
    positions: tuple[tuple[float, float], ...]


def partition(robots: int, seed: int, rule: str) -> Partition:
    """rule: 'balance' (trussim's stop), 'converged' (the paper's), 'spread' (converged,
    the robots starting at random over the structure's bounding box: the ablation of where
    they start)."""
    truss = load_structure(STRUCTURE)
    density = target_density(truss, 2)
    params = CoverageParams() if rule == "balance" else CONVERGED
    rng = np.random.default_rng(seed)
    if rule == "spread":
        lo, hi = truss.nodes[:, :2].min(axis=0), truss.nodes[:, :2].max(axis=0)
        start = rng.uniform(lo, hi, size=(robots, 2))
    else:
        start = initial_deployment(density.site, depot_position(density), robots, rng)
    run = run_coverage(EqualMassCoverage(density, robots, params), start,
                       comm_range=KinematicConfig.comm_range, max_steps=MAX_STEPS)
    return Partition(robots, seed, rule, bool(run.settled), int(run.steps),
                     relative_spread(run.final_masses), float(run.cost[-1]),
                     tuple(float(m) for m in run.final_masses),
                     tuple((float(x), float(y)) for x, y in run.final_positions[:, :2]))


def _one(job: tuple[int, int, str]) -> Partition:
    return partition(*job)


def run(ctx: Context) -> Section:
    jobs = [(n, s, rule) for n in TEAMS for s in range(ctx.runs)
            for rule in ("balance", "converged", "spread")]
    with ProcessPoolExecutor(ctx.workers) as pool:
        parts = list(pool.map(_one, jobs))
    folder = ctx.figure_folder("fig1")
    (folder / "fig1.csv").write_text(_csv(parts), encoding="utf-8")
    _plot([p for p in parts if p.rule == "converged" and p.seed == 0], folder / "fig1.png")
    _plot([p for p in parts if p.rule == "spread" and p.seed == 0],
          folder / "fig1-spread-start.png")
    claims = []
    for n in TEAMS:
        bal = [p.spread for p in parts if p.robots == n and p.rule == "balance"]
        conv = [p.spread for p in parts if p.robots == n and p.rule == "converged"]
        ok = all(p.settled for p in parts if p.robots == n and p.rule != "spread")
        claims.append(Claim(
            f"{n} robots: each robot has approximately the same mass (\"the same area of the "
            "yellow region\")", "Fig. 1: equal masses (no figure given)",
            f"relative spread (max-min)/mean, mean over {ctx.runs} runs: {np.mean(bal):.3f} "
            f"with trussim's 2 % stop (worst {max(bal):.3f}), {np.mean(conv):.4f} run until "
            f"the cost settles (worst {max(conv):.4f}); all settled: {ok}",
            Verdict.HOLDS if ok and max(conv) < 0.05 else Verdict.FAILS))
    claims.append(_where_claim(parts, ctx.runs))
    steps = {n: np.mean([p.steps for p in parts if p.robots == n and p.rule == "converged"])
             for n in TEAMS}
    return Section(
        "fig1", "Fig. 1: equal-mass partitioning of the A-shaped bridge",
        f"`{STRUCTURE}` (Sec. III: connectors and one link type), robots deployed in rows "
        f"beside the depot, Eq. 7 with trussim's gains, communication range "
        f"{KinematicConfig.comm_range:g} m, {ctx.runs} seeds per team size. Converged runs "
        "took " + ", ".join(f"{steps[n]:.0f} ticks ({n} robots)" for n in TEAMS) +
        f" of 0.1 s. {ctx.machine}.", tuple(claims),
        ("fig1/fig1.png", "fig1/fig1-spread-start.png", "fig1/fig1.csv"))


def _inside(p: Partition) -> float:
    """The fraction of robots standing within the structure's bounding box."""
    truss = load_structure(STRUCTURE)
    lo, hi = truss.nodes[:, :2].min(axis=0), truss.nodes[:, :2].max(axis=0)
    pos = np.array(p.positions)
    return float(np.mean(np.all((pos >= lo) & (pos <= hi), axis=1)))


def _where_claim(parts: list[Partition], runs: int) -> Claim:
    beside = np.mean([_inside(p) for p in parts if p.rule == "converged"])
    spread = [p for p in parts if p.rule == "spread"]
    inside = np.mean([_inside(p) for p in spread])
    worst = max(p.spread for p in spread)
    return Claim(
        "The robots stand in their regions on the bridge (Fig. 1 draws each robot inside "
        "its region, over the structure)", "Fig. 1 (a picture; no number)",
        f"robots within the bridge's bounding box: {100 * beside:.0f} % from trussim's "
        f"deployment beside the depot (the regions are fans from the front edge), "
        f"{100 * inside:.0f} % starting at random over the bridge, where the masses are as "
        f"equal (worst spread {worst:.4f}, {runs} runs x {len(TEAMS)} teams)",
        Verdict.DIFFERS,
        "where the robots start: Eq. 7 moves a robot only until the masses are equal, and "
        "every equal-mass partition is an equilibrium; trussim deploys the robots in rows "
        "beside the depot (the paper does not say where they start). Ablation: started at "
        "random over the bridge, they end on it (fig1/fig1-spread-start.png)")


def _csv(parts: list[Partition]) -> str:
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["robots", "seed", "rule", "settled", "steps", "relative_spread", "final_cost",
                "masses", "positions"])
    for p in parts:
        w.writerow([p.robots, p.seed, p.rule, p.settled, p.steps, repr(p.spread),
                    repr(p.final_cost), " ".join(repr(m) for m in p.masses),
                    " ".join(f"{x!r}:{y!r}" for x, y in p.positions)])
    return out.getvalue()


def _plot(parts: list[Partition], path, structure: str = STRUCTURE) -> None:
    """Three panels as the paper lays them out: the density, the regions, the robots."""
    from matplotlib.figure import Figure

    from trussim.render.figures import draw_density, draw_regions, save_figure

    density = target_density(load_structure(structure), 2)
    fig = Figure(figsize=(13.5, 4.2), dpi=100)
    for k, p in enumerate(sorted(parts, key=lambda p: p.robots)):
        ax = fig.add_subplot(1, len(parts), k + 1)
        pos = np.array(p.positions)
        draw_density(ax, density)
        draw_regions(ax, density, pos, np.array(p.masses))
        ax.scatter(pos[:, 0], pos[:, 1], s=50, facecolors="none", edgecolors="#0033cc",
                   linewidths=1.6, zorder=5)
        site = density.site
        ax.set_xlim(site.lower[0], site.upper[0])
        ax.set_ylim(site.lower[1], site.upper[1])
        ax.set_aspect("equal")
        ax.set_title(f"({'abc'[k]}) {p.robots} robots: spread {p.spread:.4f}", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)


#: the physics world's teams: its assemblers stand in a row in front of the structure, and
#: `a-bridge-3d`'s site is 4.4 m wide (the paper's 10 robots do not fit beside it)
PHYSICS_STRUCTURE = "a-bridge-3d"
PHYSICS_TEAMS = (4, 6, 8)
#: long enough for the first coverage and the bases' drive to their centres
PHYSICS_TIME = 90.0


def run_physics(ctx: Context) -> Section:
    from trussim.reproduce.runs import physics_runs, setting, video_frames

    runs = physics_runs(ctx, "fig1", {"structure": PHYSICS_STRUCTURE, "deliverers": 4,
                                      "max_time": PHYSICS_TIME},
                        (("assemblers", PHYSICS_TEAMS),))
    folder = ctx.figure_folder("fig1")
    parts = []
    for r in runs:
        tr = r.trace()
        masses = tr["coverage_masses"][-1]
        parts.append(Partition(int(r.params["assemblers"]), r.seed, "physics",
                               float(r.summary["coverage_time"]) < PHYSICS_TIME,
                               int(r.summary["coverage_steps"]), relative_spread(masses),
                               float(r.summary["final_cost"]), tuple(map(float, masses)),
                               tuple((float(x), float(y))
                                     for x, y in tr["coverage_positions"][-1][:, :2])))
    (folder / "fig1-physics.csv").write_text(_csv(parts), encoding="utf-8")
    _plot([p for p in parts if p.seed == 0], folder / "fig1-physics.png", PHYSICS_STRUCTURE)
    first = {int(r.params["assemblers"]): r for r in runs if r.seed == 0}
    # (the largest team, its bases at their centres by the end)
    video_frames(first[PHYSICS_TEAMS[-1]].folder, (PHYSICS_TIME,), folder / "fig1-physics-"
                 "frame.png", 1)
    claims = []
    for n in PHYSICS_TEAMS:
        mine = [p for p in parts if p.robots == n]
        sp = [p.spread for p in mine]
        took = [p.steps * 0.1 for p in mine]
        ok = all(p.settled for p in mine)
        claims.append(Claim(
            f"{n} robots: each robot has approximately the same mass", "Fig. 1",
            f"relative spread at the end of the first coverage (the bases then drive to "
            f"their centres), mean over {ctx.runs} runs {np.mean(sp):.3f}, worst "
            f"{max(sp):.3f} (trussim's 2 % stop); it ended after {np.mean(took):.1f} s of "
            f"simulated time (mean); all ended: {ok}",
            Verdict.HOLDS if ok and max(sp) < 0.05 else Verdict.FAILS))
    return Section(
        "fig1-physics", "Fig. 1 in MuJoCo: equal-mass partitioning of a-bridge-3d",
        setting(runs, f"trussim build {PHYSICS_STRUCTURE} --world physics --assemblers "
                      f"{'|'.join(map(str, PHYSICS_TEAMS))} --deliverers 4 --max-time "
                      f"{PHYSICS_TIME:g}", ctx) +
        " The robots' first coverage runs inside them, in simulated time, from where the "
        "assemblers stand (a row in front of the structure; it does not depend on the seed, "
        "so every seed partitions alike); teams of 4, 6 and 8, as 10 do not stand in a row "
        "beside this 4.4 m site. The frame: 8 + 4 robots at 90 s.",
        tuple(claims), ("fig1/fig1-physics.png", "fig1/fig1-physics-frame.png",
                        "fig1/fig1-physics.csv"))
