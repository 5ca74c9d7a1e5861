"""The one runner of both worlds: it starts a build, steps its world until the world says
it is over or the runner ends it, and hands back the world's result.

Why here and not in each world: how a run ends (a fault, a livelock, an interrupt, a bug)
must be the same in both worlds and must always leave a complete result behind, so that a
run folder is written and the summary says why the run stopped. The world decides what its
robots do; the runner decides whether the run goes on.
"""

from __future__ import annotations

import functools
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trussim.envs.world import Progress, Step, Team, World
from trussim.errors import InternalError, TrussimError

INTERRUPTED = "interrupted"
TEAMS = tuple(Team)  # (iterating an Enum class costs more than a tuple, every round)


class Interrupt:
    """A request to end the run at its next step (the CLI sets it on a first SIGINT)."""

    def __init__(self) -> None:
        self.requested = False


@dataclass
class _Livelock:
    """Nothing placed for the world's livelock_time while robots kept working (picking
    parts up and returning them, driving about): the run would go on until max-time."""

    limit: float
    placed: int = -1
    since: float = 0.0
    pickups: int = 0
    returns: int = 0

    def check(self, p: Progress) -> str | None:
        if p.placed != self.placed:
            self.placed, self.since = p.placed, p.sim_time
            self.pickups, self.returns = p.pickups, p.returns
            return None
        if p.sim_time - self.since <= self.limit:
            return None
        return (f"livelock: nothing placed for {p.sim_time - self.since:.0f} s (limit "
                f"{self.limit:.0f} s) while robots kept working: {p.pickups - self.pickups} "
                f"pick-ups and {p.returns - self.returns} returns since the last placement, "
                f"{p.placed} of {p.required} placed")


def health_reason(world: World) -> str | None:
    """The first value of the world that is NaN or infinite, named with its owner."""
    for q in world.health():
        values = np.asarray(q.values, dtype=float)
        if values.size == 0 or np.isfinite(values).all():
            continue
        rows = values.reshape(len(q.owners), -1) if len(q.owners) else values.reshape(1, -1)
        bad = int(np.flatnonzero(~np.isfinite(rows).all(axis=1))[0])
        owner = q.owners[bad] if q.owners else "the world"
        return f"fault: {owner}'s {q.name} is not finite ({rows[bad].tolist()})"
    return None


def error_reason(exc: BaseException) -> str:
    """What went wrong inside a run, and where: an error trussim raises on purpose (a robot
    with no place to stand) is a fault of the run; anything else is a bug of trussim."""
    where = _where(exc)
    what = f"{type(exc).__name__}: {exc}"
    if isinstance(exc, TrussimError) and not isinstance(exc, InternalError):
        return f"fault: {what} (at {where})"
    return f"internal error: {what} (at {where}); this is a bug of trussim, please report it"


def _where(exc: BaseException) -> str:
    """The innermost frame of the traceback inside trussim (file:line in function)."""
    frames = traceback.extract_tb(exc.__traceback__)
    root = Path(__file__).resolve().parents[1]
    ours = [f for f in frames if Path(f.filename).resolve().is_relative_to(root)]
    f = (ours or frames or [None])[-1]
    if f is None:
        return "unknown place"
    try:
        name = Path(f.filename).resolve().relative_to(root)
    except ValueError:
        name = Path(f.filename).name
    return f"{name}:{f.lineno} in {f.name}"


def run(world: World, *, interrupt: Interrupt | None = None,
        progress: Callable[[Progress], None] | None = None):
    """Drive `world` to its end and return its result (never raises for a run that has
    started: every way it can end is a reason in the result)."""
    step = _guarded(world, world.begin)
    livelock = _Livelock(world.livelock_time)
    every = max(1, int(world.health_every))
    n = 0
    one_round = functools.partial(_round, world)
    while not step.over:
        step = _guarded(world, one_round)
        n += 1
        if step.over:
            if step.reason is not None and step.reason.startswith("fault"):
                found = health_reason(world)  # a non-finite value the world's own check
                if found is not None:  # could not attribute: whose it is comes first
                    step = Step(True, f"{found}; {step.reason}")
            break
        if interrupt is not None and interrupt.requested:
            step = Step(True, INTERRUPTED)
            break
        if n % every == 0:
            reason = health_reason(world)
            p = world.progress()
            reason = reason or livelock.check(p)
            if reason is not None:
                step = Step(True, reason)
            elif progress is not None:
                progress(p)
    return world.finish(step.reason)


def _round(world: World) -> Step:
    """Each team observes and decides (assemblers first, so that deliverers hear their new
    broadcasts), then the world acts and advances."""
    observe, command = world.observe, world.command
    for team in TEAMS:
        agents = world.agents(team)
        command(team, [None if obs is None else agents[k].step(obs)
                       for k, obs in enumerate(observe(team))])
    return world.advance()


def _guarded(world: World, call: Callable[[], Step]) -> Step:
    """One call into the world; an exception ends the run with its reason (a non-finite
    value found in the world is the likelier cause, and is named first)."""
    try:
        return call()
    except Exception as exc:  # the run has started: it ends with a folder, never a traceback
        try:
            found = health_reason(world)
        except Exception:  # the world may be half-built: the first error is the one to report
            found = None
        return Step(True, found or error_reason(exc))

