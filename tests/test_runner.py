"""The runner: every way a started run can end leaves exit 1 (130 for an interrupt), a
complete run folder and a reason; non-finite values are named with their robot; livelocks
end; a second interrupt leaves --out as it was."""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from trussim.cli import main
from trussim.controllers import messages
from trussim.envs import kinematic
from trussim.envs.kinematic import KinematicWorld
from trussim.envs.physics import PhysicsWorld
from trussim.envs.physics import world as physics
from trussim.envs.runner import error_reason, health_reason
from trussim.errors import SceneError

HERE = Path(__file__).resolve().parent
PORTAL = str(HERE / "data" / "portal.toml")
KINEMATIC_FILES = {"summary.json", "events.jsonl", "trace.npz", "run.json", "timing.json"}
PHYSICS_FILES = KINEMATIC_FILES | {"final_pose.json", "states.npz", "scene.mjb"}


def cli(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def ended(folder: Path, files: set[str]) -> dict:
    """The run folder is complete and its summary says the run did not complete."""
    assert files <= {p.name for p in folder.iterdir()}
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["completed"] is False and summary["reason"]
    return summary


def kinematic_build(tmp_path: Path, *extra: str) -> tuple[int, dict]:
    code, out, err = cli(["build", "a-bridge", "--out", str(tmp_path / "run"), "--json",
                          "--quiet", *extra])
    assert "Traceback" not in err
    return code, ended(tmp_path / "run", KINEMATIC_FILES) if code == 1 else json.loads(out)


def physics_build(tmp_path: Path, *extra: str) -> tuple[int, dict]:
    code, _, err = cli(["build", PORTAL, "--world", "physics", "--assemblers", "2",
                        "--deliverers", "2", "--max-time", "600", "--out",
                        str(tmp_path / "run"), "--json", "--quiet", *extra])
    assert "Traceback" not in err
    return code, ended(tmp_path / "run", PHYSICS_FILES)


def after_steps(cls, n: int, action):
    """cls.advance, calling action(world) once after its n-th step."""
    original = cls.advance

    def step(self):
        result = original(self)
        self._test_steps = getattr(self, "_test_steps", 0) + 1
        if self._test_steps == n:
            action(self)
        return result

    return step


# -- non-finite values ---------------------------------------------------------------------
def test_nan_position_names_the_robot(tmp_path, monkeypatch):
    def poison(world):
        world.state.d_movers[2].position = np.full(2, np.nan)  # deliverer2

    monkeypatch.setattr(KinematicWorld, "advance", after_steps(KinematicWorld, 200, poison))
    code, summary = kinematic_build(tmp_path)
    assert code == 1
    assert "deliverer2's position is not finite" in summary["reason"]


def test_nan_arm_command_names_the_robot_in_physics(tmp_path, monkeypatch):
    def poison(world):
        world.arms[1].state.goal[2] = np.nan  # assembler1's arm target, 3rd joint

    monkeypatch.setattr(PhysicsWorld, "advance", after_steps(PhysicsWorld, 30, poison))
    code, summary = physics_build(tmp_path)
    assert code == 1
    assert summary["reason"].startswith("fault: assembler1's ")
    assert "is not finite" in summary["reason"]


def test_health_reason_names_qpos_owner():
    class Fake:
        def health(self):
            from trussim.envs.world import Quantity

            yield Quantity("mass", ("assembler0", "assembler1"), np.array([1.0, 2.0]))
            yield Quantity("MuJoCo qpos", ("the scene", "part h1", "part h1"),
                           np.array([0.0, 1.0, np.inf]))

    assert health_reason(Fake()).startswith("fault: part h1's MuJoCo qpos is not finite")


# -- the World seam ------------------------------------------------------------------------
def test_observe_gives_only_what_is_in_range():
    """Decentralized in fact: a robot hears only the assemblers within its range."""
    from trussim.envs.kinematic import KinematicConfig
    from trussim.envs.world import Team
    from trussim.models.truss import load_structure

    r = 2.0
    world = KinematicWorld(load_structure("a-bridge"), KinematicConfig(comm_range=r),
                           np.random.default_rng(0))
    world.prepare()
    assert not world.begin().over
    world.state.movers[0].position = world.state.movers[0].position + np.array([0.0, 3 * r])
    a_obs = world.observe(Team.ASSEMBLERS)
    world.command(Team.ASSEMBLERS, [world.agents(Team.ASSEMBLERS)[i].step(o)
                                    for i, o in enumerate(a_obs)])
    d_obs = world.observe(Team.DELIVERERS)
    positions = {o.id: o.position for o in a_obs}
    assert len(a_obs[0].heard) == 0 and all(len(o.heard) == 2 for o in a_obs[1:])
    for obs in a_obs + d_obs:
        for b in obs.heard:
            assert np.linalg.norm(positions[b.id] - obs.position) <= r
        assert all(b.id != obs.id for b in obs.heard) or obs in d_obs


# -- livelocks -----------------------------------------------------------------------------
def deaf(cls):
    """Deliverers that never hear an assembler: they take parts out, ask no one, and bring
    them back, forever."""
    def make(**kw):
        return cls(**{**kw, "heard": ()})
    return make


def test_livelock_ends_a_kinematic_build(tmp_path, monkeypatch):
    monkeypatch.setattr(kinematic, "DelivererObservation", deaf(messages.DelivererObservation))
    original = KinematicWorld.__init__

    def short(self, *a, **kw):
        original(self, *a, **kw)
        self.livelock_time = 500.0

    monkeypatch.setattr(KinematicWorld, "__init__", short)
    code, summary = kinematic_build(tmp_path)
    assert code == 1 and summary["reason"].startswith("livelock: nothing placed for")
    assert "returns since the last placement" in summary["reason"]
    assert summary["construction_time"] < 1000.0


def test_livelock_ends_a_physics_build(tmp_path, monkeypatch):
    monkeypatch.setattr(physics, "DelivererObservation", deaf(messages.DelivererObservation))
    monkeypatch.setattr(PhysicsWorld, "livelock_time", 60.0)
    code, summary = physics_build(tmp_path)
    assert code == 1 and summary["reason"].startswith("livelock: nothing placed for")
    assert summary["simulated_time"] < 120.0


# -- errors inside a run -------------------------------------------------------------------
def test_scene_error_inside_a_run_is_a_fault_not_bad_input(tmp_path, monkeypatch):
    from trussim.controllers.ik import ArmIK

    def nowhere(self, *a, **kw):
        raise SceneError("no base pose reaches the target")

    from trussim.envs.physics.placement import Placing

    monkeypatch.setattr(Placing, "stand_candidates", lambda self, target: [])
    monkeypatch.setattr(ArmIK, "approach_base_pose", nowhere)
    code, summary = physics_build(tmp_path)
    assert code == 1
    assert summary["reason"].startswith("fault: SceneError: no base pose")
    assert "(at tests/test_runner.py:" in summary["reason"]


def test_runtime_error_in_an_agent_is_an_internal_error(tmp_path, monkeypatch):
    from trussim.controllers.assembler import AssemblerAgent

    original = AssemblerAgent.step
    calls = []

    def step(self, obs):
        calls.append(1)
        if len(calls) == 300:
            raise RuntimeError(f"assembler{self.id} holds a link it cannot place")
        return original(self, obs)

    monkeypatch.setattr(AssemblerAgent, "step", step)
    code, summary = kinematic_build(tmp_path)
    assert code == 1
    assert summary["reason"].startswith("internal error: RuntimeError: assembler")
    assert "test_runner.py" in summary["reason"] and "bug of trussim" in summary["reason"]


def test_no_spare_weld_is_an_internal_error_with_a_folder(tmp_path, monkeypatch):
    """(It was an IndexError from spare.pop() escaping as a traceback.)"""
    import dataclasses

    original = PhysicsWorld.__init__

    def no_spares(self, *a, **kw):
        original(self, *a, **kw)
        self.scene = dataclasses.replace(
            self.scene, welds=dataclasses.replace(self.scene.welds, spares=()))

    monkeypatch.setattr(PhysicsWorld, "__init__", no_spares)
    code, summary = physics_build(tmp_path)
    assert code == 1
    assert summary["reason"].startswith("internal error: InternalError: no spare weld left")
    assert "envs/physics/structure.py:" in summary["reason"]


def test_any_exception_in_a_run_ends_it_with_a_folder(tmp_path, monkeypatch):
    from trussim.envs.physics.structure import Structure

    def broken(self, part, slot, data):
        [].pop()

    monkeypatch.setattr(Structure, "weld_in", broken)
    code, summary = physics_build(tmp_path)
    assert code == 1 and "internal error: IndexError" in summary["reason"]


def test_error_reason_says_where():
    try:
        [].pop()
    except IndexError as exc:
        reason = error_reason(exc)
    assert reason.startswith("internal error: IndexError: pop from empty list (at tests/")


# -- interrupts ----------------------------------------------------------------------------
CHILD = """
import os, sys, time
import trussim.progress as p
p.LOG_EVERY = 0.0  # a progress line at once: the test knows the run has started
from trussim.envs.kinematic import KinematicWorld
from trussim.cli import main

if os.environ.get("SLOW_FINISH"):  # the run ends slowly: a second interrupt lands in it
    finish = KinematicWorld.finish

    def slow(self, reason):
        sys.stderr.write("finishing\\n")
        time.sleep(60)
        return finish(self, reason)

    KinematicWorld.finish = slow
sys.exit(main(sys.argv[1:]))
"""


def start_build(out: Path, **env_vars: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1", **env_vars)
    proc = subprocess.Popen([sys.executable, "-c", CHILD, "build", "a-bridge",
                             "--assemblers", "10", "--deliverers", "10", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    line = proc.stderr.readline()
    assert line.startswith("progress: "), line
    return proc


def earlier_run(tmp_path: Path) -> tuple[Path, dict[str, bytes]]:
    out = tmp_path / "run"
    tri = tmp_path / "tri.toml"
    sys.path.insert(0, str(HERE))
    from bad_input_cases import tri as tri_text

    tri.write_text(tri_text())
    assert cli(["build", str(tri), "--out", str(out), "--quiet"])[0] == 0
    return out, {p.name: p.read_bytes() for p in out.iterdir()}


def test_first_interrupt_ends_the_run_with_a_folder(tmp_path):
    out = tmp_path / "run"
    proc = start_build(out)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert stdout == ""
    lines = [x for x in stderr.splitlines() if not x.startswith("progress: ")]
    assert len(lines) == 1 and lines[0].startswith("trussim build: interrupted after")
    summary = ended(out, KINEMATIC_FILES)
    assert summary["reason"] == "interrupted" and summary["parts_placed"] < 156


def test_second_interrupt_aborts_and_leaves_out_as_it_was(tmp_path):
    out, before = earlier_run(tmp_path)
    proc = start_build(out, SLOW_FINISH="1")
    proc.send_signal(signal.SIGINT)
    for line in proc.stderr:  # progress lines, then the slow finish's
        if line.startswith("finishing"):
            break
    else:
        pytest.fail("the build ended before its finish")
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "aborted by an interrupt; nothing written" in stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


@pytest.mark.parametrize("terminal", [True, False])
def test_progress_line(terminal):
    from trussim.envs.world import Progress
    from trussim.progress import ProgressLine

    clock = iter([0.0, 30.0, 61.0, 200.0]).__next__
    stream = io.StringIO()
    line = ProgressLine(stream, terminal=terminal, clock=clock)
    line(Progress(10, 40, 120.0, 12, 1))  # 30 s
    line(Progress(20, 40, 240.0, 24, 2))  # 61 s
    text = stream.getvalue()
    if terminal:
        assert text.count("\r") == 2 and "\n" not in text
    else:
        assert text == ("progress: 20/40 parts placed, 240.0 s simulated, 3.9x real time, "
                        "~1m01s left\n")
