"""Fig. 4: construction time and mean delivery travel against the number of assembling
robots, for N_d/N_a in {1, 2, 4} and T_a in {1, 5, 20} s, on the paper's Sec. III bridge;
and the parallel efficiency T(1) / (N_a T(N_a)) against 1/N_a.

The builds run as one `trussim sweep` (its table in fig4/sweep/: a reproduction run again
resumes it).
"""

from __future__ import annotations

import csv
import io

import numpy as np

from trussim.reproduce.context import Context
from trussim.reproduce.report import Claim, Section, Verdict
from trussim.sweeps import SweepSpec, run_sweep
from trussim.sweeps.engine import Engine

STRUCTURE = "a-bridge-plain"
ASSEMBLERS = (1, 2, 4, 10)
RATIOS = (1, 2, 4)
ASSEMBLY_TIMES = (1.0, 5.0, 20.0)
#: an efficiency this high at N_a = 10 counts as "proportional to the number of robots"
PROPORTIONAL = 0.75
FIXED_ND = 10  # deliverers of the ablation with a team of deliverers that does not grow


def spec(runs: int) -> SweepSpec:
    return SweepSpec({"structure": STRUCTURE, "world": "kinematic"},
                     (("assemblers", ASSEMBLERS), ("deliverers_per_assembler", RATIOS),
                      ("assembly_time", ASSEMBLY_TIMES)), (), tuple(range(runs)))


def table(rows) -> dict[tuple[int, int, float], dict[str, np.ndarray]]:
    """(N_a, N_d/N_a, T_a) -> construction times and mean travels over the seeds."""
    out: dict = {}
    for r in rows:
        p = r.point.params
        key = (p["assemblers"], p["deliverers_per_assembler"], float(p["assembly_time"]))
        d = out.setdefault(key, {"time": [], "travel": [], "completed": []})
        d["time"].append(r.summary["construction_time"])
        d["travel"].append(r.summary["mean_delivery_travel"])
        d["completed"].append(bool(r.summary["completed"]))
    return {k: {n: np.array(v) for n, v in d.items()} for k, d in out.items()}


def efficiency(t: dict, ratio: int, ta: float, na: int) -> float:
    return float(t[(1, ratio, ta)]["time"].mean() / (na * t[(na, ratio, ta)]["time"].mean()))


def fixed_deliverers_spec(runs: int) -> SweepSpec:
    """The ablation of the second claim: the same team of deliverers whatever N_a."""
    return SweepSpec({"structure": STRUCTURE, "world": "kinematic", "deliverers": FIXED_ND},
                     (("assemblers", ASSEMBLERS), ("assembly_time", (1.0, 20.0))), (),
                     tuple(range(runs)))


def fixed_efficiency(rows) -> dict[float, float]:
    """T_a -> T(1) / (10 T(10)) with N_d fixed."""
    times: dict = {}
    for r in rows:
        p = r.point.params
        times.setdefault((p["assemblers"], float(p["assembly_time"])), []).append(
            r.summary["construction_time"])
    return {ta: float(np.mean(times[(1, ta)]) / (10 * np.mean(times[(10, ta)])))
            for ta in (1.0, 20.0)}


def run(ctx: Context) -> Section:
    folder = ctx.figure_folder("fig4")
    rows = run_sweep(spec(ctx.runs), folder / "sweep", workers=ctx.workers,
                     engine=Engine.LOCAL)
    fixed = fixed_efficiency(run_sweep(fixed_deliverers_spec(ctx.runs),
                                       folder / "sweep-fixed-deliverers",
                                       workers=ctx.workers))
    t = table(rows)
    (folder / "fig4.csv").write_text(_csv(t), encoding="utf-8")
    _plot(t, folder / "fig4.png")
    done = sum(int(d["completed"].sum()) for d in t.values())
    return Section(
        "fig4", "Fig. 4: construction time and delivery travel",
        f"`{STRUCTURE}`, N_a in {ASSEMBLERS}, N_d/N_a in {RATIOS}, T_a in {ASSEMBLY_TIMES} s, "
        f"{ctx.runs} seeds each: {len(rows)} kinematic builds, {done} completed (one `trussim "
        f"sweep`, table in fig4/sweep/). {ctx.machine}.", _claims(t, fixed),
        ("fig4/fig4.png", "fig4/fig4.csv", "fig4/sweep/results.csv"))


def _claims(t: dict, fixed: dict[float, float]) -> tuple[Claim, ...]:
    slow = {r: efficiency(t, r, 20.0, 10) for r in RATIOS}
    fast = {r: efficiency(t, r, 1.0, 10) for r in RATIOS}
    gain = {na: 1 - t[(na, 4, 20.0)]["time"].mean() / t[(na, 1, 20.0)]["time"].mean()
            for na in ASSEMBLERS}
    travel_saved = {na: np.mean([t[(na, 1, ta)]["travel"].mean()
                                 - t[(na, 4, ta)]["travel"].mean() for ta in ASSEMBLY_TIMES])
                    for na in ASSEMBLERS}
    first = np.mean([1 - t[(na, 2, ta)]["time"].mean() / t[(na, 1, ta)]["time"].mean()
                     for na in ASSEMBLERS for ta in ASSEMBLY_TIMES])
    second = np.mean([1 - t[(na, 4, ta)]["time"].mean() / t[(na, 2, ta)]["time"].mean()
                      for na in ASSEMBLERS for ta in ASSEMBLY_TIMES])
    f_tr = np.mean([1 - t[(na, 2, ta)]["travel"].mean() / t[(na, 1, ta)]["travel"].mean()
                    for na in ASSEMBLERS for ta in ASSEMBLY_TIMES])
    s_tr = np.mean([1 - t[(na, 4, ta)]["travel"].mean() / t[(na, 2, ta)]["travel"].mean()
                    for na in ASSEMBLERS for ta in ASSEMBLY_TIMES])
    eff = ", ".join(f"{slow[r]:.2f} (N_d/N_a = {r})" for r in RATIOS)
    return (
        Claim("When the assembly time is large, the construction time decreases "
              "proportional to the number of assembly robots",
              "Sec. III-B, Fig. 4(a)",
              f"T_a = 20 s: efficiency T(1) / (10 T(10)) = {eff}",
              Verdict.HOLDS if max(slow.values()) >= PROPORTIONAL else Verdict.FAILS),
        Claim("The parallelism is good when a robot has a large assembly time (and less so "
              "when it is small)", "Sec. III-B",
              "efficiency at N_a = 10, T_a = 1 s: " + ", ".join(
                  f"{fast[r]:.2f} (N_d/N_a = {r})" for r in RATIOS) + "; at 20 s: " + eff,
              Verdict.HOLDS if all(fast[r] < slow[r] for r in RATIOS) else
              Verdict.DIFFERS if fixed[1.0] < fixed[20.0] else Verdict.FAILS,
              "" if all(fast[r] < slow[r] for r in RATIOS) else
              "the grid grows the deliverers with the assemblers (N_d/N_a fixed), so where "
              "delivery bounds the time (small T_a) the team that delivers grows too. "
              f"Ablation, N_d = {FIXED_ND} for every N_a: efficiency at N_a = 10 "
              f"{fixed[1.0]:.2f} (T_a = 1 s) against {fixed[20.0]:.2f} (T_a = 20 s)"),
        Claim("Increasing the number of delivery robots is more effective when the number "
              "of assembly robots is small", "Sec. III-B, Fig. 4(b)",
              "mean delivery travel saved going from N_d/N_a = 1 to 4 (Fig. 4(b), mean over "
              "T_a): " + ", ".join(f"{travel_saved[na]:.0f} m (N_a = {na})"
                                   for na in ASSEMBLERS) +
              "; construction time saved at T_a = 20 s: " + ", ".join(
                  f"{100 * gain[na]:.0f} % (N_a = {na})" for na in ASSEMBLERS),
              Verdict.HOLDS if travel_saved[1] > travel_saved[10] else Verdict.FAILS),
        Claim("Too many delivery robots do not reduce the average distance and the "
              "construction time much (the slopes become flat)", "Sec. III-B, Fig. 4",
              f"mean over the grid, time saved 1 -> 2 per assembler {100 * first:.0f} %, "
              f"2 -> 4 {100 * second:.0f} %; travel {100 * f_tr:.0f} % and {100 * s_tr:.0f} %",
              Verdict.HOLDS if second < first and s_tr < f_tr else Verdict.FAILS),
    )


def _csv(t: dict) -> str:
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["assemblers", "deliverers_per_assembler", "assembly_time", "runs",
                "completed", "time_mean", "time_sd", "travel_mean", "travel_sd", "efficiency"])
    for (na, r, ta), d in sorted(t.items()):
        w.writerow([na, r, ta, d["time"].size, int(d["completed"].sum()),
                    repr(float(d["time"].mean())), repr(float(d["time"].std())),
                    repr(float(d["travel"].mean())), repr(float(d["travel"].std())),
                    repr(efficiency(t, r, ta, na))])
    return out.getvalue()


def _plot(t: dict, path) -> None:
    """(a) time / 1000 and (b) travel against N_a, one line per (N_d/N_a, T_a), error bars
    one standard deviation over the seeds, as the paper; (c) the parallel efficiency."""
    from matplotlib.figure import Figure

    from trussim.render.figures import save_figure

    fig = Figure(figsize=(15.0, 4.6), dpi=100)
    axes = [fig.add_subplot(1, 3, k + 1) for k in range(3)]
    styles = {1.0: ":", 5.0: "--", 20.0: "-"}
    colours = {1: "#1f77b4", 2: "#ff7f0e", 4: "#2ca02c"}
    na = np.array(ASSEMBLERS)
    for r in RATIOS:
        for ta in ASSEMBLY_TIMES:
            d = [t[(n, r, ta)] for n in ASSEMBLERS]
            label = f"N_d = {r} N_a, T_a = {ta:g}"
            for ax, name, scale in ((axes[0], "time", 1e-3), (axes[1], "travel", 1.0)):
                ax.errorbar(na, [scale * x[name].mean() for x in d],
                            yerr=[scale * x[name].std() for x in d], ls=styles[ta],
                            color=colours[r], marker="o", ms=3, capsize=2, label=label)
            axes[2].plot(1.0 / na, [efficiency(t, r, ta, n) for n in ASSEMBLERS],
                         ls=styles[ta], color=colours[r], marker="o", ms=3, label=label)
    for ax, title, ylabel in ((axes[0], "(a) construction time", "time / 1000 [s]"),
                              (axes[1], "(b) mean delivery travel", "travel [m]"),
                              (axes[2], "(c) parallel efficiency", "T(1) / (N_a T(N_a))")):
        ax.set_title(title)
        ax.set_ylabel(ylabel)
        ax.set_xlabel("1 / N_a" if ax is axes[2] else "N_a (assembling robots)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=1)
    fig.tight_layout()
    save_figure(fig, path)
