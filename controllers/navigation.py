"""Base navigation for holonomic robots: a path around box obstacles and a velocity command.

What physics needs on top of the algorithms' goal points: bases keep out of the structure's
footprint and the depot walls (boxes inflated by the base radius plus a clearance), travel
along the shortest path through the corners of those boxes, and give way to nearby robots.
Pure geometry on a robot's own pose and what it senses; no world state.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Box:
    """An axis-aligned obstacle in the ground plane (world x, y; metres)."""

    xmin: float
    xmax: float
    ymin: float
    ymax: float

    def inflated(self, margin: float) -> Box:
        return Box(self.xmin - margin, self.xmax + margin, self.ymin - margin, self.ymax + margin)

    def contains(self, p: np.ndarray, tol: float = 0.0) -> bool:
        return (self.xmin - tol < p[0] < self.xmax + tol
                and self.ymin - tol < p[1] < self.ymax + tol)

    def corners(self) -> list[np.ndarray]:
        return [np.array(c) for c in ((self.xmin, self.ymin), (self.xmax, self.ymin),
                                      (self.xmax, self.ymax), (self.xmin, self.ymax))]

    def push_out(self, p: np.ndarray) -> np.ndarray:
        """The nearest point on the boundary, if p is inside; p otherwise."""
        if not self.contains(p):
            return p
        options = [(p[0] - self.xmin, np.array([self.xmin, p[1]])),
                   (self.xmax - p[0], np.array([self.xmax, p[1]])),
                   (p[1] - self.ymin, np.array([p[0], self.ymin])),
                   (self.ymax - p[1], np.array([p[0], self.ymax]))]
        return min(options, key=lambda o: o[0])[1]


def segment_hits_box(a: np.ndarray, b: np.ndarray, box: Box) -> bool:
    """Does the open segment a-b pass through the open box? (Liang-Barsky clipping.)"""
    d = b - a
    t0, t1 = 0.0, 1.0
    for p, q in ((-d[0], a[0] - box.xmin), (d[0], box.xmax - a[0]),
                 (-d[1], a[1] - box.ymin), (d[1], box.ymax - a[1])):
        if abs(p) < 1e-12:
            if q <= 1e-9:
                return False
            continue
        r = q / p
        if p < 0:
            t0 = max(t0, r)
        else:
            t1 = min(t1, r)
        if t0 >= t1 - 1e-9:
            return False
    return True


def plan_path(start: np.ndarray, goal: np.ndarray, obstacles: list[Box],
              soft: list[Box] | tuple[Box, ...] = ()) -> list[np.ndarray]:
    """Shortest path from start to goal through the corners of the (inflated) boxes.

    `soft` boxes (robots standing about) are gone round like `obstacles` where that is
    possible; where together they box the robot in, the path is planned round `obstacles`
    alone. (Heading straight for the goal instead, through whatever is in the way, drove an
    assembler through a-bridge-3d, where it stayed wedged: its place to stand had been
    pushed out of one robot's box into another's.)"""
    path, boxed_in = _plan(start, goal, [*obstacles, *soft])
    if boxed_in and soft:
        path, boxed_in = _plan(start, goal, list(obstacles))
    return path


def _plan(start: np.ndarray, goal: np.ndarray, obstacles: list[Box]
          ) -> tuple[list[np.ndarray], bool]:
    """plan_path, and whether no path was found (the path is then the goal alone)."""
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    wanted = goal
    for box in obstacles:
        goal = box.push_out(goal)
    if not np.array_equal(goal, wanted):
        # a goal inside a keep-out margin (a work pose beside the structure): plan to the
        # margin, then go straight in
        path, boxed_in = _plan(start, goal, obstacles)
        return [*path, wanted], boxed_in
    exit_point = start
    for box in obstacles:  # starting inside a keep-out margin: first step out of it
        exit_point = box.inflated(0.01).push_out(exit_point)
    if not np.array_equal(exit_point, start):
        path, boxed_in = _plan(exit_point, goal, obstacles)
        return [exit_point, *path], boxed_in
    nodes = [start, goal]
    for box in obstacles:
        for c in box.inflated(0.02).corners():
            if not any(o.contains(c) for o in obstacles):
                nodes.append(c)

    def free(i: int, j: int) -> bool:
        return not any(segment_hits_box(nodes[i], nodes[j], o) for o in obstacles)

    dist = {0: 0.0}
    prev: dict[int, int] = {}
    queue = [(0.0, 0)]
    done = set()
    while queue:
        d, i = heapq.heappop(queue)
        if i in done:
            continue
        done.add(i)
        if i == 1:
            break
        for j in range(len(nodes)):
            if j in done or j == i or not free(i, j):
                continue
            nd = d + float(np.linalg.norm(nodes[j] - nodes[i]))
            if nd < dist.get(j, math.inf):
                dist[j] = nd
                prev[j] = i
                heapq.heappush(queue, (nd, j))
    if 1 not in prev and not free(0, 1):
        return [goal], True  # boxed in: head for the goal and let the repulsion sort it out
    path = [goal]
    k = 1
    while k in prev:
        k = prev[k]
        if k != 0:
            path.append(nodes[k])
    return path[::-1], False


def waypoint_passed(base: np.ndarray, path: list[np.ndarray], obstacles: list[Box],
                    radius: float = 0.15) -> bool:
    """Is a base following `path` (two waypoints or more) done with the first one? It is
    within `radius` of it, and the straight line from the base to the next waypoint crosses
    no box that the planned leg from the waypoint does not cross. (A corner of a keep-out
    margin taken early, from inside the margin, ran the next leg along the structure, and a
    base pushed the last centimetres by another robot ended wedged in the structure.)"""
    a, b = path[0], path[1]
    if math.hypot(float(a[0] - base[0]), float(a[1] - base[1])) >= radius:
        return False
    here = np.asarray(base[:2], dtype=float)
    return not any(segment_hits_box(here, b, o) and not segment_hits_box(a, b, o)
                   for o in obstacles)


@dataclass(frozen=True)
class DriveParams:
    max_speed: float = 0.8  # m/s
    max_yaw_rate: float = 1.2  # rad/s
    gain: float = 2.0  # 1/s, position loop
    yaw_gain: float = 3.0
    give_way: float = 0.8  # m: other bases closer than this push the robot away ...
    settle_radius: float = 0.3  # ... except within this distance of its final goal
    push: float = 0.6  # m/s at contact distance


def wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def drive_command(pose: np.ndarray, waypoint: np.ndarray, final: bool, yaw_goal: float | None,
                  others: list[np.ndarray], params: DriveParams, keep_out: Box | None = None
                  ) -> np.ndarray:
    """World-frame (vx, vy, yaw rate) toward the waypoint; slows down only at the final one.

    Nearby robots push it aside (give way), except inside `keep_out` (the band around a
    structure where assemblers work: a push there shoves a base into the structure).

    Plain float arithmetic: it runs for every robot at 50 Hz, where numpy's per-call cost on
    2-vectors would dominate.
    """
    px, py, heading = float(pose[0]), float(pose[1]), float(pose[2])
    dx, dy = float(waypoint[0]) - px, float(waypoint[1]) - py
    dist = math.hypot(dx, dy)
    # the last leg is a position loop; before it, full speed along the path
    if final:
        vx, vy = params.gain * dx, params.gain * dy
    else:
        scale = params.max_speed / max(dist, 1e-9)
        vx, vy = dx * scale, dy * scale
    if (final and dist < params.settle_radius) or (
            keep_out is not None and keep_out.contains(pose)):
        others = []  # at its goal a robot holds its place; the others go round it
    if params.give_way > 0:
        for other in others:
            ax, ay = px - float(other[0]), py - float(other[1])
            dc = math.hypot(ax, ay)
            if 1e-6 < dc < params.give_way:
                strength = params.push * (params.give_way - dc) / params.give_way / dc
                # push away, plus a little to the right to break symmetry
                vx += strength * (ax + 0.5 * ay)
                vy += strength * (ay - 0.5 * ax)
    speed = math.hypot(vx, vy)
    if speed > params.max_speed:
        vx, vy = vx * params.max_speed / speed, vy * params.max_speed / speed
    if yaw_goal is None:
        yaw_goal = math.atan2(dy, dx) if dist > 0.3 else heading
    w = min(max(params.yaw_gain * wrap(yaw_goal - heading), -params.max_yaw_rate),
            params.max_yaw_rate)
    return np.array([vx, vy, w])
