"""What a sweep runs: build parameters fixed, over a grid, or as lists that vary together,
and seeds; from the command line or a small TOML file. This module owns the sweep file
format (TOML in, ``spec.json`` beside the results table out and back in).

A sweep file::

    structure = "a-bridge"            # fixed parameters: any build parameter
    seeds = "0-9"                     # or a list, [0, 1, 2]
    [grid]                            # every combination, the first name varying slowest
    assemblers = [1, 2, 4, 10]
    deliverers_per_assembler = [1, 2, 4]
    assembly_time = [1, 5, 20]
    [list]                            # lists of one length, taken together row by row

The points are in grid order, then list order, then seed order; a point is its parameters
and its seed, and that is what a resumed sweep matches rows by.
"""

from __future__ import annotations

import itertools
import json
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from trussim import checks
from trussim.errors import ConfigError
from trussim.paths import read_regular_file


def _flag(text: str) -> bool | str:
    """'true' or 'false' (anything else is left as text, for the build to refuse by name)."""
    return {"true": True, "false": False}.get(str(text).strip().lower(), text)


#: A sweep parameter: the `trussim.build` keyword it sets and how CLI text becomes a value.
_TEXT: Callable[[str], object] = str
PARAMETERS: dict[str, Callable[[str], object]] = {
    "structure": _TEXT, "world": _TEXT, "assemblers": checks.int_from_text,
    "deliverers": checks.int_from_text, "deliverers_per_assembler": checks.int_from_text,
    "assembly_time": checks.float_from_text, "speed": checks.float_from_text,
    "comm_range": checks.float_from_text, "policy": _TEXT, "order": _TEXT,
    "dim": checks.int_from_text, "max_time": checks.float_from_text, "failures": _TEXT,
    "fail_random": checks.int_from_text, "spares": checks.int_from_text,
    "rebuild_from": _TEXT, "alpha": checks.float_from_text, "switch_to": _TEXT,
    "switch_at": checks.float_from_text, "feed_forward": _flag,
}
#: (a point's failures: robot failures joined by '+', as --fail takes them one by one, or
#: 'none')
FAILURE_JOIN = "+"
MAX_POINTS = 1_000_000
MAX_SEEDS = 100_000
MAX_FILE_BYTES = 1 << 20


def _by_identity(value: object) -> str:
    """A value that is not plain data (a Truss given through the Python API) is that very
    object: a sweep that writes a table takes structures by name or file instead."""
    return f"<{type(value).__name__} at {id(value):#x}>"


@dataclass(frozen=True)
class SweepPoint:
    """One build of a sweep: its place in the sweep's order, its parameters, its seed."""

    index: int
    params: Mapping[str, object]
    seed: int

    @property
    def key(self) -> str:
        """What identifies the point whatever the order of its parameters."""
        return json.dumps({"params": dict(self.params), "seed": self.seed}, sort_keys=True,
                          default=_by_identity)

    def build_args(self) -> dict:
        """The keywords of `trussim.build` (`plan_build`) for this point."""
        args = dict(self.params)
        per = args.pop("deliverers_per_assembler", None)
        if per is not None:
            args["deliverers"] = per * args.get("assemblers", 4) \
                if isinstance(per, int) and isinstance(args.get("assemblers", 4), int) else per
        failures = args.pop("failures", None)
        if failures is not None:
            args["failures"] = [] if failures == "none" else str(failures).split(FAILURE_JOIN)
        args["seed"] = self.seed
        return args


@dataclass(frozen=True)
class SweepSpec:
    fixed: Mapping[str, object] = field(default_factory=dict)
    grid: tuple[tuple[str, tuple], ...] = ()
    lists: tuple[tuple[str, tuple], ...] = ()
    seeds: tuple[int, ...] = (0,)
    #: write every build's run folder (runs/<point>/ in the sweep's folder) as well as its row
    keep_runs: bool = False

    def __post_init__(self) -> None:
        names = [*self.fixed, *(n for n, _ in self.grid), *(n for n, _ in self.lists)]
        for name in names:
            if name not in PARAMETERS:
                raise ConfigError(f"sweep parameter {name!r}: unknown; choose from "
                                  f"{', '.join(PARAMETERS)}")
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ConfigError(f"sweep parameter {twice[0]!r} is given more than once (fixed, "
                              "grid or list): give it one place")
        if {"deliverers", "deliverers_per_assembler"} <= set(names):
            raise ConfigError("sweep parameters 'deliverers' and 'deliverers_per_assembler' "
                              "both set the deliverers: give one of them")
        for name, values in (*self.grid, *self.lists):
            if not values:
                raise ConfigError(f"sweep parameter {name!r}: no values to sweep over")
        lengths = {n: len(v) for n, v in self.lists}
        if len(set(lengths.values())) > 1:
            shown = ", ".join(f"{n} ({k})" for n, k in lengths.items())
            raise ConfigError(f"sweep lists vary together and need one length: {shown}")
        if not self.seeds:
            raise ConfigError("a sweep needs at least one seed")
        for s in self.seeds:
            checks.seed(s)
        if self.size() > MAX_POINTS:
            raise ConfigError(f"a sweep of {self.size()} builds: at most {MAX_POINTS}")

    def size(self) -> int:
        n = len(self.seeds) * (len(self.lists[0][1]) if self.lists else 1)
        for _, values in self.grid:
            n *= len(values)
        return n

    def points(self) -> list[SweepPoint]:
        rows = list(zip(*(v for _, v in self.lists), strict=True)) if self.lists else [()]
        out = []
        for combo in itertools.product(*(v for _, v in self.grid)):
            for row in rows:
                params = {**self.fixed, **dict(zip((n for n, _ in self.grid), combo,
                                                   strict=True)),
                          **dict(zip((n for n, _ in self.lists), row, strict=True))}
                first = len(out)
                out.extend([SweepPoint(first + i, params, s)
                            for i, s in enumerate(self.seeds)])
        return out

    def names(self) -> list[str]:
        """Every parameter, in the order the table shows them."""
        return [*self.fixed, *(n for n, _ in self.grid), *(n for n, _ in self.lists)]

    def to_dict(self) -> dict:
        d = {"fixed": dict(self.fixed), "grid": {n: list(v) for n, v in self.grid},
             "list": {n: list(v) for n, v in self.lists}, "seeds": list(self.seeds)}
        return {**d, "keep_runs": True} if self.keep_runs else d

    @classmethod
    def from_dict(cls, d: Mapping) -> SweepSpec:
        return cls(dict(d.get("fixed", {})),
                   tuple((n, tuple(v)) for n, v in d.get("grid", {}).items()),
                   tuple((n, tuple(v)) for n, v in d.get("list", {}).items()),
                   tuple(d.get("seeds", (0,))), bool(d.get("keep_runs", False)))


def parse_seeds(text: str) -> tuple[int, ...]:
    """'0-9', '0,3,5' or '7'."""
    out: list[int] = []
    for part in str(text).split(","):
        lo, dash, hi = part.strip().partition("-")
        a, b = checks.int_from_text(lo), checks.int_from_text(hi if dash else lo)
        if not isinstance(a, int) or not isinstance(b, int) or a > b or b - a >= MAX_SEEDS:
            raise ConfigError(f"--seeds {text!r}: give seeds as 0-9, 0,3,5 or 7 (non-negative "
                              f"integers, a range low-high of at most {MAX_SEEDS})")
        out.extend(range(a, b + 1))
    if len(out) > MAX_SEEDS:
        raise ConfigError(f"--seeds {text!r}: at most {MAX_SEEDS} seeds")
    return tuple(out)


def _seeds(value: object, where: str) -> tuple[int, ...]:
    if isinstance(value, str):
        return parse_seeds(value)
    if isinstance(value, int) and not isinstance(value, bool):
        return (value,)
    if isinstance(value, list) and all(isinstance(v, int) and not isinstance(v, bool)
                                       for v in value):
        return tuple(value)
    raise ConfigError(f"{where}: seeds must be a range text ('0-9'), an integer or a list of "
                      "integers")


def _assignment(text: str, flag: str) -> tuple[str, str]:
    name, eq, value = text.partition("=")
    name = name.strip().replace("-", "_")
    if not eq or not name:
        raise ConfigError(f"{flag} {text!r}: give NAME=VALUE (e.g. {flag} assemblers=4)")
    if name not in PARAMETERS:
        raise ConfigError(f"{flag} {text!r}: unknown parameter {name!r}; choose from "
                          f"{', '.join(PARAMETERS)}")
    return name, value


def from_flags(sets: Sequence[str], grids: Sequence[str], lists: Sequence[str],
               seeds: str | None, base: SweepSpec | None = None, keep_runs: bool = False
               ) -> SweepSpec:
    """A spec from the CLI's --set NAME=VALUE, --grid NAME=V1,V2 and --list NAME=V1,V2 (on
    top of a sweep file's spec, whose entries of the same names they replace)."""
    base = base or SweepSpec()
    fixed, grid, listed = dict(base.fixed), dict(base.grid), dict(base.lists)
    for flag, items, into in (("--set", sets, None), ("--grid", grids, grid),
                              ("--list", lists, listed)):
        for text in items:
            name, value = _assignment(text, flag)
            for other in (fixed, grid, listed):
                other.pop(name, None)
            parse = PARAMETERS[name]
            if into is None:
                fixed[name] = parse(value)
            else:
                into[name] = tuple(parse(v) for v in value.split(","))
    return SweepSpec(fixed, tuple(grid.items()), tuple(listed.items()),
                     base.seeds if seeds is None else parse_seeds(seeds),
                     base.keep_runs or keep_runs)


def load_spec(path: str | Path) -> SweepSpec:
    """A sweep file (TOML): fixed parameters at the top, [grid] and [list] tables, seeds."""
    raw = read_regular_file(path, MAX_FILE_BYTES, f"sweep file {path}")
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise ConfigError(f"sweep file {path}: not valid TOML ({e})") from None
    grid, listed = data.pop("grid", {}), data.pop("list", {})
    seeds = _seeds(data.pop("seeds", 0), f"sweep file {path}")
    keep = data.pop("keep_runs", False)
    if not isinstance(keep, bool):
        raise ConfigError(f"sweep file {path}: keep_runs must be true or false")
    for table, what in ((grid, "grid"), (listed, "list")):
        if not isinstance(table, dict):
            raise ConfigError(f"sweep file {path}: [{what}] must be a table of NAME = [values]")
        for name, values in table.items():
            if not isinstance(values, list):
                raise ConfigError(f"sweep file {path}: [{what}] {name} must be a list of "
                                  "values")
    for name, value in data.items():
        if isinstance(value, (dict, list)):
            raise ConfigError(f"sweep file {path}: {name!r} must be one value (a swept "
                              "parameter goes in [grid] or [list]); tables are grid and list")
    return SweepSpec(data, tuple((n, tuple(v)) for n, v in grid.items()),
                     tuple((n, tuple(v)) for n, v in listed.items()), seeds, keep)
