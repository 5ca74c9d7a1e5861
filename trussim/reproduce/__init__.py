"""`trussim reproduce FIG`: the paper's figures, each with its PNG, its data (CSV) and a
section of REPORT.md that sets the paper's claims beside what was measured.

Each figure is a function `run(Context) -> Section` (`RUNNERS`: those built so far);
`PAPER` lists every figure of the paper.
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
           "fig9": ("fig9", "run"), "fig10": ("fig10", "run")}
FIGURES = tuple(RUNNERS)
WORLDS = {fig: ("kinematic",) for fig in FIGURES}
MAX_RUNS = 1000


def figures_for(name: str) -> tuple[str, ...]:
    if name == "all":
        return FIGURES
    if name not in FIGURES:
        raise ConfigError(f"reproduce {name!r}: choose one of {', '.join(FIGURES)} or all")
    return (name,)


def reproduce(name: str, out: str | Path, *, runs: int = 10, world: str = "kinematic",
              workers: int = 2, say=None) -> Path:
    """Run the figures of `name` (a figure or all) into `out`; the report's path."""
    from trussim import checks
    from trussim.paths import check_output_folder

    figs = figures_for(name)
    runs = checks.integer("--runs", runs, 1, MAX_RUNS)
    workers = checks.integer("--workers", workers, 1, 1024)
    world = str(checks.choice("--world", world, ("kinematic", "physics")))
    for fig in figs:
        if world not in WORLDS[fig]:
            raise ConfigError(f"reproduce {fig} --world {world}: {fig} is reproduced in the "
                              f"{', '.join(WORLDS[fig])} world so far")
    folder = check_output_folder("--out", out)
    folder.mkdir(parents=True, exist_ok=True)
    ctx = Context(folder, runs, world, workers, machine_line())
    sections: list[Section] = []
    # (figures drawn by one run, Figs. 5 and 6, run once)
    for fig in figs:
        if any(RUNNERS[fig] == RUNNERS[s.fig] for s in sections):
            continue
        t0 = time.perf_counter()
        module, function = RUNNERS[fig]
        section = getattr(importlib.import_module(f"trussim.reproduce.{module}"), function)(ctx)
        wall = time.perf_counter() - t0
        sections.append(Section(section.fig, section.title,
                                f"{section.setting} Wall time {wall:.0f} s.", section.claims,
                                section.files, section.notes))
        if say is not None:
            say(f"{fig}: {len(section.claims)} claims, {wall:.0f} s")
    return write_report(folder, sections, PAPER)
