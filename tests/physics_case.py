"""The scripted physics build that the regression tests compare against a golden pose."""

import json
from pathlib import Path

import trussim

HERE = Path(__file__).resolve().parent
STRUCTURE = HERE / "data" / "portal.toml"
GOLDEN = HERE / "golden" / "portal_final_pose.json"
SEED = 0


def run_case(out: Path, seed: int = SEED) -> tuple[dict, dict]:
    """Build the portal (29 parts) with 2 + 2 robots; the summary and the final pose."""
    summary = trussim.build(STRUCTURE, world="physics", assemblers=2, deliverers=2, seed=seed,
                            max_time=1500.0, out=out)
    return summary, json.loads((Path(out) / "final_pose.json").read_text())
