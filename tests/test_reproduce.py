"""`trussim reproduce`: figures write their PNG, CSV and report section; the verdicts follow
the measurements (they can fail); the report keeps other figures' sections; bad input is
refused before any work."""

from __future__ import annotations

import csv
import itertools

import numpy as np
import pytest

from trussim.cli import main
from trussim.errors import ConfigError
from trussim.reproduce import PAPER, fig23, fig56, reproduce
from trussim.reproduce import fig4 as fig4_module
from trussim.reproduce.report import REPORT, Claim, Section, Verdict, write_report


def _section(fig: str, measured: str) -> Section:
    return Section(fig, f"{fig} title", "setting", (Claim("c", "p", measured, Verdict.HOLDS),),
                   (f"{fig}/{fig}.png",))


def test_a_figure_run_again_replaces_only_its_section(tmp_path):
    write_report(tmp_path, [_section("fig4", "first"), _section("fig1", "one")], PAPER)
    write_report(tmp_path, [_section("fig4", "second")], PAPER)
    text = (tmp_path / REPORT).read_text()
    assert "| one |" in text and "| second |" in text and "| first |" not in text
    assert text.index("fig1 title") < text.index("fig4 title")  # (the paper's order)


def test_physics_rows_follow_their_figure_and_beyond_comes_last(tmp_path):
    from trussim.reproduce import SECTIONS

    write_report(tmp_path, [_section("team", "t"), _section("fig1-physics", "p")], SECTIONS)
    write_report(tmp_path, [_section("fig1", "k"), _section("fig10-physics", "q")], SECTIONS)
    text = (tmp_path / REPORT).read_text()
    order = [text.index(f"{f} title") for f in ("fig1", "fig1-physics", "fig10-physics",
                                                 "team")]
    assert order == sorted(order)


def test_fig1_writes_its_picture_data_and_claims(tmp_path, capsys):
    assert main(["reproduce", "fig1", "--runs", "1", "--out", str(tmp_path)]) == 0
    assert "report:" in capsys.readouterr().out
    rows = list(csv.DictReader((tmp_path / "fig1" / "fig1.csv").read_text().splitlines()))
    assert len(rows) == 3 * 3  # (4, 6 and 10 robots, three stopping rules)
    converged = [float(r["relative_spread"]) for r in rows if r["rule"] == "converged"]
    balance = [float(r["relative_spread"]) for r in rows if r["rule"] == "balance"]
    assert max(converged) < min(balance) and max(converged) < 0.01
    for name in ("fig1.png", "fig1-spread-start.png"):
        assert (tmp_path / "fig1" / name).stat().st_size > 10_000
    text = (tmp_path / REPORT).read_text()
    assert text.count("| **holds** |") == 3 and text.count("| **differs** |") == 1


def _table(time_of) -> dict:
    """A synthetic Fig. 4 table: construction time time_of(N_a, ratio, T_a), travel 1/N_d."""
    t = {}
    for na, r, ta in itertools.product(fig4_module.ASSEMBLERS, fig4_module.RATIOS,
                                       fig4_module.ASSEMBLY_TIMES):
        t[(na, r, ta)] = {"time": np.full(3, time_of(na, r, ta)),
                          "travel": np.full(3, 1000.0 / (na * r) ** 0.5),
                          "completed": np.ones(3, bool)}
    return t


def test_fig4_verdicts_follow_the_measurements():
    ideal = _table(lambda na, r, ta: 100.0 * ta / na * (1 + 1 / r))
    verdicts = [c.verdict for c in fig4_module._claims(ideal, {1.0: 0.5, 20.0: 0.9})]
    assert verdicts[0] is Verdict.HOLDS and verdicts[3] is Verdict.HOLDS
    flat = _table(lambda na, r, ta: 1000.0)  # more robots, no faster: not proportional
    assert fig4_module._claims(flat, {1.0: 0.5, 20.0: 0.9})[0].verdict is Verdict.FAILS
    # the same efficiency at both assembly times, and an ablation that does not explain it
    same = fig4_module._claims(ideal, {1.0: 0.9, 20.0: 0.5})[1]
    assert same.verdict is Verdict.FAILS


def test_the_theorems_bounds_and_the_deviation_by_parts_delivered():
    assert fig23.theorem1(np.array(156.0)) == pytest.approx(8.4759, abs=1e-4)  # m=156, n=10
    assert fig23.theorem2() == pytest.approx(1.2033, abs=1e-4)  # ln ln 10 / ln 2
    # three frames: nothing delivered, then 1 part (D = 3, 1: deviation 1), then 3 (D = 0, 4)
    build = {"demand": np.array([[2.0, 2.0], [3.0, 1.0], [0.0, 4.0]]),
             "delivered": np.array([0, 1, 3])}
    dev = fig23.deviation_by_delivered(build, 4)
    np.testing.assert_array_equal(dev[:4], [0.0, 1.0, 2.0, 2.0])
    assert np.isnan(dev[4])  # (never delivered)


def test_the_cost_recovery_after_a_failure():
    t = np.array([0.0, 499.0, 500.0, 501.0, 503.0, 510.0])
    before, peak, settle = fig56.recovery(t, np.array([1.0, 1e-4, 0.5, 0.2, 5e-4, 1e-4]))
    assert (before, peak, settle) == (1e-4, 0.5, 3.0)
    never = fig56.recovery(t, np.array([1.0, 1e-4, 0.5, 0.2, 0.1, 0.05]))
    assert never[2] == float("inf")


@pytest.mark.parametrize("args, match", [
    (("fig11",), "choose one of fig1, fig2"),
    (("fig2", "--world", "physics"), "fig2 is reproduced in the kinematic world so far"),
    (("fig4", "--world", "physics"), "fig4 is reproduced in the kinematic world so far"),
    (("fig1", "--world", "moon"), "--world"),
    (("fig1", "--runs", "0"), "--runs 0"),
])
def test_bad_reproductions_are_refused(tmp_path, capsys, args, match):
    assert main(["reproduce", *args, "--out", str(tmp_path / "r")]) == 2
    assert match in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
    with pytest.raises(ConfigError):
        reproduce(args[0], tmp_path / "r", runs=0 if "0" in args else 1,
                  world=args[args.index("--world") + 1] if "--world" in args else "kinematic")


@pytest.mark.slow
def test_the_physics_row_of_fig1_runs_through_a_resumable_sweep(tmp_path, capsys):
    """Three short MuJoCo builds (4, 6 and 8 assemblers), their run folders kept: the claims
    come from those folders, and a second run resumes without building again."""
    out = tmp_path / "r"
    assert main(["reproduce", "fig1", "--world", "physics", "--runs", "1", "--out",
                 str(out)]) == 0
    rows = list(csv.DictReader((out / "fig1" / "fig1-physics.csv").read_text().splitlines()))
    assert [int(r["robots"]) for r in rows] == [4, 6, 8]
    assert max(float(r["relative_spread"]) for r in rows) < 0.05
    runs = sorted((out / "fig1" / "physics-sweep" / "runs").iterdir())
    assert len(runs) == 3 and all((r / "states.npz").exists() for r in runs)
    assert (out / "fig1" / "fig1-physics-frame.png").stat().st_size > 10_000
    text = (out / REPORT).read_text()
    assert "<!-- fig1-physics -->" in text and text.count("| **holds** |") == 3
    stamp = [r.stat().st_mtime_ns for r in runs]
    assert main(["reproduce", "fig1", "--world", "physics", "--runs", "1", "--out",
                 str(out)]) == 0
    assert [r.stat().st_mtime_ns for r in runs] == stamp  # (resumed: nothing built again)


def test_the_smallest_team_within_a_budget_and_the_knee():
    from trussim.reproduce import team

    mean = {(na, nd): 1000.0 / na + 400.0 / nd for na in team.ASSEMBLERS
            for nd in team.DELIVERERS}
    # (within 600 s: 3 + 2 takes 533 s; no team of 4 robots is within it, 2 + 2 takes 700)
    assert team.smallest_team(mean, 600.0) == (3, 2)
    assert team.smallest_team(mean, 800.0) == (2, 2)
    assert team.smallest_team(mean, 10.0) is None
    # (N_a = 10: the fastest is 100 + 20 = 120 s; within 10 %, 132 s, from 400/nd <= 32)
    assert team.knee_of(mean, 10) == 16


def _write_many(args) -> None:
    folder, fig = args
    from trussim.reproduce import SECTIONS

    for k in range(30):
        write_report(folder, [_section(fig, f"{fig}-{k}")], SECTIONS)


def test_two_reproductions_into_one_folder_keep_both_sections(tmp_path):
    import multiprocessing

    with multiprocessing.get_context("fork").Pool(2) as pool:
        pool.map(_write_many, [(tmp_path, "fig5"), (tmp_path, "team")])
    text = (tmp_path / REPORT).read_text()
    assert "| fig5-29 |" in text and "| team-29 |" in text


def test_a_figure_table_keeps_its_floats_whole_and_its_columns_in_order(tmp_path):
    from trussim.reproduce.runs import write_records

    x = 0.1 + 0.2  # (0.30000000000000004: a rounding would lose the last digit)
    write_records(tmp_path / "t.csv", ("seed", "time", "done"),
                  [{"done": True, "time": x, "seed": 3, "extra": "left out"}])
    rows = list(csv.reader((tmp_path / "t.csv").open()))
    assert rows == [["seed", "time", "done"], ["3", repr(x), "True"]]
    assert float(rows[1][1]) == x
