#!/usr/bin/env bash
# Trains one model within about ten minutes on a machine with one GPU and 16 cores, into a run folder under
# OUT_DIR (default $OUT when set, as on a lent device machine, else runs/gpu). Nothing shipped is touched.
#
#   bash scripts/gpu_train.sh encoder|goal-check|policy      # after the README's set-up (pip install -e .)
#
# Each run is the same `mgnav train` command as on the CPU, with more scenes, bigger batches and a time budget
# (`--max-minutes`: the model is written when it runs out, with its card and figures). A run killed half-way
# resumes where it stopped when started again (`--resume`). DEVICE=cpu with small STEPS / SCENES runs the same
# script on a machine without a GPU (tests/test_gpu_script.py does).
set -euo pipefail
cd "$(dirname "$0")/.."
MODEL="${1:?usage: gpu_train.sh encoder|goal-check|policy}"
OUT_DIR="${OUT_DIR:-${OUT:-runs/gpu}}"
DEVICE="${DEVICE:-cuda}"
MINUTES="${MINUTES:-8}"  # of training; rendering the data comes on top (about 2-4 minutes on 16 cores)
THREADS="${THREADS:-16}"
SCENES="${SCENES:-0-799}"
VAL_SEEDS="${VAL_SEEDS:-}"  # held-out scenes (default: each trainer's own)
EVAL_SEEDS="${EVAL_SEEDS:-1000-1039}"  # the goal check's evaluation scenes
RUN="$OUT_DIR/$MODEL"
EXTRA=()
[ -f "$RUN/train_state.pt" ] && EXTRA+=(--resume)
[ -n "$VAL_SEEDS" ] && EXTRA+=(--val-seeds "$VAL_SEEDS")
case "$MODEL" in
  encoder)
    mgnav train encoder --scene-seeds "$SCENES" --steps "${STEPS:-8000}" --warmup 200 --batch-scenes 8 \
      --batch-places 8 --val-every 1000 --device "$DEVICE" --threads "$THREADS" --max-minutes "$MINUTES" \
      --out "$RUN" "${EXTRA[@]}" ;;
  goal-check)
    mgnav train goal-check --scene-seeds "$SCENES" --steps "${STEPS:-10000}" --batch-size 256 --lr 0.003 \
      --goals-per-scene 8 --device "$DEVICE" --threads "$THREADS" --max-minutes "$MINUTES" \
      --checkpoint-every 500 --eval-seeds "$EVAL_SEEDS" --out "$RUN" "${EXTRA[@]}" ;;
  policy)  # fine-tuned from the shipped policy; its expert data made by one process per core
    mgnav train policy --scene-seeds "$SCENES" --samples-per-scene 80 --steps "${STEPS:-40000}" --batch-size 128 \
      --lr 0.0005 --init python/mgnav/assets/policy/policy.safetensors --data-workers "$THREADS" \
      --device "$DEVICE" --threads "$THREADS" --minutes "$MINUTES" --checkpoint-every 500 --out "$RUN" \
      "${EXTRA[@]}" ;;
  *)
    echo "gpu_train.sh: unknown model '$MODEL'; expected encoder, goal-check or policy" >&2
    exit 2 ;;
esac
echo "weights, card and figures: $RUN"
