"""Argument checks shared by the Python API and the CLI, so that both refuse the same value
with the same message (naming the flag as the CLI spells it, and the valid range).

The CLI converts its text with :func:`int_from_text` / :func:`float_from_text`, which hand
anything that is not a number on unchanged, so the message is the one the API gives for it.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import numpy as np

from trussim.errors import ConfigError

MAX_SEED = 2**63 - 1
#: Upper bounds of the numeric flags: far beyond any sensible run, but finite, so that a
#: 1e300 never reaches the arithmetic of a world.
BOUNDS = {"--assembly-time": 1e6, "--speed": 100.0, "--comm-range": 1e6,
          "--max-time": 1e7, "--physics-max-time": 1e5, "--max-steps": 100_000,
          "--robots": 10_000, "--spares": 10_000}


def _shown(value: object) -> str:
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
        text = str(value)
        return text if len(text) <= 30 else f"{text[:27]}..."
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:37]}..."


def integer(flag: str, value: object, lowest: int, highest: int, hint: str = "") -> int:
    """An int (not a bool) in [lowest, highest]."""
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, bool)
    if not ok or not lowest <= value <= highest:  # type: ignore[operator]
        raise ConfigError(f"{flag} {_shown(value)}: must be an integer from {lowest} to "
                          f"{highest}{hint}")
    return int(value)  # type: ignore[arg-type]


def number(flag: str, value: object, highest: float, zero_ok: bool = False) -> float:
    """A finite real number in (0, highest] ([0, highest] with zero_ok)."""
    low = ">= 0" if zero_ok else "> 0"
    message = f"{flag} {_shown(value)}: must be a finite number {low} and at most {highest:g}"
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(message)
    try:
        x = float(value)
    except OverflowError:
        raise ConfigError(message) from None
    if not math.isfinite(x) or x > highest or x < 0 or (x == 0 and not zero_ok):
        raise ConfigError(message)
    return abs(x)  # -0.0 is 0


def choice(flag: str, value: object, choices: Sequence) -> object:
    """One of `choices` (compared with ==, bools excluded)."""
    if isinstance(value, bool) or value not in choices:
        valid = ", ".join(str(c) for c in choices)
        raise ConfigError(f"{flag} {_shown(value)}: choose one of {valid}")
    return value


def seed(value: object) -> int:
    return integer("--seed", value, 0, MAX_SEED)


def optional_path(flag: str, value: object) -> str | os.PathLike | None:
    """None, or a str / os.PathLike (the checks of where it leads come later)."""
    if value is None or isinstance(value, (str, os.PathLike)):
        return value
    raise ConfigError(f"{flag} must be a path (str or os.PathLike), got "
                      f"{type(value).__name__} {_shown(value)}")


def callback(flag: str, value: object) -> object:
    if value is not None and not callable(value):
        raise ConfigError(f"{flag} must be a callable or None, got {_shown(value)}")
    return value


def int_from_text(text: str) -> int | str:
    """CLI text as an int, or the text itself (refused by :func:`integer` as the API
    would refuse it). At most 30 digits: Python takes quadratic time beyond thousands."""
    stripped = text.strip()
    body = stripped[1:] if stripped[:1] in "+-" else stripped
    if body.isascii() and body.isdigit() and len(body) <= 30:
        return int(stripped)
    return text


def float_from_text(text: str) -> float | str:
    """CLI text as a float (nan and inf included, refused later), or the text itself."""
    if len(text) > 60:
        return text
    try:
        return float(text)
    except ValueError:
        return text
