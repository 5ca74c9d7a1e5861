"""Running a sweep: its builds in groups, on local processes or a Ray cluster, each finished
build written to the table as it comes in; points already in the table are not run again.

A group is the builds that differ only in what the partition does not depend on (the
deliverers, the assembly time, the policy, ...): they run one after another in one worker
and share the assemblers' coverage brain, whose memo of regions returns what the computation
would, bit for bit (see :mod:`trussim.envs.sweep`). So a point's row is the summary
`trussim build` gives for it, whichever engine, worker or group ran it.
"""

from __future__ import annotations

import multiprocessing
import os
import queue as queue_module
from collections.abc import Callable, Sequence
from enum import Enum
from pathlib import Path

from trussim.api import plan_build, run_build, run_kinematic
from trussim.errors import ConfigError
from trussim.models.truss import Truss, load_structure
from trussim.paths import check_output_folder
from trussim.sweeps.spec import SweepPoint, SweepSpec
from trussim.sweeps.table import ResultsTable, Row

#: parameters a group's builds may differ in: the partition does not see them
UNSHARED = frozenset({"deliverers", "deliverers_per_assembler", "assembly_time", "policy",
                      "max_time", "spares"})


class Engine(Enum):
    LOCAL = "local"
    RAY = "ray"


def default_workers() -> int:
    """Every core this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # (not on Linux)
        return os.cpu_count() or 1


def groups(points: Sequence[SweepPoint]) -> list[list[SweepPoint]]:
    """Points that can share a coverage brain, in the sweep's order within each; the groups
    with the most assemblers first, so that no long group starts last."""
    by_key: dict[str, list[SweepPoint]] = {}
    for p in points:
        # (a structure given as a Truss, through the Python API, by its identity)
        shared = sorted((k, v if isinstance(v, (str, int, float, type(None))) else id(v))
                        for k, v in p.params.items() if k not in UNSHARED)
        key = repr((shared, p.seed))
        by_key.setdefault(key, []).append(p)
    return sorted(by_key.values(), key=lambda g: -_assemblers(g[0]))


def _assemblers(p: SweepPoint) -> int:
    n = p.params.get("assemblers", 4)
    return n if isinstance(n, int) else 0


_TRUSSES: dict[str, Truss] = {}  # (per process: each structure loaded once)


def _truss(spec: object) -> object:
    if not isinstance(spec, str):
        return spec
    if spec not in _TRUSSES:
        _TRUSSES[spec] = load_structure(spec)
    return _TRUSSES[spec]


#: where a sweep that keeps its builds' run folders writes them, one folder per point
RUNS = "runs"


def run_name(p: SweepPoint) -> str:
    """A kept build's run folder, relative to the sweep's folder (the row says it too)."""
    return f"{RUNS}/{p.index:06d}"


def _plan(p: SweepPoint, out: Path | None = None):
    args = p.build_args()
    if "structure" in args:
        args["structure"] = _truss(args["structure"])
    return plan_build(**args, out=out)


def check_points(points: Sequence[SweepPoint]) -> None:
    """Every point's build parameters checked before any build starts; the first bad one
    named."""
    for p in points:
        try:
            _plan(p)
        except ConfigError as e:
            shown = ", ".join(f"{k}={v}" for k, v in p.params.items())
            raise ConfigError(f"sweep point {p.index} ({shown or 'defaults'}, seed {p.seed}): "
                              f"{e}") from None


def run_group(group: Sequence[SweepPoint], emit: Callable[[Row], None],
              keep: Path | None = None) -> None:
    """The builds of one group, one after another, sharing a coverage brain; with `keep`
    (the sweep's folder), each writes its run folder there and its row names it."""
    brain = None
    for p in group:
        plan = _plan(p, None if keep is None else keep / run_name(p))
        if plan.world == "kinematic":
            summary, brain = run_kinematic(plan, coverage=brain)
        else:
            summary = run_build(plan)
        emit(Row(p, summary if keep is None else {**summary, "run": run_name(p)}))


_QUEUE = None  # (a local worker's line to the parent)


def _worker_start(q) -> None:
    global _QUEUE
    _QUEUE = q


def _worker_group(job: tuple[list[SweepPoint], Path | None]) -> None:
    group, keep = job
    run_group(group, _QUEUE.put, keep)


def _rows_of_group(group: list[SweepPoint], keep: Path | None) -> list[Row]:
    rows: list[Row] = []
    run_group(group, rows.append, keep)
    return rows


def _run_local(jobs: list[list[SweepPoint]], workers: int, on_row: Callable[[Row], None],
               keep: Path | None = None) -> None:
    if not jobs:
        return
    if workers == 1 or len(jobs) == 1:
        for job in jobs:
            run_group(job, on_row, keep)
        return
    # fork where there is one: no `if __name__ == "__main__"` guard needed in the caller's
    # script, and it starts at once
    method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    ctx = multiprocessing.get_context(method)
    q = ctx.Queue()
    expected = sum(len(j) for j in jobs)
    with ctx.Pool(min(workers, len(jobs)), initializer=_worker_start, initargs=(q,)) as pool:
        done = pool.map_async(_worker_group, [(j, keep) for j in jobs], chunksize=1)
        got = 0
        while got < expected:
            try:
                row = q.get(timeout=0.2)
            except queue_module.Empty:
                if done.ready():
                    done.get()  # (a worker's exception comes up here)
                    if q.empty():
                        break
                continue
            on_row(row)
            got += 1
        done.get()


def _run_ray(jobs: list[list[SweepPoint]], workers: int, address: str | None,
             on_row: Callable[[Row], None], keep: Path | None = None) -> None:
    try:
        import ray
    except ImportError:
        raise ConfigError("--engine ray needs Ray, an optional extra: pip install "
                          "'trussim[ray]' (or use --engine local)") from None
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, num_cpus=None if address else workers,
                 include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(_rows_of_group)
        pending = [remote.remote(job, keep) for job in jobs]
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for rows in ray.get(ready):
                for row in rows:
                    on_row(row)
    finally:
        if started:
            ray.shutdown()


def run_sweep(spec: SweepSpec, out: str | Path | None, *, workers: int | None = None,
              engine: Engine | str = Engine.LOCAL, address: str | None = None,
              on_row: Callable[[Row, int, int], None] | None = None) -> list[Row]:
    """Every point of `spec` that `out` does not hold yet; the whole table, in the sweep's
    order (`out` None: nothing written, every point run). `on_row(row, done, total)` hears
    of each build as it is written."""
    engine = Engine(engine) if isinstance(engine, str) and engine in {e.value for e in Engine} \
        else engine
    if not isinstance(engine, Engine):
        raise ConfigError(f"--engine {engine!r}: choose one of "
                          f"{', '.join(e.value for e in Engine)}")
    workers = default_workers() if workers is None else workers
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"--workers {workers!r}: must be an integer of at least 1")
    if address is not None and engine is not Engine.RAY:
        raise ConfigError("--address is a Ray cluster's: give it with --engine ray")
    folder = None if out is None else check_output_folder("--out", out)
    if spec.keep_runs and folder is None:
        raise ConfigError("keep_runs writes each build's run folder into the sweep's folder: "
                          "give --out DIR")
    points = spec.points()
    check_points(points)
    table = None if folder is None else ResultsTable(folder, spec, str(out))
    have = {} if table is None else table.open()
    todo = [p for p in points if p.key not in have]
    total, rows = len(points), dict(have)

    def written(row: Row) -> None:
        rows[row.point.key] = row
        if table is not None:
            table.append(row)
        if on_row is not None:
            on_row(row, len(rows), total)

    jobs = groups(todo)
    keep = folder if spec.keep_runs else None
    if engine is Engine.RAY:
        _run_ray(jobs, workers, address, written, keep)
    else:
        _run_local(jobs, workers, written, keep)
    if table is None:
        return sorted(rows.values(), key=lambda r: r.point.index)
    return table.finish()
