"""Construction in order (Sec. IV-B, Figs. 7-8): H and the two masses of 2 + 2 ordered builds,
with and without the feed-forward F_i of Eq. 12, and the balance of Figs. 2-3.

Kinematic world: the lower-left-corner bridge (`a-bridge-corner`), 2 + 2, T_a = 5 s and 1 s,
seeds 0-9; the ablation without F_i, at the default parameters and without the step cap of
`CoverageParams.step_fraction` (seeds 0-2); the balance with 4 + 4 (Theorem 2 needs n > 2).
Physics world: run folders given with --physics (a-bridge-3d, --order connected).
Prints the figures the README quotes:
    python docs/ordered_figures.py [--seeds 10] [--physics RUN_DIR ...]
"""

from __future__ import annotations

import argparse
import json
import math
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from trussim.controllers.coverage import CoverageParams
from trussim.envs.kinematic import KinematicConfig, KinematicWorld
from trussim.envs.trace import read_trace
from trussim.machine import machine_line
from trussim.models.truss import load_structure

N = 2


def figures(t: np.ndarray, masses: np.ndarray, H: np.ndarray, start: float) -> dict:
    """The band of H and the masses' spread once the first coverage has settled."""
    after = t > start + 1e-9
    if not after.any():  # (the build ended with its first coverage)
        return dict.fromkeys(("H_max", "H_mean", "spread_max", "spread_q95"), float("nan"))
    m = masses[after]
    spread = np.abs(m.max(axis=1) - m.min(axis=1)) / m.mean(axis=1)
    return {"H_max": float(H[after].max()), "H_mean": float(H[after].mean()),
            "spread_max": float(spread.max()), "spread_q95": float(np.quantile(spread, 0.95))}


def kinematic(job: tuple[int, bool, float, int, float]) -> dict:
    seed, feed_forward, t_a, n, step_fraction = job
    truss = load_structure("a-bridge-corner")
    cfg = KinematicConfig(assemblers=n, deliverers=n, order="connected", assembly_time=t_a)
    params = CoverageParams(feed_forward=feed_forward, step_fraction=step_fraction)
    r = KinematicWorld(truss, cfg, np.random.default_rng(seed), coverage_params=params).run()
    s = r.summary
    out = figures(r.trace["t"], r.trace["masses"], r.trace["H"], s["coverage_time"])
    out.update(seed=seed, feed_forward=feed_forward, t_a=t_a, n=n, cap=step_fraction,
               completed=s["completed"], reason=s.get("reason") or "",
               time=s["construction_time"], dev=s["max_demand_deviation"],
               dev_parts=s["max_demand_deviation_parts"],
               dev_counted=s["max_demand_deviation_part_counts"])
    return out


def show(rows: list[dict], label: str) -> None:
    def stat(key: str) -> str:
        x = np.array([r[key] for r in rows if r["completed"]])
        return f"mean {x.mean():.3g}, worst {x.max():.3g}" if x.size else "n/a"
    done = sum(r["completed"] for r in rows)
    reasons = sorted({r["reason"][:60] for r in rows if not r["completed"]})
    why = f" ({'; '.join(reasons)})" if reasons else ""
    print(f"{label}: {done}/{len(rows)} completed{why}; construction time "
          f"{np.mean([r['time'] for r in rows]):.1f} s mean; H max {stat('H_max')}; masses' "
          f"spread max {stat('spread_max')}, 0.95 quantile {stat('spread_q95')}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--physics", nargs="*", default=[])
    args = ap.parse_args()
    print(machine_line())
    seeds = range(args.seeds)
    cases = {
        "2 + 2, T_a = 5 s, with F_i": [(s, True, 5.0, N, 0.5) for s in seeds],
        "2 + 2, T_a = 5 s, without F_i": [(s, False, 5.0, N, 0.5) for s in seeds],
        "2 + 2, T_a = 1 s, with F_i": [(s, True, 1.0, N, 0.5) for s in seeds],
        "2 + 2, T_a = 5 s, no step cap, with F_i": [(s, True, 5.0, N, 1e9) for s in seeds[:3]],
        "2 + 2, T_a = 5 s, no step cap, without F_i": [(s, False, 5.0, N, 1e9)
                                                      for s in seeds[:3]],
        "4 + 4, T_a = 5 s, with F_i": [(s, True, 5.0, 4, 0.5) for s in seeds],
    }
    jobs = [job for group in cases.values() for job in group]
    with ProcessPoolExecutor(2) as pool:
        rows = dict(zip(jobs, pool.map(kinematic, jobs), strict=True))
    for label, group in cases.items():
        show([rows[j] for j in group], f"kinematic a-bridge-corner {label}, seeds "
                                       f"{group[0][0]}-{group[-1][0]}")
    for label in ("2 + 2, T_a = 5 s, with F_i", "4 + 4, T_a = 5 s, with F_i"):
        group = [rows[j] for j in cases[label]]
        n = group[0]["n"]
        dev = np.array([r["dev_parts"] for r in group])
        counted = np.array([r["dev_counted"] for r in group])
        bound = math.log(math.log(n)) / math.log(2)
        print(f"balance (Figs. 2-3), ordered, {label}, local-max: max deviation of the "
              f"demanding mass over the mean part weight: mean {dev.mean():.2f}, sd "
              f"{dev.std():.2f}, range {dev.min():.2f}-{dev.max():.2f} parts; of parts "
              f"counted: mean {counted.mean():.2f}, range {counted.min():.0f}-"
              f"{counted.max():.0f}; Theorem 2's ln ln n / ln 2 = {bound:.2f} (n = {n})")
    for folder in map(Path, args.physics):
        s = json.loads((folder / "summary.json").read_text())
        tr = read_trace(folder / "trace.npz")
        f = figures(tr["t"], tr["masses"], tr["H"], s["coverage_time"])
        print(f"physics {folder.name}: completed {s['completed']}, construction time "
              f"{s['construction_time']:.1f} s, H max {f['H_max']:.3g}, masses' spread max "
              f"{f['spread_max']:.3g} (0.95 quantile {f['spread_q95']:.3g}), max deviation "
              f"{s['max_demand_deviation_parts']:.2f} parts")


if __name__ == "__main__":
    main()
