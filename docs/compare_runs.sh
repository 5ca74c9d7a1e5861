#!/usr/bin/env bash
# Byte-identity check of a refactor: run the same builds with two checkouts on this machine
# and compare every run-folder file that must not change. Usage:
#   docs/compare_runs.sh OLD_TREE NEW_TREE OUT_DIR [quick|full]
# Each tree needs its own .venv (python3 -m venv .venv && .venv/bin/pip install -e '.[dev]').
# quick: kinematic a-bridge 10+10 seeds 0-2 and the physics portal; full adds the physics
# a-bridge-3d 4+4 (about 4 minutes a tree).
set -u
old=$1 new=$2 out=$3 mode=${4:-quick}
export MUJOCO_GL=egl OPENBLAS_NUM_THREADS=1
runs=("k0|a-bridge --world kinematic --assemblers 10 --deliverers 10 --seed 0"
      "k1|a-bridge --world kinematic --assemblers 10 --deliverers 10 --seed 1"
      "k2|a-bridge --world kinematic --assemblers 10 --deliverers 10 --seed 2"
      "portal|tests/data/portal.toml --world physics --assemblers 2 --deliverers 2 --seed 0 --max-time 1500")
[ "$mode" = full ] && runs+=("bridge3d|a-bridge-3d --world physics --assemblers 4 --deliverers 4 --seed 0 --max-time 9000")
status=0
for r in "${runs[@]}"; do
  name=${r%%|*} args=${r#*|}
  for side in old new; do
    tree=$old; [ $side = new ] && tree=$new
    # shellcheck disable=SC2086
    (cd "$tree" && .venv/bin/trussim build $args --quiet --out "$out/$side/$name" >/dev/null)
  done
  for f in summary.json events.jsonl final_pose.json states.npz trace.npz; do
    [ -e "$out/old/$name/$f" ] || [ -e "$out/new/$name/$f" ] || continue
    if cmp -s "$out/old/$name/$f" "$out/new/$name/$f"; then echo "same   $name/$f"
    else echo "DIFFER $name/$f"; status=1; fi
  done
done
exit $status
