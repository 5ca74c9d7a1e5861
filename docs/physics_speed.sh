#!/usr/bin/env bash
# Physics speed of two checkouts on this machine, old beside new: the bench's a-bridge-3d
# row (4 + 4 robots, the first SECONDS of simulated time) for seeds 0..SEEDS-1, the two trees
# alternating so that a busy machine slows both alike. Prints steps/s per run and the
# new/old ratio of the medians. Usage:
#   docs/physics_speed.sh OLD_TREE NEW_TREE [SEEDS [SECONDS]]
# Each tree needs its own .venv (python3 -m venv .venv && .venv/bin/pip install -e '.[dev]').
set -eu
old=$1 new=$2 seeds=${3:-3} seconds=${4:-400}
export MUJOCO_GL=egl OPENBLAS_NUM_THREADS=1
probe='
import sys, time
import numpy as np
from trussim.envs.physics import PhysicsConfig, PhysicsWorld
from trussim.models.truss import load_structure
seed, seconds = int(sys.argv[1]), float(sys.argv[2])
world = PhysicsWorld(load_structure("a-bridge-3d"),
                     PhysicsConfig(assemblers=4, deliverers=4, max_time=seconds),
                     np.random.default_rng(seed))
t = time.perf_counter()
s = world.run().summary
print(s["physics_steps"] / (time.perf_counter() - t), s["parts_placed"])
'
declare -a o n
for seed in $(seq 0 $((seeds - 1))); do
  read -r so po < <(cd "$old" && .venv/bin/python -c "$probe" "$seed" "$seconds")
  read -r sn pn < <(cd "$new" && .venv/bin/python -c "$probe" "$seed" "$seconds")
  printf 'seed %d: old %6.0f steps/s (%d placed)  new %6.0f steps/s (%d placed)\n' \
    "$seed" "$so" "$po" "$sn" "$pn"
  o+=("$so") n+=("$sn")
done
python3 - "${o[*]}" "${n[*]}" <<'EOF'
import statistics, sys
old = [float(x) for x in sys.argv[1].split()]
new = [float(x) for x in sys.argv[2].split()]
mo, mn = statistics.median(old), statistics.median(new)
print(f"median: old {mo:.0f}  new {mn:.0f} steps/s  new/old {mn / mo:.3f}")
EOF
