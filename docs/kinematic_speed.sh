#!/usr/bin/env bash
# Kinematic speed of two checkouts on this machine, old beside new: the 10 + 10 a-bridge
# build (T_a = 20, best of REPEATS) and the paper's Fig. 4 sweep for SEEDS seeds (2 workers),
# the two trees alternating so that a busy machine slows both alike. Prints the times and
# the new/old ratios. Usage:
#   docs/kinematic_speed.sh OLD_TREE NEW_TREE [REPEATS [SEEDS]]
# Each tree needs its own .venv (python3 -m venv .venv && .venv/bin/pip install -e '.[dev]').
set -eu
old=$1 new=$2 repeats=${3:-3} seeds=${4:-2}
export OPENBLAS_NUM_THREADS=1
build='
import time
import numpy as np
from trussim.envs.kinematic import KinematicConfig, KinematicWorld
from trussim.models.truss import load_structure
truss = load_structure("a-bridge")
t = time.perf_counter()
KinematicWorld(truss, KinematicConfig(assemblers=10, deliverers=10, assembly_time=20.0),
               np.random.default_rng(0)).run()
print(time.perf_counter() - t)
'
sweep='
import sys, time
from trussim.envs.sweep import run_sweep
t = time.perf_counter()
points = run_sweep("a-bridge", seeds=range(int(sys.argv[1])), workers=2)
print(time.perf_counter() - t, sum(p.completed for p in points), len(points))
'
declare -a bo bn
for _ in $(seq 1 "$repeats"); do
  bo+=("$(cd "$old" && .venv/bin/python -c "$build")")
  bn+=("$(cd "$new" && .venv/bin/python -c "$build")")
done
read -r so do_ no < <(cd "$old" && .venv/bin/python -c "$sweep" "$seeds")
read -r sn dn nn < <(cd "$new" && .venv/bin/python -c "$sweep" "$seeds")
python3 - "${bo[*]}" "${bn[*]}" "$so" "$sn" "$do_/$no" "$dn/$nn" "$seeds" <<'EOF'
import sys
bo = min(float(x) for x in sys.argv[1].split())
bn = min(float(x) for x in sys.argv[2].split())
so, sn = float(sys.argv[3]), float(sys.argv[4])
print(f"10 + 10 build, best of {len(sys.argv[1].split())}: old {bo:.2f} s  new {bn:.2f} s  "
      f"new/old {bn / bo:.2f}")
print(f"Fig. 4 sweep, {sys.argv[7]} seeds: old {so:.1f} s ({sys.argv[5]} completed)  "
      f"new {sn:.1f} s ({sys.argv[6]})  new/old {sn / so:.2f}")
EOF
