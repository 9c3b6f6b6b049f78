#!/bin/sh
# Issue 14: the knee-contact scenario under one fault class per sweep, tactile feedback on and
# off, two noise seeds each; then the table of scripts/robustness_table.py (README "Tactile
# feedback under faults"). About 40 runs: ~40 min with 2 workers on a loaded 2-core machine.
# Usage: sh scripts/robustness_sweep.sh [OUT_DIR] [WORKERS]
set -e
OUT=${1:-runs/robustness}
W=${2:-2}
sweep() {  # name, then --set overrides
  name=$1; shift
  mcc-drake sweep knee-contact --compare controller.tactile_feedback=true,false --seeds 2 \
    --workers "$W" --quiet --out "$OUT/$name" "$@"
}
sweep 0-nominal
sweep 1-friction-0.3 --set scene.block_friction=0.3
sweep 2-dead-cells --set 'sim.dead_cells=[left_knee:13, left_knee:14, left_knee:19]'
sweep 3-noise-3N --set sim.tactile_noise=3.0
sweep 4-gain-error-20pct --set sim.tactile_gain_error=0.2
sweep 5-block-3cm-higher --set scene.block_height_error=0.03
sweep 6-block-3cm-lower --set scene.block_height_error=-0.03
sweep 7-push-lateral-40N-9s --set 'pushes=[{"force": [0.0, 40.0, 0.0], "start": 9.0, "duration": 1.0}]'
sweep 8-push-back-60N-9.5s --set 'pushes=[{"force": [-60.0, 0.0, 0.0], "start": 9.5, "duration": 1.0}]'
python scripts/robustness_table.py "$OUT"
