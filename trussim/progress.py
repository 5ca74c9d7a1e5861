"""The progress line of a build on stderr: one line updated in place on a terminal, a line a
minute otherwise (a log file gets a readable history, not a flood of carriage returns)."""

from __future__ import annotations

import sys
import time
from typing import TextIO

from trussim.envs.world import Progress

TERMINAL_EVERY = 0.25  # s between redraws of the line on a terminal
LOG_EVERY = 60.0  # s between lines in a log


def describe(p: Progress, wall: float) -> str:
    """Parts placed of required, simulated time, real-time factor, estimated time left."""
    rate = p.sim_time / wall if wall > 0 else 0.0
    if 0 < p.placed < p.required:
        left = f"~{_duration(wall * (p.required - p.placed) / p.placed)} left"
    elif p.placed >= p.required:
        left = "settling"
    else:
        left = "time left unknown"
    return (f"{p.placed}/{p.required} parts placed, {p.sim_time:.1f} s simulated, "
            f"{rate:.1f}x real time, {left}")


def _duration(seconds: float) -> str:
    seconds = round(seconds)
    if seconds >= 3600:
        return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m"
    if seconds >= 60:
        return f"{seconds // 60}m{seconds % 60:02d}s"
    return f"{seconds}s"


class ProgressLine:
    """Called by the runner with each Progress; writes only to `stream` (stderr), never to
    stdout, so that --json output stays one JSON object."""

    def __init__(self, stream: TextIO | None = None, terminal: bool | None = None,
                 clock=time.monotonic):
        self.stream = stream if stream is not None else sys.stderr
        self.terminal = self.stream.isatty() if terminal is None else terminal
        self.clock = clock
        self.start = clock()
        self.last = self.start
        self.drawn = False

    def __call__(self, p: Progress) -> None:
        now = self.clock()
        if self.due(now):
            self.draw(now, describe(p, now - self.start))

    def due(self, now: float) -> bool:
        return now - self.last >= (TERMINAL_EVERY if self.terminal else LOG_EVERY)

    def draw(self, now: float, text: str, label: str = "progress") -> None:
        """The line in place on a terminal, a labelled line in a log."""
        self.last = now
        if self.terminal:
            self.stream.write(f"\r\x1b[K{text}")
            self.drawn = True
        else:
            self.stream.write(f"{label}: {text}\n")
        self.stream.flush()

    def close(self) -> None:
        """End the updating line, so that what follows starts on a line of its own."""
        if self.drawn:
            self.stream.write("\r\x1b[K")
            self.stream.flush()
            self.drawn = False


class SweepLine:
    """A sweep's progress on stderr: builds done of all, elapsed, time left estimated from
    the builds this run has done (those found in the table from an earlier run excluded)."""

    def __init__(self, stream: TextIO | None = None, terminal: bool | None = None,
                 clock=time.monotonic):
        self.line = ProgressLine(stream, terminal, clock)
        self.first: int | None = None  # builds done when this run's first one came in

    def __call__(self, row, done: int, total: int) -> None:
        line = self.line
        now = line.clock()
        if self.first is None:
            self.first = done - 1
        ran = done - self.first
        if done < total and not line.due(now):
            return
        wall = now - line.start
        left = f"~{_duration(wall * (total - done) / ran)} left" if done < total else "done"
        line.draw(now, f"{done}/{total} builds, {_duration(wall)} elapsed, {left}", "sweep")

    def close(self) -> None:
        self.line.close()
