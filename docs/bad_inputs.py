"""Print the README's "Bad input" table: every case of tests/bad_input_cases.py run as a user
runs it (its own process, under the tests' memory cap), with its exit code, its message, and
the wall seconds and peak RSS (MB) that process took before it was refused.

    python docs/bad_inputs.py > /tmp/table.md

Measured one case at a time (no other load of ours), so the seconds are mostly Python's start
and imports; nothing here is asserted (the tests judge the same cases).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from bad_input_cases import CASES, MEMORY_CAP_MB, Case, Outcome, run_case, run_subprocess

from trussim.machine import cpu_model


def message(case: Case, outcome: Outcome) -> str:
    """The one line the user sees: the error, or the gist of a successful run."""
    if outcome.code == 2:
        text = outcome.stderr.strip()
    elif case.id == "partition-unheard":
        text = "settled: false, reason: " + outcome.stdout.split('"reason": "')[1].split('"')[0]
    else:
        written = sorted({f.split("/")[0] + "/" + f.split("/")[1] for f in outcome.new_files
                          if f.count("/") >= 1})
        text = f"completed; run folder {', '.join(written) or '-'}"
    return text.replace("|", "\\|").replace("\n", " ")


def main() -> int:
    rows, failed = [], []
    for i, case in enumerate(CASES, 1):
        outcome, problems = run_case(case, run_subprocess)
        if problems:
            failed.append(f"{case.id}: {problems}")
        shown = f"`trussim {' '.join(case.argv)}`" if case.api is None else f"`{case.api}`"
        if len(shown) > 90:
            shown = shown[:86] + "...`"
        rows.append(f"| {i} | {case.kind} | {case.what} | {shown.replace('|', '/')} | "
                    f"{outcome.code} | {message(case, outcome)} | {outcome.seconds:.2f} | "
                    f"{outcome.peak_mb:.0f} |")
    print(f"Measured by `python docs/bad_inputs.py` on a {os.cpu_count()}-core {cpu_model()} "
          f"({len(rows)} cases, each in its own process under RLIMIT_AS = {MEMORY_CAP_MB} MB; "
          "s and MB: wall time and peak RSS of that process, Python's start and imports "
          "included).\n")
    print("| # | kind | input | command | exit | message | s | MB |")
    print("|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    for line in failed:
        print(f"FAILED {line}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
