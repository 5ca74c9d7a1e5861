"""REPORT.md, the one writer of it: a section per figure that sets what the paper states
beside what was measured, with a verdict per claim.

A figure run again replaces its own section and leaves the others as they are, so
`trussim reproduce fig1` and `trussim reproduce fig4` into one folder build one report.
"""

from __future__ import annotations

import fcntl
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

REPORT = "REPORT.md"
_SECTION = re.compile(r"<!-- (?P<fig>[a-z0-9]+(?:-physics)?) -->\n.*?<!-- /(?P=fig) -->\n",
                      re.S)


class Verdict(Enum):
    HOLDS = "holds"
    FAILS = "does not hold"
    DIFFERS = "differs"  # (because of a cause the claim names, shown by an ablation)


@dataclass(frozen=True)
class Claim:
    """One statement of the paper, what was measured, and the verdict (with its cause where
    it differs)."""

    claim: str
    paper: str
    measured: str
    verdict: Verdict
    cause: str = ""


@dataclass(frozen=True)
class Section:
    fig: str  # "fig1", or "fig1-physics" for its physics row
    title: str
    setting: str  # what was run (structure, team, seeds, world, machine, wall time)
    claims: tuple[Claim, ...]
    files: tuple[str, ...]  # what the figure wrote, relative to the report
    notes: str = ""

    def markdown(self) -> str:
        rows = "\n".join(
            f"| {_cell(c.claim)} | {_cell(c.paper)} | {_cell(c.measured)} | "
            f"**{c.verdict.value}** | {_cell(c.cause) or '-'} |" for c in self.claims)
        files = ", ".join(f"[{f}]({f})" for f in self.files)
        notes = f"\n{self.notes.strip()}\n" if self.notes.strip() else ""
        picture = next((f for f in self.files if f.endswith(".png")), None)
        shown = f"\n![{self.fig}]({picture})\n" if picture else ""
        return (f"<!-- {self.fig} -->\n## {self.title}\n\n{self.setting.strip()}\n\n"
                f"| claim | the paper | measured | verdict | cause |\n"
                f"|---|---|---|---|---|\n{rows}\n{notes}{shown}\nFiles: {files}\n"
                f"<!-- /{self.fig} -->\n")


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def write_report(folder: Path, sections: Sequence[Section], order: Sequence[str]) -> Path:
    """Merge `sections` into folder/REPORT.md (each replaces its figure's section), in
    `order`; written whole by a rename."""
    path = folder / REPORT
    # (two reproductions into one folder each merge their sections in turn: unlocked, the
    # one that read first dropped the other's section)
    with open(folder / f".{REPORT}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        have: dict[str, str] = {}
        if path.exists():
            for m in _SECTION.finditer(path.read_text(encoding="utf-8")):
                have[m.group("fig")] = m.group(0)
        for s in sections:
            have[s.fig] = s.markdown()
        body = "\n".join(have[f] for f in order if f in have)
        text = ("# trussim reproduces Yun & Rus, figure by figure\n\n"
                "Each section: what was run, and per claim of the paper what it states, what "
                "was measured and the verdict (holds, does not hold, or differs because of the "
                f"cause named). Written by `trussim reproduce`.\n\n{body}")
        tmp = path.with_name(f".{REPORT}.new")
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    return path
