"""Robot failures (Sec. IV-A): the schedule a run is given, and how long the team took to
recover from each failure.

The schedule belongs to the world alone: at a failure's time the world stops the robot (no
more broadcasts, no more actions, and what it held is lost); no agent is ever shown it. The
neighbours find out for themselves (:class:`trussim.controllers.virtual_centre.Roster`).

A failure is written ``assembler:1@300`` (assembler 1 fails 300 simulated seconds after the
run starts) or ``deliverer:0@200``. Random failures (``--fail-random K``) draw K distinct
assemblers, each failing at a time uniform in ``RANDOM_WINDOW`` seconds of construction
after the first coverage, from a generator of their own: a build with random failures is
the same build as one without until the first of them.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from trussim.errors import ConfigError

#: Random failures fall this many seconds into construction (after the first coverage):
#: after the team has started building, and well before a 4 + 4 build of the built-in
#: bridges is done in either world (about 600 s kinematic, 1800 s physics).
RANDOM_WINDOW = (60.0, 400.0)
#: The failure generator's own stream: a child of the run's seed that the build's own
#: generator never draws from.
FAILURE_STREAM = 0xFA11
#: A team has re-balanced once every surviving assembler's mass is within this of an
#: equal share (normalised by the surviving team).
RECOVERY_TOLERANCE = 0.05

_SPEC = re.compile(r"^(assembler|deliverer):(\d+)@([0-9]*\.?[0-9]+(?:[eE][+-]?\d+)?)$")


class RobotKind(StrEnum):
    ASSEMBLER = "assembler"
    DELIVERER = "deliverer"


@dataclass(frozen=True, order=True)
class Failure:
    """Robot `index` of `kind` stops for good at `at` seconds of simulated time."""

    at: float
    kind: RobotKind
    index: int

    @property
    def robot(self) -> str:
        return f"{self.kind}{self.index}"

    def spec(self) -> str:
        return f"{self.kind}:{self.index}@{self.at:g}"


def parse_robot(robot: str, assemblers: int, deliverers: int) -> tuple[RobotKind, int]:
    """"assembler1" -> (ASSEMBLER, 1), checked against the team; a clear error otherwise."""
    teams = {RobotKind.ASSEMBLER: assemblers, RobotKind.DELIVERER: deliverers}
    kind = next((k for k in teams if robot.startswith(k.value)), None)
    index = robot[len(kind.value):] if kind is not None else ""
    if kind is None or not index.isdigit() or not 0 <= int(index) < teams[kind]:
        raise ConfigError(f"no robot {robot!r}: the team is assembler0-assembler"
                          f"{assemblers - 1} and deliverer0-deliverer{deliverers - 1}")
    return kind, int(index)


def note_detections(failures: list[dict], assemblers, alive, t: float) -> None:
    """For the record (the world reads this; no agent is told anything): when a surviving
    assembler first counted a failed one gone. `alive(k)`: assembler k has not failed."""
    for f in failures:
        if f["detected_at"] is None and f["robot"].startswith(RobotKind.ASSEMBLER.value):
            i = int(f["robot"][len(RobotKind.ASSEMBLER.value):])
            if any(i in a.roster.gone for k, a in enumerate(assemblers) if alive(k)):
                f["detected_at"] = t


def parse_failure(text: str) -> Failure:
    """``assembler:1@300`` -> Failure(300.0, ASSEMBLER, 1); a clear error otherwise."""
    m = _SPEC.match(str(text).strip())
    if m is None:
        raise ConfigError(f"--fail {text!r} is not a failure: write KIND:INDEX@SECONDS with "
                          f"KIND one of assembler, deliverer (e.g. assembler:1@300)")
    return Failure(float(m.group(3)), RobotKind(m.group(1)), int(m.group(2)))


def check_failures(failures: list[Failure], assemblers: int, deliverers: int,
                   max_time: float, fail_random: int = 0) -> tuple[Failure, ...]:
    """The schedule, sorted by time, after checking every robot exists, every time lies
    within the run, no robot fails twice, and `fail_random` more assemblers are left."""
    teams = {RobotKind.ASSEMBLER: assemblers, RobotKind.DELIVERER: deliverers}
    seen: set[str] = set()
    for f in failures:
        n = teams[f.kind]
        if not 0 <= f.index < n:
            raise ConfigError(f"--fail {f.spec()}: there is no {f.robot}; the team has {n} "
                              f"{f.kind}s ({f.kind}:0 to {f.kind}:{n - 1})")
        if not 0.0 <= f.at <= max_time:
            raise ConfigError(f"--fail {f.spec()}: the time must lie between 0 and --max-time "
                              f"({max_time:g} s)")
        if f.robot in seen:
            raise ConfigError(f"--fail {f.spec()}: {f.robot} is already set to fail")
        seen.add(f.robot)
    spared = assemblers - sum(f.kind is RobotKind.ASSEMBLER for f in failures)
    if not 0 <= fail_random <= spared:
        raise ConfigError(f"--fail-random {fail_random}: choose 0 to {spared} (the assemblers "
                          f"not already set to fail)")
    return tuple(sorted(failures))


def random_failures(k: int, assemblers: int, seed: int,
                    start: float = 0.0) -> tuple[Failure, ...]:
    """K distinct assemblers failing at times uniform in RANDOM_WINDOW after `start` (the
    end of the first coverage, as the world knows it), from the failure stream of `seed`."""
    if not 0 <= k <= assemblers:
        raise ConfigError(f"--fail-random {k}: choose 0 to {assemblers} (the assemblers)")
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(FAILURE_STREAM,)))
    who = rng.choice(assemblers, size=k, replace=False)
    when = rng.uniform(*RANDOM_WINDOW, size=k)
    return tuple(sorted(Failure(start + float(t), RobotKind.ASSEMBLER, int(i))
                        for i, t in zip(who, when, strict=True)))


@dataclass(frozen=True)
class Recovery:
    """After one failure: when the survivors' masses were equal shares again."""

    robot: str
    at: float
    recovered_at: float | None  # None: not within the run
    peak_cost: float  # the largest H between the failure and the recovery

    @property
    def time(self) -> float | None:
        return None if self.recovered_at is None else self.recovered_at - self.at


def recoveries(t: np.ndarray, masses: np.ndarray, H: np.ndarray, live: np.ndarray,
               failures: tuple[Failure, ...]) -> list[Recovery]:
    """Per assembler failure, the first trace row after it from which the live assemblers'
    masses stay within RECOVERY_TOLERANCE of 1 until the next failure (or the end).

    `live[k, i]`: assembler i is alive at row k (the world's own knowledge, for the record)."""
    out = []
    times = [f.at for f in failures] + [np.inf]
    for n, f in enumerate(failures):
        if f.kind is not RobotKind.ASSEMBLER:
            continue
        window = (t >= f.at) & (t < times[n + 1])
        rows = np.flatnonzero(window)
        if not rows.size:
            out.append(Recovery(f.robot, f.at, None, float("nan")))
            continue
        dev = np.array([np.abs(masses[k][live[k]] - 1.0).max() if live[k].any() else 0.0
                        for k in rows])
        bad = np.flatnonzero(dev > RECOVERY_TOLERANCE)
        # (it recovers after the last row that is still out of tolerance)
        first_good = 0 if not bad.size else int(bad[-1]) + 1
        if first_good >= rows.size:
            out.append(Recovery(f.robot, f.at, None, float(np.nanmax(H[rows]))))
            continue
        upto = rows[: first_good + 1]
        out.append(Recovery(f.robot, f.at, float(t[rows[first_good]]),
                            float(np.nanmax(H[upto]))))
    return out


def failure_summary(failures: list[dict], rows: list[dict], silent: dict[int, float],
                    assemblers: int, spares: int) -> dict:
    """summary.json's failure keys: each failure (when, what it was doing, the part lost,
    when a neighbour first counted it gone, how long the survivors took to re-balance)."""
    if not failures:
        return {"spares": spares, "failures": []}
    t = np.array([r["t"] for r in rows])
    masses = np.array([r["masses"] for r in rows])
    H = np.array([r["H"] for r in rows])
    dead_at = np.array([silent.get(i, np.inf) for i in range(assemblers)])
    live = t[:, None] < dead_at[None, :]
    schedule = tuple(Failure(f["at"], *parse_robot(f["robot"], assemblers, np.iinfo(int).max))
                     for f in failures)
    found = {r.robot: r for r in recoveries(t, masses, H, live, schedule)}
    out = []
    for f in failures:
        r = found.get(f["robot"])
        out.append({**f, **({} if r is None else {"recovery_time": r.time,
                                                    "peak_cost": r.peak_cost})})
    times = [f["recovery_time"] for f in out if f.get("recovery_time") is not None]
    return {"spares": spares, "failures": out,
            "recovery_time_max": max(times) if times else None}
