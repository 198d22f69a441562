#!/usr/bin/env bash
# Reduced-scale version of the paper's comparison: vanilla multi-task vs frozen geometry-aware
# multi-task DDPG+HER on a few training objects of the easy goal range, evaluated on those training objects and on
# held-out objects with the evaluation protocol. One command; results in $OUT (default runs/reduced).
#
#   benchmarks/studies/reduced_comparison.sh            # sequential: ~2-2.5 h on 2 cores, one core busy
#   PARALLEL=1 benchmarks/studies/reduced_comparison.sh # multitask beside encoder->geometry: both cores, shorter wall
#
# Env: STEPS (env steps per policy, default 200000), OBJECTS (training objects), HELDOUT (held-out objects),
# ENCODER_SAMPLES (PointNet pre-training samples per epoch, default 8500; the original: 100000), REPLAY_RATIO
# (sampled per collected transition for both methods; default: the short budget's, the original's 22.966),
# ENCODER (an encoder checkpoint to reuse instead of pre-training one), EVAL_EPISODES (episodes per object of the
# evaluations, default the protocol's 5; more narrows the intervals of one policy's success), EVAL_ONLY=1 (only
# the evaluations, of the policies already in $OUT), GEOMETRY_THREADS (torch threads of the geometry-aware
# training, default 1).
#
# The committed results (baselines/results/reduced/, see baselines/README.md) came from:
#   PARALLEL=1 REPLAY_RATIO=5.7415 ENCODER=runs/encoder/encoder.pt benchmarks/studies/reduced_comparison.sh
#   EVAL_ONLY=1 EVAL_EPISODES=50 benchmarks/studies/reduced_comparison.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT="${OUT:-runs/reduced}"
STEPS="${STEPS:-200000}"
OBJECTS="${OBJECTS:-cube mug banana apple}"
HELDOUT="${HELDOUT:-dice bowl}"
ENCODER_SAMPLES="${ENCODER_SAMPLES:-8500}"
PARALLEL="${PARALLEL:-0}"
ENCODER="${ENCODER:-}"
EVAL_EPISODES="${EVAL_EPISODES:-5}"
RATIO=()
if [ -n "${REPLAY_RATIO:-}" ]; then RATIO=(--replay-ratio "$REPLAY_RATIO"); fi
mkdir -p "$OUT/results"
# shellcheck disable=SC2086  # object lists are word lists on purpose
multitask() {
    dexbench train multitask --budget short --easy --objects $OBJECTS --total-env-steps "$STEPS" "${RATIO[@]}" \
        --run-dir "$OUT/multitask" --no-progress
}
geometry() {
    if [ -z "$ENCODER" ]; then
        dexbench train encoder --budget short --out "$OUT/encoder" --samples-per-epoch "$ENCODER_SAMPLES" --threads 1
        ENCODER="$OUT/encoder/encoder.pt"
    fi
    dexbench train geometry --budget short --easy --objects $OBJECTS --total-env-steps "$STEPS" "${RATIO[@]}" \
        --encoder "$ENCODER" --run-dir "$OUT/geometry" --no-progress --threads "${GEOMETRY_THREADS:-1}"
}
start=$(date +%s)
if [ "${EVAL_ONLY:-0}" = 1 ]; then PARALLEL=skip; fi
if [ "$PARALLEL" = 1 ]; then
    multitask > "$OUT/multitask.log" 2>&1 &
    mt=$!
    geometry
    wait "$mt"
elif [ "$PARALLEL" != skip ]; then
    multitask
    geometry
fi
# shellcheck disable=SC2086
for method in multitask geometry; do
    for which in train heldout; do
        objects=$OBJECTS
        if [ "$which" = heldout ]; then objects=$HELDOUT; fi
        dexbench eval --policy "$OUT/$method/model.zip" --trust-policy-code --objects $objects --episodes "$EVAL_EPISODES" --quiet \
            --out "$OUT/results/$method-$which.json"
    done
done
echo "reduced comparison: $(( $(date +%s) - start )) s wall (PARALLEL=$PARALLEL)"
