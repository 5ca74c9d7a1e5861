"""final_pose.json: where every slot's part ended up, and how two final poses are compared.

One entry per slot (``node:K`` / ``edge:U-V``): ``placed``, the part ``type``, the ``body``
that fills it, its designed and actual position and quaternion (w, x, y, z) and its errors.

Comparing two builds compares what the structure physically is, not how MuJoCo happened to
get there: parts of one type are interchangeable (which body fills a slot may differ between
machines), a link is a round bar (its roll about its own axis and which end is which are
symmetries of the part), and a hub is a sphere (only its position means anything).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trussim.errors import ConfigError

FILE = "final_pose.json"


@dataclass(frozen=True)
class PoseTolerance:
    """How far two final poses may differ per slot: metres of position, degrees of axis."""

    position_m: float
    axis_deg: float


def link_axis(quat) -> np.ndarray:
    """The body x axis (a link's long axis) of a unit quaternion w, x, y, z."""
    w, x, y, z = (float(c) for c in quat)
    return np.array([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)])


def axis_angle_deg(a, b) -> float:
    """Angle between two unsigned directions (a bar turned end for end is the same bar)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    c = abs(float(a @ b)) / (np.linalg.norm(a) * np.linalg.norm(b))
    return math.degrees(math.acos(min(1.0, c)))


def is_link_slot(key: str) -> bool:
    return key.startswith("edge:")


def compare_final_poses(got: dict, want: dict, tol: PoseTolerance) -> list[str]:
    """Every way `got` differs physically from `want`, one line per slot (empty: the same
    structure). Per slot: placed or not, the part type, the position, and for links the
    unsigned axis direction."""
    out = []
    for key in sorted(set(got) ^ set(want)):
        out.append(f"{key}: only in {'the build' if key in got else 'the reference'}")
    for key in sorted(set(got) & set(want)):
        g, w = got[key], want[key]
        if bool(g.get("placed")) != bool(w.get("placed")):
            out.append(f"{key}: placed {g.get('placed')} against {w.get('placed')}")
            continue
        if not w.get("placed"):
            continue
        if g.get("type") != w.get("type"):
            out.append(f"{key}: holds a {g.get('type')!r} part, expected {w.get('type')!r}")
        miss = float(np.linalg.norm(np.subtract(g["position"], w["position"])))
        if miss > tol.position_m:
            out.append(f"{key}: {1e3 * miss:.4f} mm from the reference position "
                       f"(tolerance {1e3 * tol.position_m:.4f} mm)")
        if is_link_slot(key):
            angle = axis_angle_deg(link_axis(g["quaternion"]), link_axis(w["quaternion"]))
            if angle > tol.axis_deg:
                out.append(f"{key}: axis {angle:.4f} deg from the reference "
                           f"(tolerance {tol.axis_deg} deg)")
    return out


def pose_spread(poses: list[dict]) -> tuple[float, float]:
    """The largest position (m) and link axis (deg) difference of any slot between any of
    `poses` and the first: how much builds on different machines disagree."""
    first = poses[0]
    pos = ang = 0.0
    for other in poses[1:]:
        for key, w in first.items():
            g = other.get(key)
            if not (w.get("placed") and g and g.get("placed")):
                continue
            pos = max(pos, float(np.linalg.norm(np.subtract(g["position"], w["position"]))))
            if is_link_slot(key):
                ang = max(ang, axis_angle_deg(link_axis(g["quaternion"]),
                                              link_axis(w["quaternion"])))
    return pos, ang


def write_final_pose(pose: dict, path: Path) -> None:
    path.write_text(json.dumps(pose, indent=2, sort_keys=True) + "\n")


def read_final_pose(path: Path) -> dict:
    try:
        obj = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: not a readable final pose ({exc})") from None
    if not isinstance(obj, dict) or not all(isinstance(v, dict) for v in obj.values()):
        raise ConfigError(f"{path}: expected an object of slots")
    return obj
