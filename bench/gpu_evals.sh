#!/usr/bin/env bash
# One GPU call: eval_paper.py (1000 scenes), eval_paper_no_stop.py (500 scenes) and
# eval_clear.py (200 scenes) side by side: their compiles overlap on the CPU cores and their
# GPU phases share the card, so each wall time is an upper bound. First, the TF32 check.
# The workdirs come back as one tarball (the device returns a capped number of files).
#   bash bench/gpu_evals.sh OUT_DIR
set -u
out=${1:?output folder}
mkdir -p "$out"
export XLA_PYTHON_CLIENT_PREALLOCATE=false  # several processes on one card, memory on demand
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$out/gpu.txt"
python3 bench/check_precision.py 2>&1 | grep -v -i warp | tee "$out/check_precision.txt"
run_eval() {  # config name, flags...
  local name=$1; shift
  local t0=$SECONDS
  python3 eval.py --config "configs/$name.py" --config.workdir="$out/$name" "$@" > "$out/$name.log" 2>&1
  echo "$name rc $? wall $((SECONDS - t0)) s" >> "$out/$name.log"
}
run_eval eval_paper &
run_eval eval_paper_no_stop --config.scenes="${NO_STOP_SCENES:-500}" &
run_eval eval_clear --config.scenes="${CLEAR_SCENES:-200}" &
wait
tar czf "$out/evals.tgz" -C "$out" eval_paper eval_paper_no_stop eval_clear && rm -rf "$out/eval_paper" "$out/eval_paper_no_stop" "$out/eval_clear"
for name in eval_paper eval_paper_no_stop eval_clear; do echo "== $name"; grep -v -i "warp\|it/s\]\|scene/s\]" "$out/$name.log" | tail -12; done
