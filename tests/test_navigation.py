"""Base navigation geometry: paths around boxes and the velocity command."""

import math
from itertools import pairwise

import numpy as np

from trussim.controllers.navigation import (
    Box,
    DriveParams,
    drive_command,
    plan_path,
    segment_hits_box,
    waypoint_passed,
)


def test_segment_box_intersection():
    box = Box(0.0, 1.0, 0.0, 1.0)
    assert segment_hits_box(np.array([-1.0, 0.5]), np.array([2.0, 0.5]), box)
    assert not segment_hits_box(np.array([-1.0, 1.5]), np.array([2.0, 1.5]), box)
    assert not segment_hits_box(np.array([-1.0, -1.0]), np.array([-0.5, 3.0]), box)
    assert segment_hits_box(np.array([-0.5, -0.5]), np.array([1.5, 1.5]), box)


def test_path_goes_round_the_structure_and_is_short():
    box = Box(0.0, 3.0, 0.0, 0.5)
    start, goal = np.array([1.5, -1.0]), np.array([1.5, 1.5])
    path = plan_path(start, goal, [box])
    pts = [start, *path]
    for a, b in pairwise(pts):
        assert not segment_hits_box(a, b, box)
    assert np.allclose(path[-1], goal)
    length = sum(np.linalg.norm(b - a) for a, b in pairwise(pts))
    # round the nearer end: via (0,0) and (0,0.5), not the far one
    assert length < 2 * math.hypot(1.5, 1.0) + 0.6


def test_goal_inside_a_margin_is_reached_straight_from_its_edge():
    box = Box(0.0, 3.0, 0.0, 0.5)
    path = plan_path(np.array([1.0, -1.0]), np.array([1.0, 0.1]), [box])
    assert np.allclose(path[-2], [1.0, 0.0]) and np.allclose(path[-1], [1.0, 0.1])


def test_drive_command_heads_for_the_waypoint_and_gives_way():
    params = DriveParams()
    v = drive_command(np.array([0.0, 0.0, 0.0]), np.array([5.0, 0.0]), False, None, [], params)
    assert v[0] == params.max_speed and abs(v[1]) < 1e-12
    near = drive_command(np.array([0.0, 0.0, 0.0]), np.array([5.0, 0.0]), False, None,
                         [np.array([0.5, 0.0])], params)
    assert near[0] < v[0]  # a robot in the way slows it down ...
    assert abs(near[1]) > 0  # ... and it veers to pass
    stop = drive_command(np.array([1.0, 1.0, 0.3]), np.array([1.0, 1.0]), True, 0.3,
                         [np.array([1.3, 1.0])], params)
    assert np.allclose(stop, 0.0)  # at its goal it holds its place


def test_no_robot_is_pushed_aside_inside_the_work_band():
    """A base moving along beside the structure is not shoved into it by a robot passing."""
    params = DriveParams(max_speed=1.0)
    pose = np.array([1.0, -0.5, 0.0])
    goal = np.array([1.6, -0.5])  # beyond the settle radius: others push as it goes
    passer = [np.array([1.0, -1.1])]  # 0.6 m away, on the far side from the structure
    band = Box(-0.5, 3.5, -0.6, 1.1)
    alone = drive_command(pose, goal, True, 0.0, [], params)
    pushed = drive_command(pose, goal, True, 0.0, passer, params)
    held = drive_command(pose, goal, True, 0.0, passer, params, keep_out=band)
    assert pushed[1] > 0.05  # outside a work band it gives way: here towards the structure
    assert np.allclose(held, alone)
    outside_band = Box(-0.5, 3.5, -0.3, 1.1)
    assert np.allclose(drive_command(pose, goal, True, 0.0, passer, params,
                                     keep_out=outside_band), pushed)


def test_a_corner_is_not_cut_from_inside_the_margin():
    """The a-bridge-3d seed 3 wedge: a base 0.14 m from the margin's corner waypoint, but
    0.12 m inside the margin, went on straight along the structure; it keeps to the corner
    until it is out of the margin. A final leg that goes into the margin by design (a work
    pose on it) is taken as planned."""
    margin = Box(-0.48, 3.48, -0.48, 0.98)
    path = [np.array([3.50, -0.50]), np.array([1.5, -0.5])]
    assert not waypoint_passed(np.array([3.516, -0.359, 0.0]), path, [margin])
    assert waypoint_passed(np.array([3.49, -0.49, 0.0]), path, [margin])
    assert not waypoint_passed(np.array([3.7, -0.5, 0.0]), path, [margin])  # not there yet
    into = [np.array([1.5, -0.48]), np.array([1.5, -0.3])]  # margin edge, then the work pose
    assert waypoint_passed(np.array([1.45, -0.55, 0.0]), into, [margin])


def test_robots_that_box_a_robot_in_do_not_send_it_through_the_structure():
    """The a-bridge-3d seed 0 wedge: an assembler behind the bridge at (1.8, 1.0) going to
    stand at (1.5, -0.6) in front, the other three assemblers' boxes around it. Its goal,
    pushed out of one box into another, could not be reached round them all, and the old
    fallback (straight for the goal) drove it through the structure; it now goes round the
    structure, past the robots."""
    structure = Box(-0.05, 3.05, -0.05, 0.55).inflated(0.43)
    robots = [Box(x, x, y, y).inflated(0.65) for x, y in ((0.8, 1.0), (1.25, -0.5), (2.45, -0.5))]
    start, goal = np.array([1.8, 1.0]), np.array([1.5, -0.6])
    assert len(plan_path(start, goal, [structure, *robots])) == 2  # the straight line
    path = plan_path(start, goal, [structure], robots)
    assert np.allclose(path[-1], goal)
    pts = [start, *path]
    assert not any(segment_hits_box(a, b, structure) for a, b in pairwise(pts))
    # with room to go round them, the robots' boxes are gone round as before
    one = plan_path(start, goal, [structure], robots[:1])
    assert np.array_equal(one, plan_path(start, goal, [structure, robots[0]]))
