"""Time plots of run folders (render/plots.py): which PNGs, from which data, and refusals."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import imageio.v2 as imageio
import mujoco
import numpy as np
import pytest

import trussim
from trussim.envs.states import StateRecorder, write_states
from trussim.envs.trace import write_trace
from trussim.errors import ConfigError
from trussim.models.truss import parse_structure
from trussim.render.commands import add_commands
from trussim.render.plots import PLOTS, plot_run

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def square() -> dict:
    return {
        "name": "square",
        "link_types": {"side": {"length": 1.0, "tolerance": 0.005},
                       "diagonal": {"length": math.sqrt(2.0), "tolerance": 0.005}},
        "nodes": [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
        "grounded": [0, 1],
        "edges": [[0, 1, "side"], [1, 2, "side"], [2, 3, "side"], [0, 3, "side"],
                  [0, 2, "diagonal"]],
    }


@pytest.fixture(scope="module")
def kinematic_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("kinematic") / "run"
    trussim.build(parse_structure(square()), assemblers=3, deliverers=2, assembly_time=2.0,
                  out=out)
    return out


BALL = "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>"


def physics_like(folder: Path, with_trace: dict | None = None, n: int = 30) -> Path:
    """A physics-format folder for plots: states.npz of a ball, and a trace.npz whose rows
    say how many of 9 slots are placed (plots never open scene.mjb)."""
    folder.mkdir(parents=True)
    (folder / "scene.mjb").write_bytes(b"")
    model = mujoco.MjModel.from_xml_string(BALL)
    data = mujoco.MjData(model)
    recorder = StateRecorder(model, data, substeps=1)
    for tick in range(n):
        recorder.frame(tick, data)
        recorder.control(data.ctrl)
    write_states(recorder.arrays(), folder / "states.npz")
    placed = np.minimum(np.arange(n) // 5, 9)
    trace = {"t": np.arange(n) * 0.1, "positions": np.zeros((n, 4, 2)),
             "states": np.zeros((n, 4), dtype=int),
             "slot_placed": np.arange(9)[None, :] < placed[:, None], **(with_trace or {})}
    write_trace(trace, folder / "trace.npz")
    (folder / "summary.json").write_text(json.dumps({"structure": "square",
                                                     "parts_required": 9}))
    return folder


def looks_drawn(path: Path) -> None:
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    img = imageio.imread(path)
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 300
    assert img[..., :3].std() > 10  # not a blank canvas


def test_kinematic_run_gives_every_plot(kinematic_run, tmp_path):
    out = tmp_path / "plots"
    result = plot_run(kinematic_run, out)
    assert sorted(p.name for p in result.written) == sorted(PLOTS)
    assert result.skipped == {}
    assert sorted(p.name for p in out.iterdir()) == sorted(PLOTS)  # and no temporary files
    for p in result.written:
        looks_drawn(p)


def test_plots_follow_the_data(kinematic_run, tmp_path):
    """Different runs draw different pictures: the plots are made from the folder's data."""
    other = tmp_path / "other"
    trussim.build(parse_structure(square()), assemblers=2, deliverers=2, assembly_time=2.0,
                  seed=4, out=other)
    a, b = plot_run(kinematic_run, tmp_path / "a"), plot_run(other, tmp_path / "b")
    for pa, pb in zip(a.written, b.written, strict=True):
        assert pa.name == pb.name
        assert pa.read_bytes() != pb.read_bytes(), pa.name


def test_physics_folder_with_a_bare_trace_plots_parts_placed(tmp_path):
    result = plot_run(physics_like(tmp_path / "run"), tmp_path / "out")
    assert [p.name for p in result.written] == ["parts_placed.png"]
    assert set(result.skipped) == {"masses.png", "demand.png", "cost.png", "centres.png"}
    assert all("trace.npz lacks" in why for why in result.skipped.values())
    looks_drawn(result.written[0])


def test_physics_folder_with_trace_plots_everything(tmp_path):
    rng = np.random.default_rng(0)
    trace = {"demand": rng.normal(5, 1, (30, 2)),
             "masses": np.abs(rng.normal(1, 0.2, (30, 2))),
             "H": np.linspace(1, 0.01, 30),
             "centres": rng.uniform(0, 4, (30, 2, 2))}
    result = plot_run(physics_like(tmp_path / "run", trace), tmp_path / "out")
    assert sorted(p.name for p in result.written) == sorted(PLOTS)


def test_refusals_write_nothing(kinematic_run, tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        plot_run(tmp_path / "missing", tmp_path / "out")
    target = tmp_path / "file.txt"
    target.write_text("x")
    with pytest.raises(ConfigError, match="not a folder"):
        plot_run(kinematic_run, target)
    broken = physics_like(tmp_path / "broken")
    (broken / "states.npz").write_bytes(b"garbage")
    with pytest.raises(ConfigError, match=r"states\.npz"):
        plot_run(broken, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_plot_command(kinematic_run, tmp_path):
    parser = argparse.ArgumentParser(prog="trussim")
    handlers = add_commands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["plot", str(kinematic_run), "--out", str(tmp_path / "p")])
    lines: list[str] = []

    class Out:
        def write(self, s: str) -> None:
            lines.append(s)

    assert handlers["plot"](args, Out()) == 0
    text = "".join(lines)
    assert text.count("wrote ") == len(PLOTS)
    with pytest.raises(SystemExit):  # --out is required: argparse refuses
        parser.parse_args(["plot", str(kinematic_run)])
