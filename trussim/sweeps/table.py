"""A sweep's results table, the one writer and reader of its files.

``results.jsonl`` gets one line per finished build as it finishes (written whole and flushed
to disk, so a sweep killed at any moment leaves whole lines, and at most a torn last line
that a resumed sweep drops); that is what a resumed sweep reads. When the sweep ends, both
``results.jsonl`` and ``results.csv`` are rewritten in the sweep's order (each by a rename,
never half-written), so an interrupted and resumed sweep ends with the table an
uninterrupted one writes. ``spec.json`` records what the sweep is, so that a folder holding
another sweep's rows is refused rather than mixed.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from trussim.errors import ConfigError
from trussim.sweeps.spec import SweepPoint, SweepSpec

ROWS, CSV, SPEC = "results.jsonl", "results.csv", "spec.json"


@dataclass(frozen=True)
class Row:
    """A finished build: its point and its summary."""

    point: SweepPoint
    summary: Mapping[str, object]

    def to_json(self) -> str:
        return json.dumps({"point": self.point.index, "params": dict(self.point.params),
                           "seed": self.point.seed, "summary": self.summary}, sort_keys=True,
                          allow_nan=True)


def flatten(summary: Mapping[str, object], prefix: str = "") -> dict[str, object]:
    """Nested summaries as dotted keys ('reconfiguration.kept')."""
    out: dict[str, object] = {}
    for key, value in summary.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, f"{name}."))
        else:
            out[name] = value
    return out


def _cell(value: object) -> str:
    """One CSV cell: numbers as Python writes them (floats round-trip exactly), lists as
    JSON, None empty."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    if isinstance(value, (int, str)):
        return str(value)
    return json.dumps(value, sort_keys=True)


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.new")
    with open(tmp, "w", encoding="utf-8", newline="") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


class ResultsTable:
    def __init__(self, folder: Path, spec: SweepSpec, shown: str | None = None):
        self.folder = folder
        self.spec = spec
        self.shown = str(folder) if shown is None else shown  # (as the user gave it)
        self.rows: dict[str, Row] = {}

    def open(self) -> dict[str, Row]:
        """Make the folder, or take up an earlier run of this same sweep; the rows already
        there, by point key."""
        folder = self.folder
        folder.mkdir(parents=True, exist_ok=True)
        spec_file = folder / SPEC
        try:
            wanted = json.dumps(self.spec.to_dict(), sort_keys=True, indent=1)
        except TypeError:
            raise ConfigError("a sweep that writes its table takes every parameter as plain "
                              "data (a structure by name or file, not a Truss)") from None
        if spec_file.exists():
            if spec_file.read_text(encoding="utf-8") != wanted:
                raise ConfigError(f"--out {self.shown}: holds another sweep's results (its "
                                  f"{SPEC} differs from this sweep's); choose a new folder, or "
                                  "run that sweep to resume it")
        else:
            stray = sorted(p.name for p in folder.iterdir())
            if stray:
                raise ConfigError(f"--out {self.shown}: not a sweep folder: it holds "
                                  f"{stray[0]!r}; choose a new or empty folder")
            _atomic_write(spec_file, wanted)
        by_key = {p.key: p for p in self.spec.points()}
        self.rows = {}
        path = folder / ROWS
        if path.exists():
            whole = []
            for line in path.read_text(encoding="utf-8").splitlines(keepends=True):
                row = self._parse(line, by_key)
                if row is None:
                    break  # (a torn last line: the build that was being written reruns)
                whole.append(line)
                self.rows[row.point.key] = row
            _atomic_write(path, "".join(whole))
        return dict(self.rows)

    @staticmethod
    def _parse(line: str, by_key: Mapping[str, SweepPoint]) -> Row | None:
        if not line.endswith("\n"):
            return None
        try:
            d = json.loads(line)
            key = json.dumps({"params": d["params"], "seed": d["seed"]}, sort_keys=True)
            return Row(by_key[key], d["summary"])
        except (ValueError, KeyError, TypeError):
            return None

    def append(self, row: Row) -> None:
        """One finished build, on disk before this returns."""
        with open(self.folder / ROWS, "a", encoding="utf-8") as f:
            f.write(row.to_json() + "\n")
            f.flush()
            os.fsync(f.fileno())
        self.rows[row.point.key] = row

    def finish(self) -> list[Row]:
        """Both files, in the sweep's order; the rows."""
        rows = sorted(self.rows.values(), key=lambda r: r.point.index)
        _atomic_write(self.folder / ROWS, "".join(r.to_json() + "\n" for r in rows))
        _atomic_write(self.folder / CSV, to_csv(self.spec.names(), rows))
        return rows


def to_csv(names: list[str], rows: Iterable[Row]) -> str:
    """Every parameter, the seed, then every summary key (dotted), sorted; a summary key
    that is also a parameter's name shows once, as the parameter."""
    rows = list(rows)
    flat = [flatten(r.summary) for r in rows]
    keys = sorted({k for f in flat for k in f} - {*names, "seed", "point"})
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["point", *names, "seed", *keys])
    for r, f in zip(rows, flat, strict=True):
        writer.writerow([r.point.index, *(_cell(r.point.params.get(n)) for n in names),
                         r.point.seed, *(_cell(f.get(k)) for k in keys)])
    return out.getvalue()


def read_rows(folder: str | Path) -> list[dict]:
    """The rows of a finished sweep's results.jsonl, in its order."""
    path = Path(folder) / ROWS
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines()]
