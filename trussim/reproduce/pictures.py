"""Snapshots of a kinematic run laid out as the paper's multi-panel figures."""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np


def run_end(run_dir: Path) -> float:
    from trussim.render.runs import open_run

    return float(open_run(run_dir).summary["construction_time"])


def snapshot_grid(run_dir: Path, times: Sequence[float], path: Path, columns: int) -> None:
    """Top-down frames of the run at `times`, `columns` to a row, as one PNG."""
    import imageio.v3 as iio

    from trussim.render.topdown import snapshot

    with tempfile.TemporaryDirectory() as tmp:
        frames = []
        for k, t in enumerate(times):
            png = Path(tmp) / f"{k}.png"
            snapshot(run_dir, png, t=t, size=(640, 480))
            frames.append(iio.imread(png)[..., :3])
    rows = [np.concatenate(frames[i:i + columns], axis=1)
            for i in range(0, len(frames), columns)]
    iio.imwrite(path, np.concatenate(rows, axis=0))
