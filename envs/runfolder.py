"""Run folders: every output of one build, written all at once or not at all.

Files are written into a fresh temporary folder beside the target, which then takes the
target's place, so a run that fails (or is interrupted) leaves no half-written folder behind.
An existing target is replaced only when it holds nothing but a run's own files (a file the
user put there is never deleted), and the replacement is safe against an interrupt at any
point: see :func:`write_run_folder`.
"""

from __future__ import annotations

import contextlib
import json
import os
import platform
import re
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from trussim.errors import ConfigError
from trussim.paths import check_names, nearest_existing, probe_writable, text_path

SUMMARY = "summary.json"
OWN_FILES = frozenset({"summary.json", "timing.json", "run.json", "events.jsonl", "trace.npz",
                       "final_pose.json", "states.npz", "scene.mjb"})
"""Every file a run folder of either world may hold; anything else in a target is foreign."""
NEW, OLD, TRASH = ".trussim-new-", ".trussim-old", ".trussim-trash-"
"""Suffixes of a target's hidden siblings: `.NAME.trussim-new-XXXX` (a run being written),
`.NAME.trussim-old` (the run being replaced), `.NAME.trussim-trash-XXXX` (being deleted)."""


def versions() -> dict[str, str]:
    """Versions of what shapes a result, for run.json (numbers, not the machine's clock)."""
    import mujoco
    import scipy

    from trussim import __version__

    return {"trussim": __version__, "numpy": np.__version__, "scipy": scipy.__version__,
            "mujoco": mujoco.__version__, "python": platform.python_version()}


def default_run_dir(structure_name: str, world: str, seed: int) -> str:
    """``runs/<name>-<world>-s<seed>``, the name reduced to letters, digits and ``._-`` (no
    leading dot or dash, at most 64 characters), so that a structure's name (``/abs``,
    ``../../x``, 300 characters) can never place the folder anywhere but under ``runs/``."""
    safe = re.sub(r"[^A-Za-z0-9._-]+", "_", structure_name).lstrip("._-")[:64].rstrip(".")
    return os.path.join("runs", f"{safe or 'structure'}-{world}-s{seed}")


def _aside(target: Path) -> Path:
    return target.parent / f".{target.name}{OLD}"


def foreign_entries(folder: Path) -> list[str]:
    """Entries of `folder` that are not a run's own regular files, sorted."""
    return sorted(e.name for e in os.scandir(folder)
                  if e.name not in OWN_FILES or not e.is_file(follow_symlinks=False))


def check_out_dir(out: str | os.PathLike) -> Path:
    """The absolute target folder for a run, refused (nothing written) unless it can be
    written: a new folder in a writable place, an empty folder, or an earlier run folder that
    holds only a run's own files. Lexically normalised (``o/missing/../x`` is ``o/x``), and
    the temporary folder and the rename both use this one path."""
    text = text_path(out, "--out")
    target = Path(os.path.abspath(text))
    existing = nearest_existing(target)
    if existing == target:
        if os.path.islink(target) or not target.is_dir():
            raise ConfigError(f"--out {text}: exists and is not a folder; choose a new or "
                              "empty folder, or an earlier run folder")
        _refuse_foreign(text, target)
        existing = target.parent
    elif os.path.isdir(_aside(target)):  # an interrupted replacement: the old run comes back
        _refuse_foreign(text, _aside(target))
    check_names("--out", target.relative_to(existing), existing)
    probe_writable("--out", text, existing)
    return target


def _refuse_foreign(text: str, folder: Path) -> None:
    foreign = foreign_entries(folder)
    if foreign:
        more = f" (and {len(foreign) - 1} more)" if len(foreign) > 1 else ""
        raise ConfigError(f"--out {text}: not a run folder: it holds {foreign[0]!r}{more}, "
                          "which no run writes; a rebuild replaces the whole folder, so move "
                          "it away or choose a new or empty folder (a run folder holds only "
                          f"{', '.join(sorted(OWN_FILES))})")


def dump_json(obj, path: Path) -> None:
    path.write_text(json.dumps(obj, indent=2, sort_keys=True) + "\n")


def write_run_folder(out: str | os.PathLike, writer: Callable[[Path], None]) -> Path:
    """Call writer(tmp) to fill a temporary folder, then put it at `out` in its place.

    Why this is safe against an interrupt at any point (Ctrl-C, kill -9, power loss): the old
    run is moved aside to one fixed name, ``.NAME.trussim-old``, and only ever deleted after
    the new run is at `out` (renamed to a ``trash`` name first, so that ``-old`` always holds
    a complete run). Every state in between therefore has a complete run at `out`, or `out`
    missing with the complete old run at ``-old``; the exception handler here, or
    :func:`recover_run_folder` at the next start (every run calls it), puts that one back.
    Each step is one rename within a folder, which POSIX makes atomic. A symlink to versioned
    folders would be as safe, but would change what ``ls runs/`` shows; this keeps `out` a
    plain folder.
    """
    target = check_out_dir(out)
    recover_run_folder(target)
    parent = target.parent
    created = [p for p in (parent, *parent.parents) if not p.exists()]
    parent.mkdir(parents=True, exist_ok=True)
    new = Path(tempfile.mkdtemp(prefix=f".{target.name}{NEW}", dir=parent))
    try:
        with _held(new):
            writer(new)
            new.chmod(0o755)
            if os.path.lexists(target) and foreign_entries(target):
                new = _keep(new, target)  # a file appeared during the run: keep both
                raise ConfigError(f"--out {out}: a file not of a run appeared in it during the "
                                  f"run; this run was written to {new} instead")
            if os.path.lexists(target):
                os.replace(target, _aside(target))
            os.replace(new, target)
            _discard(_aside(target))
    except BaseException:
        _roll_back(new, target)
        for folder in created:  # innermost first: leave no empty folders of ours behind
            try:
                folder.rmdir()
            except OSError:
                break
        raise
    return target


def _keep(new: Path, target: Path) -> Path:
    kept = Path(tempfile.mkdtemp(prefix=f"{target.name}.kept-", dir=target.parent))
    os.replace(new, kept)
    return kept


def _roll_back(new: Path, target: Path) -> None:
    """After an exception in write_run_folder: the old run back at `target` if the new one
    is not there, the unfinished new folder removed."""
    if new.name.startswith(f".{target.name}{NEW}"):
        shutil.rmtree(new, ignore_errors=True)
    recover_run_folder(target)


def recover_run_folder(target: Path) -> None:
    """Finish or undo a replacement that an interrupt cut short (see write_run_folder)."""
    aside = _aside(target)
    if os.path.isdir(aside):
        if os.path.lexists(target):
            _discard(aside)  # the new run made it in
        else:
            os.replace(aside, target)  # cut between the two renames: the old run back
    if not target.parent.is_dir():
        return
    for entry in os.scandir(target.parent):
        if entry.name.startswith(f".{target.name}{TRASH}"):
            shutil.rmtree(entry.path, ignore_errors=True)
        elif entry.name.startswith(f".{target.name}{NEW}") and not _in_use(Path(entry.path)):
            shutil.rmtree(entry.path, ignore_errors=True)  # a writer killed before cleaning up


def _discard(folder: Path) -> None:
    if os.path.isdir(folder):
        trash = Path(tempfile.mkdtemp(prefix=f".{folder.name.split(OLD)[0][1:]}{TRASH}",
                                      dir=folder.parent))
        os.replace(folder, trash / "run")
        shutil.rmtree(trash, ignore_errors=True)


@contextlib.contextmanager
def _held(folder: Path):
    """An advisory lock on a folder being written, so that a concurrent start does not take
    it for the leftover of a killed run (the lock dies with its process)."""
    try:
        import fcntl
    except ImportError:  # no flock: leftovers are left alone
        yield
        return
    fd = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def _in_use(folder: Path) -> bool:
    try:
        import fcntl
    except ImportError:
        return True
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return False
    except OSError:
        return True
    finally:
        os.close(fd)


def write_events(events: list[dict], path: Path) -> None:
    with path.open("w") as fh:
        for e in events:
            fh.write(json.dumps(e, sort_keys=True) + "\n")


def read_events(path: Path) -> list[dict]:
    """events.jsonl back, one dict per line (what `write_events` wrote)."""
    with path.open() as fh:
        return [json.loads(line) for line in fh if line.strip()]
