#!/usr/bin/env bash
# One GPU call for the evaluations: the TF32 check; then, side by side, bench_planner.py
# (while the others compile: the card is idle then), eval_paper.py (1000 scenes),
# eval_paper_no_stop.py (NO_STOP_SCENES, default 300), eval_clear.py if RUN_CLEAR=1
# (CLEAR_SCENES, default 200) and bench_clutter.py at CLUTTER_WORLDS (default 4096) worlds,
# which times only after the evaluations are done (--wait_for). The evaluations' GPU phases
# share the card, so their wall times are upper bounds. Each eval workdir (its log inside) comes back as a tarball,
# and the markers stay out of OUT_DIR: the device returns at most 8 files. CLUTTER_ROWS="w8192
# ..." runs bench/gpu_clutter_sweep.sh with those rows (ROW_ARGS_*, ROW_MEM_* pass through)
# in place of the one bench_clutter.py, timed after the evaluations too.
#   [RUN_NO_STOP=0] [RUN_CLEAR=1] [RUN_CLUTTER=0] [CLUTTER_WORLDS=8192] [CLUTTER_ROWS=...] bash bench/gpu_session.sh OUT_DIR
set -u
. "$(dirname "$0")/gpu_lib.sh"
out=${1:?output folder}
mkdir -p "$out"
marks=$(mktemp -d)  # "done" markers
share_card "$out/session.txt"
python3 bench/check_precision.py 2>&1 | quiet_xla | tee -a "$out/session.txt"
run_eval() {  # config name, flags...
  local name=$1; shift
  local t0=$SECONDS
  mkdir -p "$out/$name"
  python3 eval.py --config "configs/$name.py" --config.workdir="$out/$name" "$@" > "$out/$name/run.log" 2>&1
  echo "$name rc $? wall $((SECONDS - t0)) s" >> "$out/$name/run.log"
  tar czf "$out/$name.tgz" -C "$out" "$name" && rm -rf "${out:?}/$name"  # one file back, even if the call runs out
  touch "$marks/$name.done"
}
run_eval eval_paper &
[ "${RUN_NO_STOP:-1}" = 1 ] && run_eval eval_paper_no_stop --config.scenes="${NO_STOP_SCENES:-300}" &
[ "${RUN_NO_STOP:-1}" = 1 ] || touch "$marks/eval_paper_no_stop.done"
[ "${RUN_CLEAR:-0}" = 1 ] && run_eval eval_clear --config.scenes="${CLEAR_SCENES:-200}" &
[ "${RUN_CLEAR:-0}" = 1 ] || touch "$marks/eval_clear.done"
worlds=${CLUTTER_WORLDS:-4096}
evals_done="$marks/eval_paper.done $marks/eval_paper_no_stop.done $marks/eval_clear.done"
if [ -n "${CLUTTER_ROWS:-}" ]; then
  ROWS=$CLUTTER_ROWS RUN_PLANNER=0 WAIT_FOR=$evals_done bash bench/gpu_clutter_sweep.sh "$out/clutter" > /dev/null 2>&1 &
  RUN_CLUTTER=0
fi
# shellcheck disable=SC2086  # $evals_done: one word per marker
[ "${RUN_CLUTTER:-1}" = 1 ] && timeout "${BENCH_TIMEOUT_S:-540}" python3 bench/bench_clutter.py --worlds "$worlds" --ray_chunks $((worlds / 32)) \
  --out "$out/bench_clutter.json" --wait_for $evals_done --wait_timeout_s 500 2>&1 \
  | quiet_xla > "$out/bench_clutter.log" &
python3 bench/bench_planner.py 2>&1 | quiet_xla > "$out/bench_planner.txt"
wait
tail -16 "$out/bench_planner.txt"
for name in eval_paper eval_paper_no_stop eval_clear; do
  [ -f "$out/$name.tgz" ] || continue
  echo "== $name"; tar xzOf "$out/$name.tgz" "$name/run.log" | grep -v -i "warp\|it/s\]\|scene/s\]" | tail -6
done
[ -f "$out/bench_clutter.log" ] && tail -5 "$out/bench_clutter.log"
[ -f "$out/clutter/summary.txt" ] && cat "$out/clutter/summary.txt"
