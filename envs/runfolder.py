"""Run folders: every output of one build, written all at once or not at all.

Files are written into a fresh temporary folder beside the target, which is then renamed into
place, so a run that fails (or is interrupted) leaves no half-written folder behind.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from trussim.errors import ConfigError

SUMMARY = "summary.json"


def versions() -> dict[str, str]:
    """Versions of what shapes a result, for run.json (numbers, not the machine's clock)."""
    import mujoco
    import scipy

    from trussim import __version__

    return {"trussim": __version__, "numpy": np.__version__, "scipy": scipy.__version__,
            "mujoco": mujoco.__version__, "python": platform.python_version()}


def check_out_dir(out: str | os.PathLike) -> Path:
    """Refuse a target that exists and is not an earlier run folder (nothing is written)."""
    path = Path(out)
    ancestor = path.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if ancestor.exists() and not ancestor.is_dir():
        raise ConfigError(f"--out {path}: {ancestor} is a file, not a folder")
    if path.exists():
        if not path.is_dir():
            raise ConfigError(f"--out {path}: exists and is not a folder")
        if any(path.iterdir()) and not (path / SUMMARY).exists():
            raise ConfigError(f"--out {path}: folder exists, is not empty and is not a run "
                              "folder; choose a new or empty folder")
    return path


def dump_json(obj, path: Path) -> None:
    path.write_text(json.dumps(obj, indent=2, sort_keys=True) + "\n")


def write_run_folder(out: str | os.PathLike, writer: Callable[[Path], None]) -> Path:
    """Call writer(tmp) to fill a temporary folder, then move it to `out` in one step."""
    target = check_out_dir(out)
    parent = target.resolve().parent
    created = [p for p in (parent, *parent.parents) if not p.exists()]
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=parent))
    try:
        writer(tmp)
        tmp.chmod(0o755)
        old = None
        if target.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old.", dir=parent))
            os.replace(target, old / "run")
        os.replace(tmp, target)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        for folder in created:  # innermost first: leave no empty folders of ours behind
            try:
                folder.rmdir()
            except OSError:
                break
        raise
    return target


def write_events(events: list[dict], path: Path) -> None:
    with path.open("w") as fh:
        for e in events:
            fh.write(json.dumps(e, sort_keys=True) + "\n")


def write_npz(arrays: dict[str, np.ndarray], path: Path) -> None:
    """np.savez with fixed entry order, so equal arrays give equal bytes."""
    np.savez(path, **{k: np.asarray(arrays[k]) for k in sorted(arrays)})
