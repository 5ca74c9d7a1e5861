"""Figs. 2-3: the demanding masses D_i over a build, and their largest deviation from the
mean against the parts delivered so far, for the probabilistic deployment alone and for
Algorithm 1 (`local-max`), 10 + 10 robots on the Sec. III bridge, against Theorem 1's
`sqrt(2 (m/n) ln n)` and Theorem 2's `ln ln n / ln 2` (natural logarithms).

D_i is in mass units (Sec. II-B); the Theorems count balls, so deviations are also given in
parts: mass over the mean part weight of the structure.
"""

from __future__ import annotations

import csv
import io
import math

import numpy as np

from trussim.envs.ledger import HELD, PLACED
from trussim.models.truss import load_structure
from trussim.reproduce.context import Context
from trussim.reproduce.report import Claim, Section, Verdict

STRUCTURE = "a-bridge-plain"
TEAM = 10
POLICIES = ("probabilistic", "local-max")


def theorem1(m: np.ndarray, n: int = TEAM) -> np.ndarray:
    """Theorem 1: the max deviation of m balls thrown into n bins uniformly."""
    return np.sqrt(2.0 * (m / n) * math.log(n))


def theorem2(n: int = TEAM) -> float:
    """Theorem 2: the max deviation with the better of two bins (ln ln n / ln 2)."""
    return math.log(math.log(n)) / math.log(2.0)


def _frames(summary, tr: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """One build's D_i over time, in parts, and the parts delivered at each frame."""
    weight = summary["mean_part_weight"]
    status = tr["part_status"]
    delivered = ((status == HELD) | (status == PLACED)).sum(axis=1)
    return {"t": tr["t"], "demand": tr["demand"] / weight, "delivered": delivered,
            "counted": tr["demand_parts"].astype(float),
            "completed": np.array(summary["completed"]),
            "time": np.array(summary["construction_time"])}


def builds(ctx: Context) -> dict[str, tuple[dict, ...]]:
    """Every build of both figures, one sweep kept in fig2/builds/ (Fig. 3 resumes it)."""
    from trussim.reproduce.runs import kept_runs

    runs = kept_runs(ctx, "fig2", {"structure": STRUCTURE, "world": "kinematic",
                                   "assemblers": TEAM, "deliverers": TEAM},
                     (("policy", POLICIES),))
    return {p: tuple(_frames(r.summary, r.trace()) for r in runs if r.params["policy"] == p)
            for p in POLICIES}


def deviation_by_delivered(b: dict, parts: int) -> np.ndarray:
    """max_i |D_i - mean D| (parts) once m parts have been delivered, m = 0 .. parts."""
    dev = np.abs(b["demand"] - b["demand"].mean(axis=1, keepdims=True)).max(axis=1)
    out = np.full(parts + 1, np.nan)
    for m in range(parts + 1):
        hit = np.flatnonzero(b["delivered"] >= m)
        if hit.size:
            out[m] = dev[hit[0]]
    return out


def run_fig2(ctx: Context) -> Section:
    runs = builds(ctx)
    folder = ctx.figure_folder("fig2")
    _plot_fig2(runs, folder / "fig2.png")
    spread = {p: [float(np.max(b["demand"].max(axis=1) - b["demand"].min(axis=1)))
                  for b in runs[p]] for p in POLICIES}
    late = {p: [float(np.median(b["demand"].max(axis=1) - b["demand"].min(axis=1)))
                for b in runs[p]] for p in POLICIES}
    counted = float(np.mean([np.median(b["counted"].max(axis=1) - b["counted"].min(axis=1))
                             for b in runs["local-max"]]))
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["policy", "seed", "t", "delivered", *[f"D_{i}_parts" for i in range(TEAM)]])
    for p in POLICIES:
        b = runs[p][0]
        for k in range(len(b["t"])):
            w.writerow([p, 0, repr(float(b["t"][k])), int(b["delivered"][k]),
                        *(repr(float(x)) for x in b["demand"][k])])
    (folder / "fig2.csv").write_text(out.getvalue(), encoding="utf-8")
    claims = (
        Claim("With the probabilistic deployment alone the demanding masses spread out as "
              "construction goes on", "Fig. 2(a)",
              "range max_i D_i - min_i D_i, median over a build: "
              f"{np.mean(late['probabilistic']):.2f} parts (probabilistic) against "
              f"{np.mean(late['local-max']):.2f} (local-max); "
              f"largest {np.mean(spread['probabilistic']):.2f} against "
              f"{np.mean(spread['local-max']):.2f} (means over {ctx.runs} runs)",
              Verdict.HOLDS if np.mean(late["probabilistic"]) > np.mean(late["local-max"])
              else Verdict.FAILS),
        Claim("With Algorithm 1 all the demanding masses are within a range of a single truss "
              "element during construction", "Sec. III-A, Fig. 2(b)",
              f"range max_i D_i - min_i D_i (parts), local-max: median over a build "
              f"{np.mean(late['local-max']):.2f}, largest {np.mean(spread['local-max']):.2f} "
              f"(means over {ctx.runs} runs); a part weighs 1 to "
              f"{_max_weight():.1f} of the mean part weight",
              Verdict.HOLDS if np.mean(late["local-max"]) <= 1.0 else
              Verdict.DIFFERS if counted <= 1.0 else Verdict.FAILS,
              "" if np.mean(late["local-max"]) <= 1.0 else
              "a part's weight in phi_t is its connections (a connector weighs its degree), so "
              "one delivery moves D_i by up to that many mean parts; the paper counts truss "
              "elements. Ablation, the demand in parts counted (`demand_parts`): median range "
              f"{counted:.2f} parts"),
    )
    return Section("fig2", "Fig. 2: demanding masses over the build",
                   f"`{STRUCTURE}`, {TEAM} + {TEAM} robots, T_a = 5 s, {ctx.runs} seeds per "
                   f"policy (the pictures: seed 0). {ctx.machine}.", claims,
                   ("fig2/fig2.png", "fig2/fig2.csv"))


def _max_weight() -> float:
    truss = load_structure(STRUCTURE)
    weights = np.concatenate([truss.degree.astype(float), np.ones(len(truss.edges))])
    return float(weights.max() / weights.mean())


def run_fig3(ctx: Context) -> Section:
    runs = builds(ctx)
    parts = len(load_structure(STRUCTURE).slots)
    folder = ctx.figure_folder("fig3")
    dev = {p: np.array([deviation_by_delivered(b, parts) for b in runs[p]]) for p in POLICIES}
    m = np.arange(parts + 1)
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["delivered", *(f"{p}_{s}" for p in POLICIES for s in ("mean", "sd")),
                "theorem1", "theorem2"])
    for k in m:
        w.writerow([k, *(repr(float(x)) for p in POLICIES
                         for x in (np.nanmean(dev[p][:, k]), np.nanstd(dev[p][:, k]))),
                    repr(float(theorem1(np.array(k)))), repr(theorem2())])
    (folder / "fig3.csv").write_text(out.getvalue(), encoding="utf-8")
    _plot_fig3(m, dev, folder / "fig3.png")
    late = m >= parts // 2  # ("the bound makes more sense when m >> n")
    prob = float(np.nanmean(dev["probabilistic"][:, late]))
    local = float(np.nanmean(dev["local-max"][:, late]))
    bound1 = float(np.mean(theorem1(m[late])))
    whole = {p: float(np.nanmean(dev[p][:, 1:])) for p in POLICIES}
    per_run = np.nanmean(dev["local-max"][:, late], axis=1)
    se = float(per_run.std(ddof=1) / np.sqrt(per_run.size)) if per_run.size > 1 else 0.0
    claims = (
        Claim("The probabilistic deployment's maximum deviation is bounded by Theorem 1's "
              "sqrt(2 (m/n) ln n)", "Fig. 3, green dotted line",
              f"mean over the second half of the build (m >= {parts // 2}): {prob:.2f} parts "
              f"against the bound's {bound1:.2f}",
              Verdict.HOLDS if prob <= bound1 else Verdict.FAILS),
        Claim("Algorithm 1 improves the balance dramatically", "Sec. III-A, Fig. 3",
              f"mean deviation over the build: {whole['local-max']:.2f} parts (local-max) "
              f"against {whole['probabilistic']:.2f} (probabilistic); over its second half "
              f"{local:.2f} against {prob:.2f} (this report takes \"dramatically\" to mean "
              "at most half)",
              Verdict.HOLDS if whole["local-max"] < 0.5 * whole["probabilistic"]
              else Verdict.FAILS),
        Claim("Algorithm 1's deviation follows Theorem 2's ln ln n / ln 2", "Fig. 3, black "
              "dotted line", f"second half of the build: {local:.2f} +- {se:.2f} parts (mean "
              f"over the runs, standard error) against {theorem2():.2f} (n = {TEAM}); held to "
              "it within two standard errors",
              Verdict.HOLDS if local - 2 * se <= theorem2() else Verdict.FAILS),
    )
    return Section("fig3", "Fig. 3: maximum deviation of the demanding mass",
                   f"As Fig. 2 ({ctx.runs} seeds per policy); deviation max_i |D_i - mean D| "
                   "in parts (mass over the mean part weight) at the moment m parts have been "
                   f"delivered, mean and standard deviation over the runs. {ctx.machine}.",
                   claims, ("fig3/fig3.png", "fig3/fig3.csv"))


def _plot_fig2(runs: dict, path) -> None:
    from matplotlib.figure import Figure

    from trussim.render.figures import robot_colour, save_figure

    fig = Figure(figsize=(11.0, 4.0), dpi=100)
    for k, p in enumerate(POLICIES):
        ax = fig.add_subplot(1, 2, k + 1)
        b = runs[p][0]
        for i in range(TEAM):
            ax.step(b["t"], b["demand"][:, i], where="post", color=robot_colour(i), lw=0.9)
        ax.set_title(f"({'ab'[k]}) {p}")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("demanding mass D_i [parts]")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)


def _plot_fig3(m: np.ndarray, dev: dict, path) -> None:
    from matplotlib.figure import Figure

    from trussim.render.figures import save_figure

    fig = Figure(figsize=(7.0, 4.5), dpi=100)
    ax = fig.add_subplot(1, 1, 1)
    for p, colour in zip(POLICIES, ("#2ca02c", "#d62728"), strict=True):
        mean, sd = np.nanmean(dev[p], axis=0), np.nanstd(dev[p], axis=0)
        ax.errorbar(m[::4], mean[::4], yerr=sd[::4], color=colour, capsize=2, lw=1.2,
                    label=f"{p} (simulation)")
    ax.plot(m, theorem1(m), ":", color="#2ca02c", label="Theorem 1: sqrt(2 (m/n) ln n)")
    ax.axhline(theorem2(), ls=":", color="black", label="Theorem 2: ln ln n / ln 2")
    ax.set_xlabel("parts delivered m")
    ax.set_ylabel("max_i |D_i - mean D| [parts]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)
