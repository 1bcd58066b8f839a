#!/usr/bin/env bash
# One GPU session: eval_paper.py end to end, and bench_clutter.py compiling beside it and
# timing once the evaluation is done (so neither's timings share the card).
#   bash bench/gpu_eval_and_bench.sh OUT_DIR [extra eval.py flags...]
set -u
out=${1:?output folder}; shift
mkdir -p "$out"
export XLA_PYTHON_CLIENT_MEM_FRACTION=0.45  # two processes on one card
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$out/gpu.txt"
( python3 eval.py --config configs/eval_paper.py --config.workdir="$out/eval_paper" "$@" \
    > "$out/eval_paper.log" 2>&1; echo "eval rc $?" >> "$out/eval_paper.log"; touch "$out/eval_done" ) &
timeout "${BENCH_TIMEOUT_S:-560}" python3 bench/bench_clutter.py --worlds ${BENCH_WORLDS:-4096} \
    --wait_for "$out/eval_paper/summary.md" --wait_timeout_s "${BENCH_WAIT_S:-420}" --out "$out/bench_clutter.json" \
    2>&1 | grep -v -i "warp\|cuda_timer" > "$out/bench_clutter.log"
wait
grep -v -i "warp" "$out/eval_paper.log" | tail -80
tail -8 "$out/bench_clutter.log"
