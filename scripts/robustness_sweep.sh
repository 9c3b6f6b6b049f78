#!/bin/sh
# Issue 14: the knee-contact scenario under one fault class per sweep, tactile feedback on and
# off; first every class with noise seed 0, then every class again with seed 1 (so that an
# interrupted pass still covers every class); then the table of scripts/robustness_table.py
# (README "Tactile feedback under faults"). 44 runs, ~1 CPU-minute each.
# Usage: sh scripts/robustness_sweep.sh [OUT_DIR] [WORKERS]   (MCC: the mcc-drake command)
set -e
OUT=${1:-runs/robustness}
W=${2:-2}
MCC=${MCC:-mcc-drake}
sweep() {  # seed, name, then --set overrides
  seed=$1; name=$2; shift 2
  $MCC sweep knee-contact --compare controller.tactile_feedback=true,false \
    --set "sim.seed=$seed" --workers "$W" --quiet --out "$OUT/$name" "$@"
}
for seed in 0 1; do
  sweep $seed 1-friction-0.3 --set scene.block_friction=0.3
  sweep $seed 1-friction-0.4 --set scene.block_friction=0.4
  sweep $seed 2-dead-cells --set 'sim.dead_cells=[left_knee:13, left_knee:14, left_knee:19]'
  sweep $seed 3-noise-3N --set sim.tactile_noise=3.0
  sweep $seed 4-gain-error-20pct --set sim.tactile_gain_error=0.2
  sweep $seed 5-block-3cm-higher --set scene.block_height_error=0.03
  sweep $seed 6-block-3cm-lower --set scene.block_height_error=-0.03
  sweep $seed 7-push-lateral-40N-9s \
    --set 'pushes=[{"force": [0.0, 40.0, 0.0], "start": 9.0, "duration": 1.0}]'
  sweep $seed 8-push-back-60N-9.5s \
    --set 'pushes=[{"force": [-60.0, 0.0, 0.0], "start": 9.5, "duration": 1.0}]'
  sweep $seed 9-push-front-120N-8s \
    --set 'pushes=[{"force": [120.0, 0.0, 0.0], "start": 8.0, "duration": 1.0}]'
  sweep $seed 0-nominal
done
python scripts/robustness_table.py "$OUT"
