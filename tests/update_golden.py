"""Rewrite the golden final pose of the physics regression build. Run it on purpose only:

    .venv/bin/python tests/update_golden.py

The regression test (tests/test_physics.py) never writes this file.
"""

import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from physics_case import GOLDEN, run_case


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        summary, pose = run_case(Path(tmp) / "run")
    if not summary["completed"]:
        raise SystemExit(f"the regression build did not complete: {summary}")
    GOLDEN.write_text(json.dumps(pose, indent=1, sort_keys=True) + "\n")
    print(f"wrote {GOLDEN} ({len(pose)} slots)")


if __name__ == "__main__":
    main()
