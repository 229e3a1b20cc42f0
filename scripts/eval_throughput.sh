#!/usr/bin/env bash
# Evaluation throughput of two checkouts, back to back and twice, on the same InstanceImageNav episodes.
# usage: [NEW_ARGS="--policy-every 2 ..."] scripts/eval_throughput.sh OLD_PYTHON_DIR NEW_PYTHON_DIR OUT_DIR [EPISODES]
# NEW_ARGS: `mgnav eval` settings of the new side only (what a speed setting is measured with).
# Each *_PYTHON_DIR is a checkout's python/ folder with its built _core.abi3.so; caches should be warm (run each
# once first), so the figure is episodes, not tour recording. Prints episodes/h, SR and SPL of each run.
set -euo pipefail
old=$1 new=$2 out=$3 episodes=${4:-24}
args=(--task instance-imagenav --episodes "$episodes" --scene-seeds 1000-1005 --workers 2 --no-progress)
for round in 1 2; do
  for side in old new; do
    dir=$out/$side-$round
    rm -rf "$dir"
    src=$old extra=()
    [ "$side" = new ] && src=$new && read -ra extra <<< "${NEW_ARGS:-}"
    echo "== $side, round $round, load $(cut -d' ' -f1 /proc/loadavg)"
    PYTHONPATH=$src python -m mgnav.cli eval "${args[@]}" "${extra[@]}" --out "$dir" >/dev/null
    python - "$dir/summary.json" "$side" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
print(f"{sys.argv[2]}: {d['episodes_per_hour_this_run']:.1f} episodes/h, SR {d['sr']:.1f}, SPL {d['spl']:.1f}")
PY
  done
done
