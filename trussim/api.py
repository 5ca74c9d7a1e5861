"""One-call Python entry points; the CLI is a thin layer over these."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from trussim import checks
from trussim.controllers.construction import BUILD_ORDERS
from trussim.controllers.coverage import EqualMassCoverage, relative_spread
from trussim.controllers.deliverer import POLICIES
from trussim.envs.coverage_run import initial_deployment, run_coverage
from trussim.envs.failures import Failure, parse_failure
from trussim.envs.final_pose import write_final_pose
from trussim.envs.kinematic import KinematicConfig, KinematicWorld, depot_position
from trussim.envs.runfolder import (
    check_out_dir,
    dump_json,
    versions,
    write_events,
    write_run_folder,
)
from trussim.envs.runner import Interrupt
from trussim.envs.trace import write_trace
from trussim.envs.world import Progress
from trussim.errors import ConfigError
from trussim.limits import Limits, make_limits
from trussim.machine import machine
from trussim.models.density import target_density
from trussim.models.reconfig import Reconfiguration, reconfiguration
from trussim.models.truss import Truss, check_truss_limits, load_structure, parse_structure
from trussim.paths import check_output_file

if TYPE_CHECKING:
    from trussim.envs.physics import PhysicsConfig, PhysicsParams
    from trussim.models.parts import Pose

WORLDS = ("kinematic", "physics")
DEFAULT_STRUCTURE = "a-bridge-3d"
KINEMATIC_ONLY = {"assembly_time": "--assembly-time", "speed": "--speed", "dim": "--dim"}
"""Flags the physics world has no use for (its robots have their own actuators and reach)."""


def _truss(structure: str | os.PathLike | Truss, limits: Limits) -> Truss:
    """The structure, loaded within `limits`; a Truss given as such is held to them too."""
    if isinstance(structure, Truss):
        check_truss_limits(structure, limits)
        return structure
    return load_structure(structure, limits)


def _robots(flag: str, value: object, limits: Limits, world: str) -> int:
    key = "physics_robots" if world == "physics" else "robots"
    most = getattr(limits, key)
    return checks.integer(flag, value, 1, most, f" in the {world} world (raise the limit with "
                          f"--limit {key}=N)")


def partition(structure: str | os.PathLike | Truss, robots: int, *, seed: int = 0,
              comm_range: float = KinematicConfig.comm_range, dim: int = 2,
              max_steps: int = 3000,
              plot: str | os.PathLike | None = None,
              limits: Limits | Mapping[str, int] | None = None) -> dict:
    """Equal-mass partitioning alone: robots deployed beside the depot, Eq. 7 until settled.

    Every argument is checked (ConfigError / StructureError) before any work starts. The
    result's `settled` is true only for a partition: see `reason` otherwise.
    """
    limits = make_limits(limits)
    robots = _robots("--robots", robots, limits, "kinematic")
    seed = checks.seed(seed)
    comm_range = checks.number("--comm-range", comm_range, checks.BOUNDS["--comm-range"])
    dim = int(checks.choice("--dim", dim, (2, 3)))  # type: ignore[arg-type]
    max_steps = checks.integer("--max-steps", max_steps, 0, checks.BOUNDS["--max-steps"])
    if checks.optional_path("--plot", plot) is not None:
        check_output_file("--plot", plot)
    truss = _truss(structure, limits)
    density = target_density(truss, dim)
    controller = EqualMassCoverage(density, robots)
    rng = np.random.default_rng(seed)
    start = initial_deployment(density.site, depot_position(density), robots, rng)
    run = run_coverage(controller, start, comm_range=comm_range, max_steps=max_steps)
    result = {
        "structure": truss.name,
        "robots": robots,
        "seed": seed,
        "settled": bool(run.settled),
        "steps": run.steps,
        "masses": [float(m) for m in run.final_masses],
        "relative_spread": relative_spread(run.final_masses),
        "cost_history": [float(c) for c in run.cost],
        "positions": run.final_positions.tolist(),
    }
    if run.reason is not None:
        result["reason"] = run.reason
    if plot is not None:
        from trussim.render.figures import plot_partition

        plot_partition(density, run.final_positions, run.final_masses, plot,
                       title=f"{truss.name}: {robots} robots, seed {seed}, spread "
                             f"{result['relative_spread']:.3f}",
                       trajectory=run.positions)
    return result


@dataclass(frozen=True)
class BuildPlan:
    """A build with every argument checked: what :func:`run_build` carries out."""

    truss: Truss  # what the world builds over (a reconfiguration: the union of both)
    world: str
    seed: int
    config: KinematicConfig | PhysicsConfig
    out: Path | None
    rebuild: Reconfiguration | None = None  # `rebuild_from` given: what becomes what
    switch: Reconfiguration | None = None  # `switch_to` given: the target given mid-build
    #: physics: the poses of the parts standing at reset (from a finished physics run) ...
    standing: Mapping[str, Pose] | None = None
    build_first: bool = False  # ... or the source is built from nothing first, in this run


def plan_build(structure: str | os.PathLike | Truss = DEFAULT_STRUCTURE, *,
               world: str = "kinematic", assemblers: int = 4, deliverers: int = 4,
               assembly_time: float | None = None, speed: float | None = None,
               comm_range: float | None = None, policy: str = "local-max",
               order: str = "auto", dim: int | None = None, seed: int = 0,
               max_time: float | None = None,
               out: str | os.PathLike | None = None,
               limits: Limits | Mapping[str, int] | None = None,
               physics_params: PhysicsParams | None = None,
               failures: Sequence[str | Failure] = (), fail_random: int = 0,
               spares: int = 0, rebuild_from: str | os.PathLike | Truss | None = None,
               alpha: float = 1.0, switch_to: str | os.PathLike | Truss | None = None,
               switch_at: float | None = None, feed_forward: bool = True) -> BuildPlan:
    """Check every argument of :func:`build` (cheap ones first, the structure, then the
    output folder), so that bad input is refused before any work: nothing is written."""
    limits = make_limits(limits)
    world = str(checks.choice("--world", world, WORLDS))
    if switch_to is not None and world == "physics":
        raise ConfigError("--switch-at (a new target during the build) is built in the "
                          "kinematic world only so far: use --world kinematic, or in the "
                          "physics world --from STRUCTURE --to STRUCTURE (the first is built, "
                          "then reconfigured)")
    if (switch_to is None) != (switch_at is None) or (switch_to and rebuild_from):
        raise ConfigError("a new target during a build is STRUCTURE --to STRUCTURE "
                          "--switch-at SECONDS (without --from)")
    failing = _failures(world, failures, fail_random, spares)
    given = {"assembly_time": assembly_time, "speed": speed, "dim": dim}
    if world == "physics":
        for name, flag in KINEMATIC_ONLY.items():
            if given[name] is not None:
                raise ConfigError(f"{flag} is for the kinematic world only: physics robots move "
                                  "at their actuators' speeds and place parts as fast as their "
                                  f"arms do; leave {flag} out or use --world kinematic")
    if physics_params is not None and world != "physics":
        raise ConfigError("physics_params are the physics world's: leave them out or build "
                          "with world='physics'")
    seed = checks.seed(seed)
    if not isinstance(feed_forward, bool):
        raise ConfigError(f"feed_forward {feed_forward!r}: must be True or False")
    common = {
        "assemblers": _robots("--assemblers", assemblers, limits, world),
        "deliverers": _robots("--deliverers", deliverers, limits, world),
        # (None: the world's own default, KinematicConfig's or PhysicsConfig's)
        **({} if comm_range is None else {"comm_range": checks.number(
            "--comm-range", comm_range, checks.BOUNDS["--comm-range"])}),
        "policy": checks.choice("--policy", policy, POLICIES),
        "order": checks.choice("--order", order, BUILD_ORDERS),
    }
    bound = checks.BOUNDS["--physics-max-time" if world == "physics" else "--max-time"]
    if max_time is not None:
        max_time = checks.number("--max-time", max_time, bound)
    out = checks.optional_path("--out", out)
    if world == "physics":
        config = _physics_config(common, failing, max_time, physics_params, feed_forward)
    else:
        config = KinematicConfig(
            **common, **failing, max_time=100_000.0 if max_time is None else max_time,
            assembly_time=5.0 if assembly_time is None else checks.number(
                "--assembly-time", assembly_time, checks.BOUNDS["--assembly-time"], True),
            speed=1.0 if speed is None else checks.number("--speed", speed,
                                                          checks.BOUNDS["--speed"]),
            dim=2 if dim is None else int(checks.choice("--dim", dim, (2, 3))),  # type: ignore
            alpha=checks.number("--alpha", alpha, 1e6),
            switch_at=None if switch_at is None else checks.number(
                "--switch-at", switch_at, 100_000.0 if max_time is None else max_time),
            feed_forward=feed_forward)
    truss = _truss(structure, limits)
    rebuild = switch = None
    if switch_to is not None:
        if config.order == "connected":
            raise ConfigError("--order connected (construction in order) cannot take a new "
                              "target during the build: choose one of auto, grounded, free")
        switch = reconfiguration(truss, _truss(switch_to, limits))
        truss = switch.union
    if rebuild_from is not None:
        rebuild = reconfiguration(_rebuild_source(rebuild_from, limits), truss)
        if rebuild.counts()["added"] + rebuild.counts()["removed"] == 0:
            raise ConfigError(f"--from {rebuild.source.name!r} is already --to "
                              f"{truss.name!r}: nothing to reconfigure")
        if config.order == "connected":
            raise ConfigError("--order connected (construction in order) is for a build from "
                              "nothing; a reconfiguration starts from a standing structure: "
                              "choose one of auto, grounded, free")
        truss = rebuild.union
    if world == "physics":
        _check_row(truss, config.assemblers)
    standing = None
    if world == "physics" and rebuild is not None:
        standing = _standing_poses(rebuild_from, rebuild, limits)
    return BuildPlan(truss, world, seed, config, None if out is None else check_out_dir(out),
                     rebuild, switch, standing, rebuild is not None and standing is None
                     and world == "physics")


def _physics_config(common: dict, failing: dict, max_time: float | None,
                    physics_params: PhysicsParams | None, feed_forward: bool):
    from trussim.envs.physics import PhysicsConfig, PhysicsParams

    params = PhysicsParams() if physics_params is None else physics_params
    if not feed_forward:
        params = dataclasses.replace(params, control=dataclasses.replace(
            params.control, feed_forward=False))
    return PhysicsConfig(**common, **failing,
                         max_time=3600.0 if max_time is None else float(max_time),
                         params=params)


def _check_row(truss: Truss, assemblers: int) -> None:
    """The physics assemblers: at most one per part, and a row in front of the structure
    that they can stand in; refused before the build otherwise."""
    from trussim.errors import SceneError
    from trussim.models.scene import assembler_spacing

    if assemblers > len(truss.slots):
        raise ConfigError(f"--assemblers {assemblers}: more assemblers than the "
                          f"{len(truss.slots)} parts of {truss.name!r} in the physics world")
    try:
        assembler_spacing(truss, assemblers)
    except SceneError as e:
        raise ConfigError(f"--assemblers {assemblers}: {e}") from None


def _where(position) -> tuple[int, ...]:
    """A designed position to 0.1 mm, as a key."""
    return tuple(round(1e4 * float(v)) for v in position)


def _standing_poses(spec: str | os.PathLike | Truss, rb: Reconfiguration, limits: Limits
                    ) -> dict[str, Pose] | None:
    """A physics reconfiguration from a finished physics run: where its parts ended up, by
    the union's slot keys (None: a structure, which the run builds first)."""
    if isinstance(spec, Truss) or not Path(spec).is_dir():
        return None
    from trussim.envs.final_pose import FILE, read_final_pose
    from trussim.models.parts import Pose, designed_pose
    from trussim.render.commands import check_run_input
    from trussim.render.runs import open_run

    run = open_run(check_run_input(spec, limits))
    if run.info.get("world") != "physics":
        raise ConfigError(f"--from {spec}: a {run.info.get('world')} run holds no poses of "
                          "parts; a physics reconfiguration starts from a finished physics "
                          "run, or from a structure (which it builds first)")
    # (a run that was itself a reconfiguration keys its slots by its own union: parts are
    # matched to the source's slots by where they were designed to stand, and their type)
    placed = {(_where(e["designed_position"]), e["type"]): e
              for e in read_final_pose(Path(spec) / FILE).values()
              if isinstance(e, dict) and e.get("placed")}
    union = {tuple(sorted(s.nodes)): s.key for s in rb.union.slots}
    out = {}
    for slot in rb.source.slots:
        entry = placed.get((_where(designed_pose(rb.source, slot).pos), slot.part_type))
        if entry is None:
            raise ConfigError(f"--from {spec}: {FILE} has no placed part for {slot.key} of "
                              f"{rb.source.name!r}")
        out[union[tuple(sorted(slot.nodes))]] = Pose(np.asarray(entry["position"], float),
                                                     np.asarray(entry["quaternion"], float))
    return out


def _rebuild_source(spec: str | os.PathLike | Truss, limits: Limits) -> Truss:
    """The structure a reconfiguration starts from: a built-in, a structure file, or a
    finished run folder (the structure it built)."""
    if isinstance(spec, Truss) or not Path(spec).is_dir():
        return _truss(spec, limits)
    from trussim.render.commands import check_run_input
    from trussim.render.runs import open_run

    run = open_run(check_run_input(spec, limits))
    if not run.summary.get("completed"):
        raise ConfigError(f"--from {spec}: that run did not complete "
                          f"({run.summary.get('reason', 'no reason given')}); start from a "
                          "finished run, a built-in or a structure file")
    data = run.info.get("reconfiguration", {}).get("to") or run.info.get("structure")
    if not isinstance(data, dict):
        raise ConfigError(f"--from {spec}: its run.json holds no structure")
    truss = parse_structure(data, source=f"{spec}/run.json")
    check_truss_limits(truss, limits)
    return truss


def _failures(world: str, failures: Sequence[str | Failure], fail_random: object,
              spares: object) -> dict:
    """The failure schedule's arguments, checked but for the robots and times (the config
    checks those against the team and --max-time)."""
    if isinstance(failures, str):
        failures = (failures,)
    schedule = tuple(f if isinstance(f, Failure) else parse_failure(f) for f in failures)
    fail_random = checks.integer("--fail-random", fail_random, 0, checks.BOUNDS["--robots"])
    spares = checks.integer("--spares", spares, 0, checks.BOUNDS["--spares"])
    return {"failures": schedule, "fail_random": fail_random, "spares": spares}


def build(structure: str | os.PathLike | Truss = DEFAULT_STRUCTURE, *,
          world: str = "kinematic", assemblers: int = 4, deliverers: int = 4,
          assembly_time: float | None = None, speed: float | None = None,
          comm_range: float | None = None, policy: str = "local-max", order: str = "auto",
          dim: int | None = None, seed: int = 0, max_time: float | None = None,
          out: str | os.PathLike | None = None,
          progress: Callable[[float], None] | None = None,
          limits: Limits | Mapping[str, int] | None = None,
          physics_params: PhysicsParams | None = None,
          failures: Sequence[str | Failure] = (), fail_random: int = 0,
          spares: int = 0, rebuild_from: str | os.PathLike | Truss | None = None,
          alpha: float = 1.0, switch_to: str | os.PathLike | Truss | None = None,
          switch_at: float | None = None, feed_forward: bool = True) -> dict:
    """Build a structure and return its summary; with `out`, also write the run folder.

    `failures` ("assembler:1@300", ...), `fail_random` (that many assemblers fail at random
    times, :mod:`trussim.envs.failures`) and `spares` (extra parts of each type in the
    depot) work in both worlds.

    `rebuild_from` (a structure, structure file or finished run folder) makes the build a
    reconfiguration (Sec. IV-C): that structure stands at the start and becomes `structure`,
    its redundant parts taken out and reused; `alpha` is Eq. 16's workload ratio of taking
    a part out to putting one in (kinematic world). `switch_to` with `switch_at` (s from the
    start of the run): `structure` is built from nothing until then, when `switch_to` is
    given as the new target and what stands is reconfigured into it.

    `max_time` defaults to 100000 s in the kinematic world and 3600 s in the physics world;
    `assembly_time` (5 s), `speed` (1 m/s) and `dim` (2) are the kinematic world's and are
    refused for the physics world. Every argument is checked before any work starts (see
    :func:`plan_build`); `limits` raises the limits of :class:`trussim.limits.Limits`.
    `feed_forward` False drops Eq. 12's F_i from construction in order (the ablation of
    Figs. 7-8). `physics_params` (physics world only) replaces the physics world's tuning
    constants (:class:`trussim.envs.physics.PhysicsParams`); run.json records them.
    """
    plan = plan_build(structure, world=world, assemblers=assemblers, deliverers=deliverers,
                      assembly_time=assembly_time, speed=speed, comm_range=comm_range,
                      policy=policy, order=order, dim=dim, seed=seed, max_time=max_time,
                      out=out, limits=limits, physics_params=physics_params,
                      failures=failures, fail_random=fail_random, spares=spares,
                      rebuild_from=rebuild_from, alpha=alpha, switch_to=switch_to,
                      switch_at=switch_at, feed_forward=feed_forward)
    return run_build(plan, checks.callback("progress", progress))  # type: ignore[arg-type]


def run_build(plan: BuildPlan, progress: Callable[[float], None] | None = None, *,
              report: Callable[[Progress], None] | None = None,
              interrupt: Interrupt | None = None) -> dict:
    """Carry out a checked build. Once it has started, it ends with a summary and (with
    `out`) a complete run folder however it ends: a fault, a livelock, an error inside
    trussim, or `interrupt` requested (reason ``interrupted``). `progress` is given the
    fraction placed now and then, `report` each :class:`Progress` the runner sees."""
    if plan.world == "physics":
        return _build_physics(plan, progress=progress, report=report, interrupt=interrupt)
    summary, _ = run_kinematic(plan, interrupt=interrupt, report=report)
    if progress is not None:
        progress(1.0)
    return summary


def run_kinematic(plan: BuildPlan, *, coverage=None, interrupt: Interrupt | None = None,
                  report: Callable[[Progress], None] | None = None) -> tuple[dict, object]:
    """A checked kinematic build (its run folder written where the plan has one): its
    summary, and its assemblers' coverage brain, which a next build whose partition is the
    same may share (`coverage`; its memo gives what the computation would, bit for bit)."""
    truss, seed, config, out = plan.truss, plan.seed, plan.config, plan.out
    world = KinematicWorld(truss, config, np.random.default_rng(seed), coverage=coverage,
                           rebuild=plan.rebuild, switch=plan.switch, trace=out is not None)
    result = world.run(interrupt=interrupt, progress=report)
    summary = dict(result.summary, seed=seed)
    if out is not None:
        rb = plan.rebuild or plan.switch
        extra = None if rb is None else {"reconfiguration": {
            "from": rb.source.to_dict(), "to": rb.target.to_dict(),
            "switch_at": config.switch_at}}
        _write_run(out, truss, "kinematic", seed, config, summary, result, extra=extra)
    return summary, world.coverage


def _write_run(out, truss: Truss, world: str, seed: int, config, summary: dict, result,
               extra: dict | None = None, more=None) -> None:
    """The files every run folder holds; `more(folder)` adds a world's own."""
    run_info = {"structure": truss.to_dict(), "structure_name": truss.name, "world": world,
                "seed": seed, "config": dataclasses.asdict(config), "versions": versions(),
                "machine": machine(),
                **(extra or {})}

    def fill(folder: Path) -> None:
        dump_json(summary, folder / "summary.json")
        dump_json(result.timing, folder / "timing.json")
        dump_json(run_info, folder / "run.json")
        write_events(result.events, folder / "events.jsonl")
        write_trace(result.trace, folder / "trace.npz")
        if more is not None:
            more(folder)

    write_run_folder(out, fill)


def _build_physics(plan: BuildPlan, *, progress,
                   report: Callable[[Progress], None] | None = None,
                   interrupt: Interrupt | None = None) -> dict:
    # physics-only modules are imported here, not at the top: a kinematic build does without
    # MuJoCo's scene and part meshes (trimesh), most of a small build's start-up time
    from trussim.envs.physics import PhysicsWorld
    from trussim.envs.states import write_states
    from trussim.models.robots import TIMESTEP

    truss, config, seed, out, rb = plan.truss, plan.config, plan.seed, plan.out, plan.rebuild
    if out is not None:
        check_out_dir(out)
    world = PhysicsWorld(truss, config, np.random.default_rng(seed), progress=progress,
                         rebuild=rb, standing=plan.standing, build_first=plan.build_first)
    if report is not None and progress is not None:
        fraction = progress

        def both(p: Progress) -> None:
            report(p)
            fraction(p.placed / p.required)
        report = both
    result = world.run(interrupt=interrupt, progress=report)
    summary = dict(result.summary, seed=seed)
    if out is not None:

        def physics_files(folder: Path) -> None:
            write_final_pose(result.final_pose, folder / "final_pose.json")
            write_states(result.states, folder / "states.npz")
            (folder / "scene.mjb").write_bytes(result.scene_mjb)

        again = None if rb is None else {"reconfiguration": {
            "from": rb.source.to_dict(), "to": rb.target.to_dict(), "switch_at": None,
            "built_first": plan.build_first}}
        _write_run(out, truss, "physics", seed, config, summary, result,
                   extra={"states_rate_hz": config.record_rate,
                          "control_rate_hz": 1.0 / config.params.control.dt,
                          "physics_dt": TIMESTEP, **(again or {})}, more=physics_files)
    if progress is not None:
        progress(1.0)
    return summary
