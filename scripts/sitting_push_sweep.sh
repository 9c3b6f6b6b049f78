#!/bin/sh
# Sitting (paper Fig. 8) under a backward push: an extension of the paper's experiment, not its
# no-push condition (README "Status", sitting). A 1 s backward push on the base at 6.0 s, for
# the three variants (region updated from the sheets, full sheet as region, no tactile data),
# seed 0, one simulation at a time; each variant's magnitudes are walked outward and the
# variant is stopped after two consecutive falls. Then two pushes at 10.0 s (60 s runs) at the
# smallest magnitude at which the full-region variant fell, for both tactile variants. Then, per
# tactile variant, 60 s runs from the largest magnitude it withstood downward until one is
# withstood for 60 s (a slow fall can outlast the scenario's 35 s window). Then the table of
# scripts/sitting_push_table.py. About 30 runs of 35-60 s simulated, ~1.5-2.5 CPU-minutes each.
# Usage: sh scripts/sitting_push_sweep.sh [OUT_DIR]   (MCC: the mcc-drake command)
OUT=${1:-runs/sitting-push}
MCC=${MCC:-mcc-drake}
PY=${PY:-python}
VALUES="-40 -80 -120 -140 -160 -180 -200 -240"
run() {  # scenario, force, start[, duration] -> exit code 0 completed, 1 fell, else an error
  dir="$OUT/$1/F${2}@${3}${4:+_T$4}"
  if [ -f "$dir/summary.json" ]; then  # resume: a finished run is not re-run
    $PY -c "import json,sys; sys.exit(1 if json.load(open('$dir/summary.json'))['fell'] else 0)"
    return $?
  fi
  nice -n 5 $MCC run "$1" --push="$2,0,0@$3:1" --set sim.seed=0 ${4:+--set duration=$4} \
    --out "$dir" > "$dir.txt" 2>&1
}
mkdir -p "$OUT/sitting" "$OUT/sitting-full-region" "$OUT/sitting-no-tactile"
first_fall=""
for scenario in sitting-full-region sitting sitting-no-tactile; do
  falls=0
  for f in $VALUES; do
    run "$scenario" "$f" 6.0
    rc=$?
    if [ $rc -eq 0 ]; then
      falls=0
      case $scenario in sitting-no-tactile) ;; *) eval "held_$(echo $scenario | tr - _)=$f" ;; esac
    elif [ $rc -eq 1 ]; then
      falls=$((falls + 1))
      if [ "$scenario" = sitting-full-region ] && [ -z "$first_fall" ]; then first_fall=$f; fi
    else echo "run $scenario $f failed (exit $rc), see $OUT/$scenario/F${f}@6.0.txt" >&2; exit 2
    fi
    [ $falls -ge 2 ] && break
  done
done
if [ -n "$first_fall" ]; then
  for scenario in sitting-full-region sitting; do
    run "$scenario" "$first_fall" 10.0 60
    [ $? -le 1 ] || { echo "run $scenario $first_fall @10 failed" >&2; exit 2; }
  done
fi
for scenario in sitting-full-region sitting; do  # 60 s runs downward from the largest held
  held=$(eval echo "\$held_$(echo $scenario | tr - _)")
  [ -n "$held" ] || continue
  below=0
  for f in $(echo $VALUES | tr ' ' '\n' | sort -n); do  # -240 ... -40
    [ "$f" -eq "$held" ] && below=1
    [ $below -eq 1 ] || continue
    run "$scenario" "$f" 6.0 60
    rc=$?
    [ $rc -le 1 ] || { echo "run $scenario $f (60 s) failed" >&2; exit 2; }
    [ $rc -eq 0 ] && break
  done
done
$PY scripts/sitting_push_table.py "$OUT"
