"""Every tuning constant of the physics world, in one object that the run records.

Grouped by the skill that reads them. Lengths in metres, times in seconds, angles in radians
unless a name ends in `_deg` (gates and IK tolerances are reported in degrees). A run folder's
run.json holds the whole object (`PhysicsConfig.params`); change one through the Python API
with `dataclasses.replace`, e.g. ``PhysicsParams(docking=DockingParams(dock_timeout=8.0))``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from trussim.errors import ConfigError
from trussim.models.robots import ASSEMBLER, DELIVERER, TIMESTEP


@dataclass(frozen=True)
class ControlParams:
    dt: float = 0.02  # s: skills (bases, arms, gates) run at 50 Hz ...
    decide_every: int = 5  # ... and the agents decide every 5th tick (10 Hz)
    #: s: T_a of construction in order (--order connected): the slots a part opens come in
    #: over this long from the start of its assembly (the ramp runs its course if the part
    #: is placed sooner). A placement itself (ASSEMBLING to placed) takes 2.1 s on average
    #: over the 240 of the default a-bridge-3d build (median 1.73 s, 10-90 % 0.82-2.96 s),
    #: but a ramp that short outruns the partition early in the build, when what is revealed
    #: is small (2 + 2, seed 0: the masses 10.2 % apart at worst), so T_a is the kinematic
    #: world's default assembly time.
    reveal_time: float = 5.0
    #: Eq. 12's feed-forward F_i in construction in order (False: the ablation)
    feed_forward: bool = True

    @property
    def substeps(self) -> int:
        """Physics steps per control tick."""
        return round(self.dt / TIMESTEP)

    @property
    def decide_period(self) -> float:
        """s between the agents' decisions."""
        return self.dt * self.decide_every


@dataclass(frozen=True)
class SensingParams:
    #: m: a robot senses the bodies of other robots this near (lidar-like); what it plans
    #: from (where to stand, meet, wait, whom to go round) is only what it senses and hears
    radius: float = 4.0


@dataclass(frozen=True)
class NavigationParams:
    arrive_tol: float = 0.03  # m, base at its navigation goal
    arrive_yaw_tol: float = math.radians(4.0)
    position_gain: float = 4.0  # 1/s: a base's position loop on its last leg (3 cm in 0.8 s)
    yaw_gain: float = 5.0  # 1/s
    drive_margin: float = 0.9  # of a base's top speed and yaw rate that navigation uses
    point_tol: float = 0.25  # m: a deliverer at a sampled target t asks there; no need to stop
    parked: float = 0.15  # m: a robot this close to its parking pose reports that pose
    parked_range: float = 4.0  # m: assemblers nearer than this are obstacles for a new path
    robot_clearance: float = 0.75  # m between the base centres of a working assembler and others
    deliverer_lane: float = 2.3  # m from the structure's footprint
    structure_clearance: float = 0.15  # m kept between a base and the structure's footprint
    stuck_time: float = 6.0  # s without 5 cm of progress before a base steps aside
    stuck_progress: float = 0.05  # m that count as progress
    side_step: float = 0.8  # m: how far a stuck base steps aside, times the steps in a row ...
    side_step_growth: int = 4  # ... up to this many
    waypoint_reached: float = 0.15  # m: a path's corner this near is passed


@dataclass(frozen=True)
class DockingParams:
    dock_tol: float = 0.006  # m: staging and dock poses at the depot are reached this precisely
    dock_yaw_tol: float = math.radians(0.7)
    dock_speed: float = 0.3  # m/s at the depot
    staging_pass: float = 0.25  # m: a deliverer passes its staging pose this close, then ...
    line_up_tol: float = 0.02  # m ... lines up to this, and to line_up_yaw_tol, then docks
    line_up_yaw_tol: float = math.radians(2.0)
    backed_out: float = 0.5  # m out of a dock: the deliverer is clear of the depot
    depot_reach: float = 1.5  # m around the depot's walls: a deliverer here is at the depot,
    depot_point_reach: float = 2.0  # m ... as it is this near the depot point
    depot_depth: float = 0.5  # m from a depot wall's mid-plane to its resting parts' edge
    dock_separation: float = 0.9  # m between the docks of two deliverers docking at once
    dock_timeout: float = 6.0  # s for the last 0.7 m into a dock before backing out
    dock_retries: int = 3  # docks into one dispenser before a deliverer asks for another part
    shun_time: float = 60.0  # s a part is left alone after a dock into its dispenser failed
    pickup_gate: float = 0.01  # m between the carry site and the part's grasp frame
    rail_shift: float = 0.5  # m: a part moved farther than this along its rails is not followed


@dataclass(frozen=True)
class HandoverParams:
    offset: float = 0.85  # m between an assembler and the deliverer that meets it
    reach_extra: float = 0.2  # m beyond the offset: farther apart, no hand-over is tried
    meet_angles_deg: tuple[float, ...] = (0.0, 50.0, -50.0, 95.0, -95.0)
    meet_rings: int = 5  # rings of meeting places, one robot clearance apart
    grasp_gate: float = 0.01  # m between the grasp site and the part's grasp frame
    grasp_tries: int = 5  # refined reaches before the assembler gives the grasp up
    requeue_every: float = 5.0  # s: a deliverer queued beyond reach looks for a nearer place

    @property
    def reach(self) -> float:
        return self.offset + self.reach_extra


@dataclass(frozen=True)
class PlacementParams:
    gate: float = 0.005  # m: a part is welded only this near its designed pose ...
    angle_gate_deg: float = 3.0  # ... and this well aligned
    place_tries: int = 12  # corrections of a reach before the assembler works from elsewhere
    # Correcting a reach by the measured miss, unbounded, ran away by metres for a part out
    # of reach; at 3 cm a hub pressed in among its links late in a build ran out of places.
    miss_limit: float = 0.10  # m: a part this far from its slot after a reach is out of reach
    correction_max: float = 0.05  # m: the farthest a corrected target moves from the design
    stand_tries: int = 5  # places an assembler tries before it gives the slot up (for a while)
    stand_shifts: tuple[float, ...] = (0.0, 0.3, -0.3, 0.55, -0.55)  # m along the structure
    settle_delay: float = 1.0  # s after the last placement before the settle movement counts


@dataclass(frozen=True)
class RemovalParams:
    """Taking a placed part out (reconfiguration) and handing it to a deliverer's cradle."""

    grasp_gate: float = 0.01  # m: the hand welds a placed part only this near its grasp frame
    grasp_tries: int = 8  # refined reaches for a placed part before another place is tried
    #: s the hand holds the part still after the structure let it go, before the standing
    #: parts' movement is measured (a released weld's load moves to the others in a few
    #: steps; the structure is kept awake all this time, so sleep cannot hide a sag)
    settle_time: float = 1.0
    drift_limit: float = 0.001  # m: no standing part may move more than this by a removal
    #: m between the held part and the cradle's carry site to weld it on (the depot's own
    #: pick-up gate: a part returned from a cradle must land on its dispenser's rails)
    cradle_gate: float = 0.01
    give_tries: int = 8  # corrected reaches to the cradle before the assembler gives up


@dataclass(frozen=True)
class IKParams:
    joint_rate: float = 1.5  # rad/s: arm joint targets move at most this fast
    lift_rate: float = 0.4  # m/s
    settle_tol: float = 0.03  # rad or m between an arm's joints and their targets at rest
    settle_timeout: float = 3.0  # s after its command arrived: an arm short of targets is done
    correction_iters: int = 40  # per IK attempt for a correction of a few mm (warm start)
    correction_pos_tol: float = 0.0015  # m, and ...
    correction_axis_tol_deg: float = 1.0  # ... deg: a correction's IK result good enough
    screen_iters: int = 60  # per IK attempt when screening a place to stand for reach
    reach_limit: float = 0.03  # m: an IK that gets the hand no nearer its target: out of reach


@dataclass(frozen=True)
class PhysicsParams:
    control: ControlParams = field(default_factory=ControlParams)
    sensing: SensingParams = field(default_factory=SensingParams)
    navigation: NavigationParams = field(default_factory=NavigationParams)
    docking: DockingParams = field(default_factory=DockingParams)
    handover: HandoverParams = field(default_factory=HandoverParams)
    placement: PlacementParams = field(default_factory=PlacementParams)
    ik: IKParams = field(default_factory=IKParams)
    removal: RemovalParams = field(default_factory=RemovalParams)

    def __post_init__(self) -> None:
        for group in (self.control, self.sensing, self.navigation, self.docking,
                      self.handover, self.placement, self.ik, self.removal):
            for name, value in vars(group).items():
                if isinstance(value, (tuple, bool)):  # angles and shifts: any sign; switches
                    continue
                if not (isinstance(value, (int, float)) and value > 0):
                    raise ConfigError(f"physics parameter {type(group).__name__}.{name} must "
                                      f"be positive, got {value!r}")
        if self.control.substeps < 1:
            raise ConfigError(f"ControlParams.dt {self.control.dt} is shorter than the physics "
                              f"step {TIMESTEP}")


def top_part_speed(params: PhysicsParams) -> float:
    """A bound on any end effector or carrier speed: the fastest base at its top speed,
    turning at the highest yaw rate with the part 1.5 m from its axis, plus the lift and five
    arm joints at their rates with the hand at most 1.2 m from each axis."""
    ik = params.ik
    return (max(DELIVERER.max_base_speed, ASSEMBLER.max_base_speed)
            + max(DELIVERER.max_base_yaw_rate, ASSEMBLER.max_base_yaw_rate) * 1.5
            + ik.lift_rate + 5 * ik.joint_rate * 1.2)
