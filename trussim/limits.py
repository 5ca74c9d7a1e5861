"""Limits on what one command may ask of the machine, checked before any work starts.

Every count a user controls (structure file size, nodes, edges, robots, the arrays a run
folder may expand to) has a default limit that keeps one command within a few hundred MB and,
for the kinematic world, a few minutes on a laptop. A user who wants more says so explicitly:
``--limit nodes=20000`` on the command line (repeatable), ``limits={"nodes": 20000}`` in
Python. No environment variable changes a limit: a result never depends on a hidden setting.

A limit can be raised up to its ceiling (far beyond what the code has been tried with; the
ceiling only keeps a typo such as ``nodes=1e12`` from costing the machine).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, fields, replace

from trussim.errors import ConfigError


@dataclass(frozen=True)
class Limits:
    """What one command may ask for; see the module docstring and README "Bad input"."""

    file_kb: int = 1024  # size of a structure file, KiB (read no further)
    nodes: int = 5000  # nodes of a structure
    edges: int = 20000  # edges of a structure
    link_types: int = 100  # link types of a structure (arrays per part type grow with them)
    robots: int = 50  # kinematic assemblers, deliverers (each), partition robots
    physics_robots: int = 8  # physics assemblers, deliverers (each)
    run_mb: int = 1024  # arrays of a run folder that plot / render read, MiB once expanded

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            ceiling = CEILINGS[f.name]
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= ceiling:
                raise ConfigError(f"--limit {f.name}={value!r}: must be an integer from 1 to "
                                  f"{ceiling}")


CEILINGS = {"file_kb": 1024 * 1024, "nodes": 1_000_000, "edges": 4_000_000,
            "link_types": 10_000, "robots": 10_000, "physics_robots": 64, "run_mb": 64 * 1024}
"""The most each limit may be raised to."""

DEFAULT = Limits()


def limits_help() -> str:
    """The --limit help text: every key, its default and its ceiling."""
    keys = ", ".join(f"{f.name}={f.default}" for f in fields(Limits))
    return (f"KEY=VALUE, repeatable: raise (or lower) a limit; keys and defaults: {keys} "
            "(file_kb: structure file size; robots: each kind, kinematic and partition; "
            "run_mb: arrays plot/render may expand)")


def make_limits(given: Limits | Mapping[str, int] | None) -> Limits:
    """A Limits from a Limits, a mapping of overrides, or None (the defaults)."""
    if given is None:
        return DEFAULT
    if isinstance(given, Limits):
        return given
    if not isinstance(given, Mapping):
        raise ConfigError(f"limits must be a Limits or a mapping of key to integer, got "
                          f"{type(given).__name__}; keys: {', '.join(CEILINGS)}")
    unknown = [k for k in given if k not in CEILINGS]
    if unknown:
        raise ConfigError(f"--limit {unknown[0]!r}: unknown limit; keys: {', '.join(CEILINGS)}")
    return replace(DEFAULT, **dict(given))


def parse_limit_flags(texts: Iterable[str] | None) -> Limits:
    """``--limit KEY=VALUE`` texts (each at most once) as Limits."""
    overrides: dict[str, int] = {}
    for text in texts or ():
        key, sep, value = text.partition("=")
        key = key.strip()
        if not sep or key not in CEILINGS:
            raise ConfigError(f"--limit {text!r}: expected KEY=VALUE with KEY one of "
                              f"{', '.join(CEILINGS)}")
        digits = value.strip()
        if not (digits.isascii() and digits.isdigit()) or len(digits) > 12:
            raise ConfigError(f"--limit {text!r}: expected a whole number from 1 to "
                              f"{CEILINGS[key]}")
        if key in overrides:
            raise ConfigError(f"--limit {key}: given twice")
        overrides[key] = int(digits)
    return make_limits(overrides)
