#!/usr/bin/env bash
# One GPU call: eval_paper.py and eval_clear.py side by side (compiles overlap on the CPU
# cores; their GPU phases share the card, so wall times are upper bounds), then
# bench_planner.py alone. The workdirs come back as one tarball (the device returns a
# capped number of files).
#   bash bench/gpu_evals.sh OUT_DIR [extra eval_clear.py flags...]
set -u
out=${1:?output folder}; shift
mkdir -p "$out"
export XLA_PYTHON_CLIENT_PREALLOCATE=false  # two processes on one card, memory on demand
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$out/gpu.txt"
python3 bench/check_precision.py 2>&1 | grep -v -i warp | tee "$out/check_precision.txt"
run_eval() {  # name, flags...
  local name=$1; shift
  local t0=$SECONDS
  python3 eval.py --config "configs/$name.py" --config.workdir="$out/$name" "$@" > "$out/$name.log" 2>&1
  echo "$name rc $? wall $((SECONDS - t0)) s" >> "$out/$name.log"
}
run_eval eval_paper &
run_eval eval_clear "$@" &
wait
python3 bench/bench_planner.py 2>&1 | grep -v -i "warp" > "$out/bench_planner.txt"
tar czf "$out/evals.tgz" -C "$out" eval_paper eval_clear && rm -rf "$out/eval_paper" "$out/eval_clear"
for name in eval_paper eval_clear; do grep -v -i "warp\|it/s\]\|scene/s" "$out/$name.log" | tail -25; done
tail -16 "$out/bench_planner.txt"
