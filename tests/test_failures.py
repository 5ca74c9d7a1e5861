"""Robots that fail (Sec. IV-A) in the kinematic world: local detection, the partition
re-balancing, parts lost and counted, spares, and clear errors for bad schedules."""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest

from trussim.cli import main
from trussim.controllers.virtual_centre import FAILURE_TIMEOUT
from trussim.envs.failures import (
    RECOVERY_TOLERANCE,
    Failure,
    RobotKind,
    parse_failure,
    random_failures,
)
from trussim.envs.kinematic import KinematicConfig, KinematicWorld
from trussim.errors import ConfigError
from trussim.models.truss import load_structure


@pytest.fixture(scope="module")
def truss():
    return load_structure("a-bridge")


def _build(truss, seed=0, **kw):
    world = KinematicWorld(truss, KinematicConfig(assemblers=4, deliverers=4, **kw),
                           np.random.default_rng(seed))
    return world, world.run()


def _failures(*specs):
    return tuple(parse_failure(s) for s in specs)


def test_failure_specs_parse_and_bad_ones_are_named():
    assert parse_failure("assembler:1@300") == Failure(300.0, RobotKind.ASSEMBLER, 1)
    assert parse_failure("deliverer:0@2.5").robot == "deliverer0"
    for bad in ("assembler:1", "robot:1@5", "assembler:x@5", "assembler:1@-5", ""):
        with pytest.raises(ConfigError, match="KIND:INDEX@SECONDS"):
            parse_failure(bad)
    with pytest.raises(ConfigError, match=r"no assembler4.*assembler:0 to assembler:3"):
        KinematicConfig(failures=_failures("assembler:4@10"))
    with pytest.raises(ConfigError, match="between 0 and --max-time"):
        KinematicConfig(max_time=100.0, failures=_failures("assembler:1@200"))
    with pytest.raises(ConfigError, match="already set to fail"):
        KinematicConfig(failures=_failures("assembler:1@20", "assembler:1@30"))


def test_random_failures_come_from_their_own_stream():
    a = random_failures(2, 10, seed=3)
    assert a == random_failures(2, 10, seed=3) and a != random_failures(2, 10, seed=4)
    assert len({f.index for f in a}) == 2 and all(60.0 <= f.at <= 400.0 for f in a)


def test_neighbours_detect_a_failure_themselves_and_rebalance(truss):
    world, result = _build(truss, failures=_failures("assembler:1@230"), spares=1)
    s = result.summary
    assert s["completed"]
    (f,) = s["failures"]
    # found by the neighbours' own timeout, not told: no earlier than it allows
    assert f["detected_at"] == pytest.approx(230.0 + FAILURE_TIMEOUT)
    live = [0, 2, 3]
    agents = world.state.assemblers
    assert all(agents[i].roster.gone == {1} and agents[i].roster.team == set(live)
               for i in live)
    t, H, masses = result.trace["t"], result.trace["H"], result.trace["masses"]
    assert H[(t > 200.0) & (t < 230.0)].max() < 0.01
    assert H[(t >= 230.0) & (t < 230.5)].max() > 0.3  # its region is nobody's (Fig. 6)
    assert f["recovery_time"] is not None and f["recovery_time"] < 30.0
    late = t > 230.0 + f["recovery_time"]
    assert np.abs(masses[late][:, live] - 1.0).max() <= RECOVERY_TOLERANCE
    assert H[late].max() < 0.01


def test_a_part_in_a_failed_robots_hands_is_lost_and_counted(truss):
    # (assembler 1 is assembling at 230 s once deliverer 0 has failed at 200 s)
    specs = ("deliverer:0@200", "assembler:1@230", "assembler:2@400")
    world, result = _build(truss, failures=_failures(*specs), spares=1)
    s = result.summary
    assert s["completed"], s.get("reason")
    lost = [f["lost_part"] for f in s["failures"] if f["lost_part"] is not None]
    assert s["parts_lost"] == len(lost) >= 1
    by_robot = {f["robot"]: f for f in s["failures"]}
    assert by_robot["assembler1"]["state"] == "ASSEMBLING"
    ledger = world.ledger
    ledger.check()
    assert ledger.all_placed() and ledger.placed_count() == ledger.total
    assert set(lost) <= set(np.flatnonzero(ledger.status == 4).tolist())
    placed = [e["slot"] for e in result.events if e["event"] == "placed"]
    assert len(placed) == len(set(placed)) == ledger.total  # nothing placed twice


def test_without_spares_a_lost_part_ends_the_build_and_says_so(truss):
    _, result = _build(truss, failures=_failures("deliverer:0@200", "assembler:1@230"))
    s = result.summary
    assert not s["completed"] and s["reason"].startswith("out of parts")
    assert s["parts_lost"] == 1


def test_every_assembler_failing_ends_the_build(truss):
    _, result = _build(truss, spares=1, failures=_failures(*(f"assembler:{i}@{100 + 10 * i}"
                                                             for i in range(4))))
    assert not result.summary["completed"]
    assert "every assembler failed" in result.summary["reason"]


def test_a_build_is_the_same_until_its_first_failure(truss):
    _, plain = _build(truss, seed=2)
    _, failing = _build(truss, seed=2, fail_random=1, spares=1)
    at = failing.summary["failures"][0]["at"]
    before = [e for e in plain.events if e["t"] < at]
    assert before and before == [e for e in failing.events if e["t"] < at]
    assert failing.summary["completed"]


def test_cli_refuses_bad_failure_schedules_and_writes_nothing(tmp_path):
    out = tmp_path / "run"
    for flags in (["--fail", "assembler:9@100"], ["--fail", "robot:1@5"],
                  ["--fail", "assembler:1@200000"], ["--fail-random", "9"],
                  ["--spares", "-1"], ["--world", "physics", "--fail", "deliverer:7@5"]):
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = main(["build", "a-bridge", *flags, "--out", str(out), "--quiet"])
        assert code == 2, flags
        assert "--fail" in err.getvalue() or "--spares" in err.getvalue()
        assert not out.exists()


def test_decisions_around_a_failure_replay_without_the_world(truss):
    """The failure is the world's alone: the agents' decisions before, at and after it come
    from their observations only (replayed into deep copies with the world gone)."""
    from test_live_agents import record_decisions, replays

    world = KinematicWorld(truss, KinematicConfig(assemblers=4, deliverers=4, spares=1,
                                                  failures=_failures("assembler:1@40")),
                           np.random.default_rng(1))
    world.prepare()
    seen = record_decisions(world, rounds=160, every=2)
    times = [obs.time for _, obs, _ in seen]
    assert min(times) < 40.0 < 40.0 + FAILURE_TIMEOUT < max(times)
    # someone's decision took the failure in: a survivor that has counted it gone
    assert any(1 in c.broadcast.gone for _, _, c in seen if c.broadcast is not None)
    del world
    replays(seen)
