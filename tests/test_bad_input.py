"""Bad input never costs a user their machine, their files or their results (issue 11).

Every case of tests/bad_input_cases.py (the README's "Bad input" table) runs under a memory
cap and a hang guard; run-folder replacement is interrupted at every step; the API and the CLI
refuse the same values with the same messages.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import resource
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from bad_input_cases import CASES, HERE, MEMORY_CAP_MB, run_case, run_subprocess, tri

import trussim
from trussim.cli import main
from trussim.envs import runfolder
from trussim.envs.runfolder import (
    OLD,
    check_out_dir,
    default_run_dir,
    recover_run_folder,
    write_run_folder,
)
from trussim.errors import ConfigError, StructureError, TrussimError
from trussim.models.truss import parse_structure

ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "MUJOCO_GL": "egl"}


def _cap() -> None:
    cap = MEMORY_CAP_MB * 2**20
    resource.setrlimit(resource.RLIMIT_AS, (cap, cap))


def test_every_case_in_one_capped_process(tmp_path):
    """All quick cases in one child under RLIMIT_AS (3 GB) and a hang guard (60 s a case)."""
    proc = subprocess.run([sys.executable, str(HERE), "all", "--quick"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=600, env=ENV,
                          preexec_fn=_cap)
    assert proc.returncode == 0, proc.stderr[-3000:]
    results = {r["id"]: r for r in map(json.loads, proc.stdout.splitlines())}
    assert set(results) == {c.id for c in CASES if not c.slow}
    failed = {k: r["problems"] for k, r in results.items() if r["problems"]}
    assert not failed, json.dumps(failed, indent=1)
    assert os.listdir(tmp_path) == []


@pytest.mark.slow
def test_every_case_in_its_own_capped_process():
    """Each case as a user runs it (python -m trussim.cli), in its own capped process: what
    MuJoCo's C code prints and MUJOCO_LOG.TXT in the current folder are caught here too."""
    with ThreadPoolExecutor(2) as pool:
        judged = list(pool.map(lambda c: (c.id, run_case(c, run_subprocess)[1]), CASES))
    failed = {k: problems for k, problems in judged if problems}
    assert not failed, json.dumps(failed, indent=1)


def test_case_list_meets_the_issue():
    kinds = [c.kind for c in CASES]
    assert len(CASES) >= 40
    assert kinds.count("structure") >= 12 and kinds.count("flag") >= 8
    assert kinds.count("filesystem") >= 8 and kinds.count("api") >= 6


def test_judge_catches_what_it_must():
    """The runner is not a rubber stamp: a wrong name, a written file, a second stderr line."""
    import dataclasses

    from bad_input_cases import by_id

    _, problems = run_case(dataclasses.replace(by_id("fifo"), names=("no such text",)))
    assert any("no such text" in p for p in problems)
    _, problems = run_case(dataclasses.replace(by_id("out-dotdot"), writes=()))
    assert any(p.startswith("wrote") for p in problems)
    _, problems = run_case(dataclasses.replace(by_id("fifo"), code=0))
    assert any("exit 2, expected 0" in p for p in problems)


# -- the API and the CLI: the same refusals, the same messages --------------------------------


def cli(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(argv))
        except SystemExit as exc:
            code = exc.code
    return code, out.getvalue(), err.getvalue()


SAME = [
    (["--assemblers", "0"], {"assemblers": 0}),
    (["--assemblers", "51"], {"assemblers": 51}),
    (["--deliverers", "x"], {"deliverers": "x"}),
    (["--speed", "fast"], {"speed": "fast"}),
    (["--speed", "nan"], {"speed": float("nan")}),
    (["--assembly-time", "-1"], {"assembly_time": -1.0}),
    (["--comm-range", "1e300"], {"comm_range": 1e300}),
    (["--max-time", "inf"], {"max_time": float("inf")}),
    (["--seed", "-3"], {"seed": -3}),
    (["--world", "physics", "--speed", "2"], {"world": "physics", "speed": 2.0}),
    (["--world", "physics", "--assemblers", "9"], {"world": "physics", "assemblers": 9}),
    (["--limit", "robots=0"], {"limits": {"robots": 0}}),
]


@pytest.mark.parametrize(("flags", "kwargs"), SAME, ids=[" ".join(f) for f, _ in SAME])
def test_api_and_cli_same_message(tmp_path, monkeypatch, flags, kwargs):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(TrussimError) as info:
        trussim.build("a-bridge", out="run", **kwargs)
    code, out, err = cli("build", "a-bridge", *flags, "--out", "run")
    assert (code, out) == (2, "")
    assert err == f"trussim build: error: {info.value}\n"
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("bad", [None, 123, b"a-bridge", ["a-bridge"]])
def test_api_structure_of_the_wrong_type(bad):
    with pytest.raises(StructureError, match="structure must be a built-in name"):
        trussim.build(bad)


def test_api_raises_only_trussims_errors():
    for kwargs in ({"out": 123}, {"speed": "fast"}, {"policy": 3}, {"order": None},
                   {"world": ["physics"]}, {"dim": "3"}, {"progress": "yes"},
                   {"limits": 5}, {"limits": {"nodes": "many"}}, {"seed": 2**70},
                   {"assemblers": 2.0}, {"max_time": "soon"}):
        with pytest.raises(TrussimError):
            trussim.build("a-bridge", **kwargs)
    for kwargs in ({"comm_range": "far"}, {"dim": 4}, {"max_steps": -1}, {"plot": 5},
                   {"seed": True}):
        with pytest.raises(TrussimError):
            trussim.partition("a-bridge", 4, **kwargs)


def test_help_holds_the_whole_exit_code_sentence(monkeypatch):
    monkeypatch.setenv("COLUMNS", "400")
    code, out, _ = cli("--help")
    assert code == 0
    text = " ".join(out.split())
    assert "1 ran but did not complete (the summary's reason says why), 2 bad input only" in text
    code, out, _ = cli("build", "--help")
    assert "--limit" in out and "robots=50" in " ".join(out.split())


# -- partition: settled only when the regions partition the site ------------------------------


def test_partition_that_never_happened_is_not_settled():
    result = trussim.partition("a-bridge", 4, comm_range=0.01)
    assert result["masses"] == pytest.approx([4.0] * 4)
    assert result["settled"] is False
    assert "add up to 16" in result["reason"] and "--comm-range" in result["reason"]
    fine = trussim.partition("a-bridge", 4)
    assert fine["settled"] is True and "reason" not in fine
    assert sum(fine["masses"]) == pytest.approx(4.0, abs=1e-9)


def test_partition_cli_exit_1_and_reason():
    code, out, err = cli("partition", "a-bridge", "--robots", "4", "--comm-range", "0.01",
                         "--json")
    result = json.loads(out)
    assert code == 1 and err == ""
    assert result["settled"] is False and "not a partition" in result["reason"]


# -- where the run goes -----------------------------------------------------------------------


@pytest.mark.parametrize("name", ["/elsewhere/abs", "../../x", "n" * 100, "a b/c\\d", "...",
                                  "-rf", "ünï"])
def test_default_run_dir_stays_under_runs(name):
    path = Path(default_run_dir(name, "kinematic", 0))
    assert path.parts[0] == "runs" and len(path.parts) == 2
    assert not path.name.startswith((".", "-"))
    assert len(path.name) <= 64 + len("-kinematic-s0")
    assert all(c.isascii() and (c.isalnum() or c in "._-") for c in path.name)


def test_unwritable_out_refused_before_the_build(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    ran = []
    monkeypatch.setattr("trussim.api.KinematicWorld.run", lambda self: ran.append(1))
    for out in ("/proc/x", "/proc/self/x/y", "", "r" * 300):
        with pytest.raises(ConfigError, match="--out"):
            trussim.build("a-bridge", out=out)
    assert not ran and os.listdir(tmp_path) == []


def test_out_through_a_missing_folder_lands_where_it_says(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "o").mkdir()
    (tmp_path / "tri.toml").write_text(tri())
    summary = trussim.build("tri.toml", assemblers=2, deliverers=2, out="o/nonexist/../x1")
    assert summary["completed"]
    assert sorted(os.listdir(tmp_path / "o")) == ["x1"]
    assert json.loads((tmp_path / "o/x1/summary.json").read_text()) == summary


# -- replacing a run folder, interrupted at every step ----------------------------------------


def run_writer(tag: str):
    """A writer whose run is complete when both files hold its tag."""

    def fill(folder: Path) -> None:
        (folder / "summary.json").write_text(json.dumps({"run": tag}))
        (folder / "run.json").write_text(json.dumps({"run": tag}))

    return fill


def which_run(folder: Path) -> str | None:
    """'old' or 'new' when `folder` holds that run complete, else None."""
    if not folder.is_dir() or sorted(os.listdir(folder)) != ["run.json", "summary.json"]:
        return None
    tags = {json.loads((folder / n).read_text())["run"] for n in ("summary.json", "run.json")}
    return tags.pop() if len(tags) == 1 else None


class Interrupt:
    """os.replace, os.rename and shutil.rmtree that raise KeyboardInterrupt at call k (and,
    with `stay`, at every later call: the handler itself is cut short, as by kill -9)."""

    def __init__(self, k: int, stay: bool):
        self.k, self.stay, self.calls, self.fired = k, stay, 0, False
        self.real = {"replace": os.replace, "rename": os.rename, "rmtree": shutil.rmtree}

    def wrap(self, name: str):
        real = self.real[name]

        def step(*args, **kwargs):
            self.calls += 1
            if self.calls == self.k or (self.stay and self.calls > self.k):
                self.fired = True
                raise KeyboardInterrupt(f"interrupt at step {self.calls} ({name})")
            return real(*args, **kwargs)

        return step

    def install(self, monkeypatch) -> None:
        monkeypatch.setattr(os, "replace", self.wrap("replace"))
        monkeypatch.setattr(os, "rename", self.wrap("rename"))
        monkeypatch.setattr(shutil, "rmtree", self.wrap("rmtree"))


@pytest.mark.parametrize("stay", [False, True], ids=["handler-runs", "handler-cut-short"])
def test_replacement_survives_an_interrupt_at_every_step(tmp_path, monkeypatch, stay):
    seen = set()
    for k in range(1, 30):
        root = tmp_path / f"k{k}"
        root.mkdir()
        out = root / "run"
        write_run_folder(out, run_writer("old"))
        cut = Interrupt(k, stay)
        with monkeypatch.context() as patch:
            cut.install(patch)
            with contextlib.suppress(KeyboardInterrupt):
                write_run_folder(out, run_writer("new"))
        if not cut.fired:
            assert which_run(out) == "new"
            break
        if not stay:  # the handler ran: the old or the new run at out, nothing beside it
            assert which_run(out) in ("old", "new"), (k, os.listdir(root))
        recover_run_folder(out)  # the next start
        state = which_run(out)
        assert state in ("old", "new"), (k, sorted(os.listdir(root)))
        assert os.listdir(root) == ["run"], (k, sorted(os.listdir(root)))
        seen.add(state)
        write_run_folder(out, run_writer("next"))  # and the next build works
        assert which_run(out) == "next" and os.listdir(root) == ["run"]
    else:
        pytest.fail("the replacement never finished without an interrupt")
    assert k >= 4, "fewer steps than a replacement needs: the injection misses some"
    assert seen == {"old", "new"}, "interrupts never hit both sides of the swap"


def test_interrupted_swap_is_undone_by_the_next_build(tmp_path, monkeypatch):
    """The state a kill -9 between the two renames leaves: no run folder, the old run aside."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "tri.toml").write_text(tri())
    write_run_folder(tmp_path / "run", run_writer("old"))
    os.replace(tmp_path / "run", tmp_path / f".run{OLD}")
    assert check_out_dir("run") == tmp_path / "run"  # accepted: the old run is a run
    summary = trussim.build("tri.toml", assemblers=2, deliverers=2, out="run")
    assert json.loads((tmp_path / "run/summary.json").read_text()) == summary
    assert sorted(os.listdir(tmp_path)) == ["run", "tri.toml"]


def test_a_file_put_in_out_during_the_run_is_kept_and_so_is_the_run(tmp_path):
    out = tmp_path / "run"
    write_run_folder(out, run_writer("old"))

    def fill(folder: Path) -> None:
        run_writer("new")(folder)
        (out / "notes.txt").write_text("mine")  # the user, while the run writes

    with pytest.raises(ConfigError, match="appeared") as info:
        write_run_folder(out, fill)
    assert (out / "notes.txt").read_text() == "mine" and which_run(tmp_path / "run") is None
    kept = [p for p in tmp_path.iterdir() if p.name.startswith("run.kept-")]
    assert len(kept) == 1 and which_run(kept[0]) == "new" and str(kept[0]) in str(info.value)


def test_foreign_file_named_and_kept(tmp_path):
    out = tmp_path / "run"
    write_run_folder(out, run_writer("old"))
    (out / "notes.txt").write_text("keep me")
    with pytest.raises(ConfigError, match=r"'notes\.txt'"):
        write_run_folder(out, run_writer("new"))
    assert (out / "notes.txt").read_text() == "keep me" and which_run(out) is None
    assert sorted(os.listdir(tmp_path)) == ["run"]


def test_stale_new_folder_of_a_killed_writer_is_cleaned_but_a_live_one_is_not(tmp_path):
    out = tmp_path / "run"
    stale = tmp_path / ".run.trussim-new-dead"
    stale.mkdir()
    live = tmp_path / ".run.trussim-new-live"
    live.mkdir()
    with runfolder._held(live):
        recover_run_folder(out)
    assert not stale.exists() and live.exists()


# -- far away ---------------------------------------------------------------------------------


def triangle(dx: float) -> dict:
    return {"name": "tri", "nodes": [[x + dx, y] for x, y in
                                     [[0.0, 0.0], [1.0, 0.0], [0.5, 0.8660254037844386]]],
            "grounded": [0, 1], "edges": [[0, 1, "side"], [1, 2, "side"], [2, 0, "side"]],
            "link_types": {"side": {"length": 1.0, "tolerance": 0.005}}}


@pytest.mark.parametrize("dx", [1e8, 1e9, -1001.0])
def test_far_structure_refused_by_name(dx):
    with pytest.raises(StructureError, match=r"node 0 at .* farther than 1000 m from the site"):
        parse_structure(triangle(dx), source="far.toml")


def test_structure_at_the_edge_of_the_range_builds_finite():
    summary = trussim.build(parse_structure(triangle(998.0)), assemblers=2, deliverers=2)
    assert summary["completed"] and summary["parts_placed"] == 6
    assert all(v == v for v in summary.values() if isinstance(v, float))


def test_moving_a_structure_within_range_keeps_its_result():
    """A triangle 500 m away builds as at the origin, up to rounding (1e-8 measured)."""
    at_origin = trussim.build(parse_structure(triangle(0.0)), assemblers=2, deliverers=2)
    moved = trussim.build(parse_structure(triangle(500.0)), assemblers=2, deliverers=2)
    # the same up to rounding at 500 m (H and the spread are themselves rounding-sized)
    assert moved == pytest.approx(at_origin, rel=1e-6, abs=1e-9)


# -- nothing before the error line ------------------------------------------------------------


def test_warnings_before_bad_input_are_dropped_and_kept_after_a_run(monkeypatch):
    """A RuntimeWarning raised on the way to a refusal does not precede its one line; one
    raised by a command that succeeds is still shown, after its output."""
    import warnings

    from trussim import cli as cli_module

    def refuses(args, out):
        warnings.warn("overflow on the way", RuntimeWarning, stacklevel=1)
        raise ConfigError("--thing 3: choose one of 1, 2")

    def succeeds(args, out):
        warnings.warn("worth knowing", RuntimeWarning, stacklevel=1)
        out.write("done\n")
        return 0

    def to_stderr(message, category, filename, lineno, file=None, line=None):
        sys.stderr.write(warnings.formatwarning(message, category, filename, lineno))

    # as outside pytest (which records warnings itself): shown on stderr, every time
    monkeypatch.setattr(warnings, "showwarning", to_stderr)
    monkeypatch.setattr(warnings, "filters", [])
    for name in ("build", "partition"):  # one that holds MuJoCo's log back, one that does not
        monkeypatch.setitem(cli_module.COMMANDS, name, refuses)
        code, out, err = cli(name, "a-bridge", *(["--robots", "2"] if name == "partition"
                                                 else []))
        assert (code, out) == (2, "")
        assert err == f"trussim {name}: error: --thing 3: choose one of 1, 2\n"
        monkeypatch.setitem(cli_module.COMMANDS, name, succeeds)
        code, out, err = cli(name, "a-bridge", *(["--robots", "2"] if name == "partition"
                                                 else []))
        assert (code, out) == (0, "done\n") and "worth knowing" in err


def test_mujoco_warning_held_back_then_shown(monkeypatch):
    """MuJoCo's warnings go to our handler while a command runs (no MUJOCO_LOG.TXT), are shown
    after a run, and the handler that was there before is put back."""
    import mujoco

    from trussim import cli as cli_module

    before = mujoco.get_mju_user_warning()

    def warns(args, out):
        mujoco.get_mju_user_warning()("a MuJoCo warning")
        return 0

    monkeypatch.setitem(cli_module.COMMANDS, "build", warns)
    code, _, err = cli("build")
    assert code == 0 and err == "MuJoCo warning: a MuJoCo warning\n"
    assert mujoco.get_mju_user_warning() == before
