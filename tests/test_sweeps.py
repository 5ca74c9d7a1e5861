"""`trussim sweep`: points in order, one table whose rows are the single builds', resumable
after a kill at any moment, the same on Ray as on local processes, bad input refused."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import trussim
from trussim.cli import main
from trussim.errors import ConfigError
from trussim.sweeps import SweepSpec, from_flags, load_spec, read_rows, run_sweep
from trussim.sweeps.engine import groups
from trussim.sweeps.spec import parse_seeds

SMALL = SweepSpec({"structure": "a-bridge"}, (("assemblers", (1, 2)),), (), (0, 1, 2))


def test_points_are_grid_then_lists_then_seeds():
    spec = SweepSpec({"world": "kinematic"},
                     (("assemblers", (1, 2)), ("assembly_time", (1.0, 5.0))),
                     (("deliverers", (3, 4)), ("policy", ("local-max", "probabilistic"))),
                     (7, 8))
    points = spec.points()
    assert len(points) == spec.size() == 2 * 2 * 2 * 2
    assert [p.index for p in points] == list(range(16))
    first = [(p.params["assemblers"], p.params["assembly_time"], p.params["deliverers"],
              p.params["policy"], p.seed) for p in points[:5]]
    assert first == [(1, 1.0, 3, "local-max", 7), (1, 1.0, 3, "local-max", 8),
                     (1, 1.0, 4, "probabilistic", 7), (1, 1.0, 4, "probabilistic", 8),
                     (1, 5.0, 3, "local-max", 7)]
    assert all(p.params["world"] == "kinematic" for p in points)
    assert len({p.key for p in points}) == 16


def test_deliverers_per_assembler_and_failures_become_build_arguments():
    p = SweepSpec({}, (("assemblers", (3,)), ("deliverers_per_assembler", (2,)),
                       ("failures", ("assembler:1@300+deliverer:0@20",)))).points()[0]
    args = p.build_args()
    assert args["deliverers"] == 6 and args["seed"] == 0
    assert args["failures"] == ["assembler:1@300", "deliverer:0@20"]


def test_a_group_shares_only_what_the_partition_sees():
    spec = SweepSpec({}, (("assemblers", (2, 4)), ("deliverers", (1, 2)),
                          ("assembly_time", (1.0, 5.0))), (), (0, 1))
    gs = groups(spec.points())
    assert len(gs) == 4 and all(len(g) == 4 for g in gs)
    assert [g[0].params["assemblers"] for g in gs] == [4, 4, 2, 2]  # (the big teams first)
    for g in gs:
        assert len({(p.params["assemblers"], p.seed) for p in g}) == 1


def test_every_row_is_the_single_build(tmp_path):
    spec = SweepSpec({"structure": "a-bridge"}, (("assemblers", (2,)),
                                                 ("deliverers_per_assembler", (1, 2))),
                     (("assembly_time", (1.0,)),), (0, 4))
    rows = run_sweep(spec, tmp_path / "s", workers=2)
    assert [r.point.index for r in rows] == [0, 1, 2, 3]
    for r in rows:
        p = r.point
        alone = trussim.build("a-bridge", assemblers=2,
                              deliverers=2 * p.params["deliverers_per_assembler"],
                              assembly_time=1.0, seed=p.seed)
        assert r.summary == alone
    table = read_rows(tmp_path / "s")
    assert [t["summary"] for t in table] == [json.loads(json.dumps(r.summary)) for r in rows]
    header = (tmp_path / "s" / "results.csv").read_text().splitlines()[0].split(",")
    assert header[:5] == ["point", "structure", "assemblers", "deliverers_per_assembler",
                          "assembly_time"]
    assert {"seed", "construction_time", "deliverers", "completed"} <= set(header)


def test_a_sweep_that_keeps_run_folders_writes_each_builds_own(tmp_path, capsys):
    """Kept run folders hold what `trussim build --out` writes for the point, bit for bit
    (the group's shared coverage brain changes nothing), and the row names its folder."""
    spec = SweepSpec({"structure": "a-bridge", "assemblers": 2},
                     (("assembly_time", (1.0, 5.0)),), (), (3,), keep_runs=True)
    rows = run_sweep(spec, tmp_path / "s", workers=1)
    assert [r.summary["run"] for r in rows] == ["runs/000000", "runs/000001"]
    for r in rows:
        alone = tmp_path / f"alone-{r.point.index}"
        trussim.build("a-bridge", assemblers=2, assembly_time=r.point.params["assembly_time"],
                      seed=3, out=alone)
        for name in ("summary.json", "events.jsonl", "trace.npz"):
            assert (tmp_path / "s" / r.summary["run"] / name).read_bytes() == \
                (alone / name).read_bytes(), name
    assert json.loads((tmp_path / "s" / "spec.json").read_text())["keep_runs"] is True
    header = (tmp_path / "s" / "results.csv").read_text().splitlines()[0].split(",")
    assert "run" in header
    # the same sweep from the CLI, resumed: nothing runs again, the table is the same
    before = (tmp_path / "s" / "results.csv").read_text()
    assert main(["sweep", "--set", "structure=a-bridge", "--set", "assemblers=2", "--grid",
                 "assembly_time=1.0,5.0", "--seeds", "3", "--keep-runs", "--quiet",
                 "--out", str(tmp_path / "s")]) == 0
    assert (tmp_path / "s" / "results.csv").read_text() == before
    with pytest.raises(ConfigError, match="keep_runs"):
        run_sweep(spec, None)


def _sweep_cli(out: Path) -> list[str]:
    return [sys.executable, "-m", "trussim.cli", "sweep", "--set", "structure=a-bridge",
            "--grid", "assemblers=1,2", "--seeds", "0-2", "--workers", "1", "--quiet",
            "--out", str(out)]


def test_a_killed_sweep_resumes_to_the_uninterrupted_table(tmp_path):
    whole = tmp_path / "whole"
    run_sweep(SMALL, whole, workers=1)
    killed = tmp_path / "killed"
    proc = subprocess.Popen(_sweep_cli(killed), env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    rows = killed / "results.jsonl"
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if rows.exists() and rows.read_text().count("\n") >= 2:
            break
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    left = rows.read_text().count("\n")
    assert 2 <= left < 6, left  # (killed part-way)
    assert not (killed / "results.csv").exists()  # (the table is written when all is done)
    # a torn last line, as a kill in the middle of a write would leave it, is dropped
    with open(rows, "a") as f:
        f.write('{"point": 5, "params": {"assem')
    again = subprocess.run(_sweep_cli(killed), capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    for name in ("results.csv", "results.jsonl", "spec.json"):
        assert (killed / name).read_text() == (whole / name).read_text(), name


def test_ray_gives_the_local_table(tmp_path):
    """On a real local Ray instance (Ray is the optional extra trussim[ray]; CI installs it,
    and where it is missing with CI set this fails)."""
    try:
        import ray  # noqa: F401
    except ImportError:
        if os.environ.get("CI"):
            pytest.fail("Ray is missing and CI is set: install trussim[ray]")
        pytest.skip("Ray is not installed: pip install 'trussim[ray]'")
    spec = SweepSpec({"structure": "a-bridge"}, (("assemblers", (1, 2)),), (), (0, 1))
    run_sweep(spec, tmp_path / "local", workers=2)
    run_sweep(spec, tmp_path / "ray", workers=2, engine="ray")
    for name in ("results.csv", "results.jsonl"):
        assert (tmp_path / "ray" / name).read_text() == (tmp_path / "local" / name).read_text()


def test_a_sweep_file_and_flags(tmp_path):
    f = tmp_path / "fig4.toml"
    f.write_text('structure = "a-bridge"\nseeds = "0-1"\n[grid]\nassemblers = [1, 2]\n'
                 'assembly_time = [1, 20]\n[list]\npolicy = ["local-max"]\n')
    spec = load_spec(f)
    assert spec.size() == 8 and spec.seeds == (0, 1)
    assert dict(spec.grid)["assembly_time"] == (1, 20)
    flagged = from_flags(["world=kinematic"], ["assembly-time=5,10,20"], [], "3", base=spec)
    assert flagged.fixed == {"structure": "a-bridge", "world": "kinematic"}
    assert dict(flagged.grid)["assembly_time"] == (5.0, 10.0, 20.0)
    assert flagged.seeds == (3,)
    assert from_flags([], ["feed_forward=true,False"], [], None).grid == (
        ("feed_forward", (True, False)),)


@pytest.mark.parametrize("make, match", [
    (lambda: SweepSpec({"speeed": 1}), "'speeed': unknown; choose from structure"),
    (lambda: SweepSpec({"assemblers": 2}, (("assemblers", (1,)),)), "more than once"),
    (lambda: SweepSpec({}, (("assemblers", ()),)), "no values"),
    (lambda: SweepSpec({}, (), (("assemblers", (1, 2)), ("deliverers", (1,)))), "one length"),
    (lambda: SweepSpec({"deliverers": 2}, (("deliverers_per_assembler", (1,)),)), "both"),
    (lambda: SweepSpec(seeds=()), "at least one seed"),
    (lambda: parse_seeds("3-1"), "--seeds '3-1'"),
    (lambda: from_flags([], ["colour=red"], [], None), "unknown parameter 'colour'"),
    (lambda: from_flags(["assemblers"], [], [], None), "NAME=VALUE"),
    (lambda: run_sweep(from_flags(["feed_forward=maybe"], [], [], None), None),
     "feed_forward 'maybe': must be True or False"),
])
def test_bad_sweeps_are_refused(make, match):
    with pytest.raises(ConfigError, match=match):
        make()


def test_a_bad_point_is_refused_before_any_build(tmp_path):
    spec = SweepSpec({"structure": "a-bridge"}, (("assemblers", (2, 0)),))
    with pytest.raises(ConfigError, match=r"sweep point 1 \(structure=a-bridge, assemblers=0, "
                                          r"seed 0\): --assemblers 0"):
        run_sweep(spec, tmp_path / "s")
    assert not (tmp_path / "s").exists()


def test_a_folder_of_another_sweep_is_refused(tmp_path, capsys):
    out = tmp_path / "s"
    spec = SweepSpec({"structure": "a-bridge"}, (("assemblers", (2,)),))
    run_sweep(spec, out)
    code = main(["sweep", "--set", "structure=a-bridge", "--grid", "assemblers=3",
                 "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "holds another sweep's results" in err
    assert read_rows(out)[0]["params"]["assemblers"] == 2
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    code = main(["sweep", "--grid", "assemblers=3", "--out", str(tmp_path / "other")])
    assert code == 2 and "not a sweep folder" in capsys.readouterr().err
    code = main(["sweep", "--grid", "assemblers=3", "--out", str(tmp_path / "e"),
                 "--engine", "spark"])
    assert code == 2 and "--engine 'spark': choose one of local, ray" in \
        capsys.readouterr().err


def test_the_progress_line_estimates_the_time_left_from_this_runs_builds():
    import io

    from trussim.progress import SweepLine

    now = [0.0]
    stream = io.StringIO()
    line = SweepLine(stream, terminal=False, clock=lambda: now[0])
    now[0] = 61.0
    line(None, 5, 10)  # (4 builds found from an earlier run: this run has done one)
    now[0] = 122.0
    line(None, 6, 10)
    lines = stream.getvalue().splitlines()
    assert lines == ["sweep: 5/10 builds, 1m01s elapsed, ~5m05s left",
                     "sweep: 6/10 builds, 2m02s elapsed, ~4m04s left"]
