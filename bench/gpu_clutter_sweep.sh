#!/usr/bin/env bash
# One GPU call: bench_planner.py first, then bench_clutter.py rows side by side: each
# process compiles at once (16 CPU cores) and times only after the row before it is done
# (--wait_for), so no two timings share the card. Rows (ROWS, default "w1024 w4096
# w8192"): wN = N worlds of exp2 scenes; tf32 = 4096 worlds with TF32 matmuls; pairsK = 8192
# worlds with max_geom_pairs K (default 32: narrow-phase pairs per geom-type group); base_<row> =
# that row run from the checkout in BASELINE (an older commit, e.g. `git archive ed557df | tar
# x -C baseline`), the same-run reference for a change. BREAKDOWN_WORLDS=N adds
# bench/physics_breakdown.py at N worlds (compiled beside the rows, timed after them). Any other
# row name R takes its bench_clutter.py arguments from ROW_ARGS_R, e.g.
#   ROWS="w8192 fast" ROW_ARGS_fast="--worlds 8192 --ray_chunks 64 --config schedule.hold_s=0.06"
# and ROW_MEM_R (any row) overrides its memory fraction. WAIT_FOR="FILE..." holds the first
# timing back until those files exist too (gpu_session.sh: its evaluations are done).
# Everything comes back as OUT_DIR/summary.txt + OUT_DIR/sweep.tgz (the device returns at
# most 8 files; the markers live in a temporary folder). RUN_PLANNER=0 skips bench_planner.
#   [ROWS="w4096 w8192"] [MEM_FRACTION=0.45] bash bench/gpu_clutter_sweep.sh OUT_DIR
set -u
. "$(dirname "$0")/gpu_lib.sh"
out=${1:?output folder}
rows=${ROWS:-w1024 w4096 w8192}
mkdir -p "$out/sweep"
marks=$(mktemp -d)
# Several processes share the card: cap each (on 2026-12-13 two rows died out of memory while
# the others held what their compilation's autotuning had grown to). Default: an equal share
# of 90% (at 0.15 an 8192-world row ran out of an H100's 80 GB; 0.45 with two rows did not).
n_rows=$(echo $rows | wc -w)
export XLA_PYTHON_CLIENT_MEM_FRACTION=${MEM_FRACTION:-$(awk -v n="$n_rows" 'BEGIN { printf "%.2f", 0.9 / (n > 0 ? n : 1) }')}
share_card "$out/summary.txt"
[ "${RUN_PLANNER:-1}" = 1 ] && python3 bench/bench_planner.py 2>&1 | quiet_xla > "$out/sweep/bench_planner.txt"
[ "${RUN_PLANNER:-1}" = 1 ] && tail -17 "$out/sweep/bench_planner.txt" >> "$out/summary.txt"
args_of() {
  local row=${1#base_}
  local custom="ROW_ARGS_$row"
  if [ -n "${!custom:-}" ]; then echo "${!custom}"; return; fi
  case $row in
    tf32) echo "--worlds 4096 --ray_chunks 32 --precision tensorfloat32" ;;
    pairs*) echo "--worlds 8192 --ray_chunks 256 --physics max_geom_pairs=${row#pairs}" ;;
    w4096) echo "--worlds 4096 --ray_chunks 128" ;;
    w16384) echo "--worlds 16384 --ray_chunks 512" ;;
    w8192) echo "--worlds 8192 --ray_chunks 256" ;;  # 64 passes (1200 rays x 8192 worlds x 50 slot geoms) wanted 18 GB each
    w*) echo "--worlds ${row#w}" ;;
  esac
}
first=1; prev=""
for name in $rows; do
  if [ $first = 1 ]; then  # the first row times (and measures C MuJoCo) once all are compiled
    wait_args="${WAIT_FOR:-} $(for r in $rows; do [ "$r" = "$name" ] || printf '%s ' "$marks/$r.compiled"; done)"
    first=0
  else
    wait_args="$marks/$prev.done"
  fi
  src=.; [ "${name#base_}" != "$name" ] && src=${BASELINE:?base_ rows need BASELINE}
  mem="ROW_MEM_$name"
  (
    cd "$src" || exit
    export XLA_PYTHON_CLIENT_MEM_FRACTION=${!mem:-$XLA_PYTHON_CLIENT_MEM_FRACTION}
    # shellcheck disable=SC2086
    PYTHONPATH="$PWD:${PYTHONPATH:-}" timeout "${BENCH_TIMEOUT_S:-470}" python3 bench/bench_clutter.py $(args_of "$name") \
      --out "$out/sweep/$name.json" --compiled_marker "$marks/$name.compiled" --wait_for $wait_args --wait_timeout_s 560 2>&1 \
      | quiet_xla > "$out/sweep/$name.log"
    touch "$marks/$name.compiled" "$marks/$name.done"  # also when it failed: the others must not wait for it
  ) &
  prev=$name
done
if [ -n "${BREAKDOWN_WORLDS:-}" ]; then
  timeout "${BENCH_TIMEOUT_S:-470}" python3 bench/physics_breakdown.py --worlds "$BREAKDOWN_WORLDS" \
    --wait_for "$marks/$prev.done" --wait_timeout_s 560 2>&1 | quiet_xla > "$out/sweep/breakdown.txt" &
fi
wait
for name in $rows; do echo "== $name"; tail -4 "$out/sweep/$name.log"; done >> "$out/summary.txt"
[ -f "$out/sweep/breakdown.txt" ] && tail -10 "$out/sweep/breakdown.txt" >> "$out/summary.txt"
tar czf "$out/sweep.tgz" -C "$out" sweep && rm -rf "${out:?}/sweep"
cat "$out/summary.txt"
