"""`trussim reproduce FIG`: the paper's figures, each with its PNG, its data (CSV) and a
section of REPORT.md that sets the paper's claims beside what was measured.

Each figure is a function `run(Context) -> Section` (`RUNNERS`; its MuJoCo row, `--world
physics`, in `PHYSICS_RUNNERS`); `PAPER` lists every figure of the paper, and `travel` and
`team` go beyond it where it names future work (Sec. III-B).
"""

from __future__ import annotations

import importlib
import time
from pathlib import Path

from trussim.errors import ConfigError
from trussim.machine import machine_line
from trussim.reproduce.context import Context
from trussim.reproduce.report import Section, write_report

PAPER = tuple(f"fig{k}" for k in range(1, 11))
#: figure -> (module, function); one function may draw two figures (Figs. 5-6, 7-8)
RUNNERS = {"fig1": ("fig1", "run"), "fig2": ("fig23", "run_fig2"),
           "fig3": ("fig23", "run_fig3"), "fig4": ("fig4", "run"), "fig5": ("fig56", "run"),
           "fig6": ("fig56", "run"), "fig7": ("fig78", "run"), "fig8": ("fig78", "run"),
           "fig9": ("fig9", "run"), "fig10": ("fig10", "run"),
           # (beyond the paper, where it names future work)
           "travel": ("travel", "run"), "team": ("team", "run")}
#: the physics rows (`--world physics`): the figures the issue names, in MuJoCo
PHYSICS_RUNNERS = {"fig1": ("fig1", "run_physics"), "fig5": ("fig56", "run_physics"),
                   "fig6": ("fig56", "run_physics"), "fig7": ("fig78", "run_physics"),
                   "fig8": ("fig78", "run_physics"), "fig9": ("fig9", "run_physics"),
                   "fig10": ("fig10", "run_physics")}
FIGURES = tuple(RUNNERS)
WORLDS = {fig: ("kinematic", "physics") if fig in PHYSICS_RUNNERS else ("kinematic",)
          for fig in FIGURES}
#: the report's order: each figure, then its physics row
SECTIONS = (*(s for f in PAPER for s in (f, f"{f}-physics")), "travel", "team")
MAX_RUNS = 1000


def figures_for(name: str, world: str = "kinematic") -> tuple[str, ...]:
    if name == "all":
        return FIGURES if world == "kinematic" else tuple(PHYSICS_RUNNERS)
    if name not in FIGURES:
        raise ConfigError(f"reproduce {name!r}: choose one of {', '.join(FIGURES)} or all")
    return (name,)


def reproduce(name: str, out: str | Path, *, runs: int = 10, world: str = "kinematic",
              workers: int = 2, say=None) -> Path:
    """Run the figures of `name` (a figure or all) into `out`; the report's path."""
    from trussim import checks
    from trussim.paths import check_output_folder

    world = str(checks.choice("--world", world, ("kinematic", "physics")))
    figs = figures_for(name, world)
    runs = checks.integer("--runs", runs, 1, MAX_RUNS)
    workers = checks.integer("--workers", workers, 1, 1024)
    runners = RUNNERS if world == "kinematic" else PHYSICS_RUNNERS
    for fig in figs:
        if world not in WORLDS[fig]:
            raise ConfigError(f"reproduce {fig} --world {world}: {fig} is reproduced in the "
                              f"{', '.join(WORLDS[fig])} world so far")
    folder = check_output_folder("--out", out)
    folder.mkdir(parents=True, exist_ok=True)
    ctx = Context(folder, runs, world, workers, machine_line())
    sections: list[Section] = []
    # (figures drawn by one run, Figs. 5 and 6, run once)
    done: list[tuple[str, str]] = []
    for fig in figs:
        if runners[fig] in done:
            continue
        done.append(runners[fig])
        t0 = time.perf_counter()
        module, function = runners[fig]
        section = getattr(importlib.import_module(f"trussim.reproduce.{module}"), function)(ctx)
        wall = time.perf_counter() - t0
        sections.append(Section(section.fig, section.title,
                                f"{section.setting} Wall time {wall:.0f} s (of this "
                                "reproduction: builds already in its tables were not run "
                                "again).", section.claims,
                                section.files, section.notes))
        if say is not None:
            say(f"{fig}: {len(section.claims)} claims, {wall:.0f} s")
    return write_report(folder, sections, SECTIONS)
