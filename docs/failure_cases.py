"""The failure cases of the README, kinematic world: a-bridge 4 + 4, seed 0, one spare of
each type; no failure, one assembler, two assemblers, two assemblers and a deliverer.

    python docs/failure_cases.py
"""

from __future__ import annotations

import numpy as np

from trussim.envs.failures import parse_failure
from trussim.envs.kinematic import KinematicConfig, KinematicWorld
from trussim.models.truss import load_structure

CASES = {
    "no failure": (),
    "assembler 1 at 230 s (a third in)": ("assembler:1@230",),
    "assemblers 1, 2 at 230, 400 s": ("assembler:1@230", "assembler:2@400"),
    "... and deliverer 0 at 200 s": ("assembler:1@230", "assembler:2@400", "deliverer:0@200"),
}


def main() -> None:
    truss = load_structure("a-bridge")
    for name, specs in CASES.items():
        cfg = KinematicConfig(assemblers=4, deliverers=4, spares=1,
                              failures=tuple(parse_failure(s) for s in specs))
        s = KinematicWorld(truss, cfg, np.random.default_rng(0)).run().summary
        fails = "; ".join(
            f"{f['robot']} ({f['state']}, lost {f['lost_part']}): "
            + ("" if f["detected_at"] is None else
               f"found {f['detected_at'] - f['at']:.2f} s after, re-balanced in "
               f"{f['recovery_time']:.2f} s, H up to {f['peak_cost']:.2f}")
            for f in s["failures"])
        print(f"{name}: completed {s['completed']}, {s['construction_time']:.1f} s, "
              f"{s['parts_lost']} lost. {fails}")


if __name__ == "__main__":
    main()
