#!/usr/bin/env bash
# One GPU call: bench_clutter.py at 256 ... 8192 worlds; at 4096 worlds with a model that
# holds only 5 objects (what the parked objects' degrees of freedom cost) and with TF32
# matmuls (what full float32 costs); then bench_planner.py.
# Every process compiles at once (16 CPU cores); they time one after another (--wait_for),
# so no two timings share the card.
#   bash bench/gpu_clutter_sweep.sh OUT_DIR
set -u
. "$(dirname "$0")/gpu_lib.sh"
out=${1:?output folder}
mkdir -p "$out"
export XLA_PYTHON_CLIENT_PREALLOCATE=false
# Six processes share the card: cap each (on 2026-12-13 two rows died out of memory while
# the others held what their compilation's autotuning had grown to).
export XLA_PYTHON_CLIENT_MEM_FRACTION=${MEM_FRACTION:-0.15}
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$out/gpu.txt"
bench() {  # name, args...  (each touches $out/NAME.compiled once compiled, $out/NAME.done at the end)
  local name=$1; shift
  timeout "${BENCH_TIMEOUT_S:-470}" python3 bench/bench_clutter.py "$@" --out "$out/$name.json" \
    --compiled_marker "$out/$name.compiled" --wait_timeout_s 560 2>&1 | quiet_xla > "$out/$name.log"
  touch "$out/$name.compiled" "$out/$name.done"  # also when it failed: the others must not wait for it
}
# The first job times (and measures C MuJoCo on all cores) only once the others are compiled.
bench w256 --worlds 256 --wait_for "$out"/{w1024,w4096,w8192,five,tf32}.compiled &
bench w1024 --worlds 1024 --wait_for "$out/w256.done" &
# More ray passes at more worlds: one pass over 4800 rays x 4096 worlds x 40 geoms wanted 8.8 GB.
bench w4096 --worlds 4096 --ray_chunks 32 --wait_for "$out/w1024.done" &
bench w8192 --worlds 8192 --ray_chunks 64 --wait_for "$out/w4096.done" &
bench five --worlds 4096 --ray_chunks 32 --object_set brown_brick,sprite_can,spoon,banana,clamp --wait_for "$out/w8192.done" &
bench tf32 --worlds 4096 --ray_chunks 32 --precision tensorfloat32 --wait_for "$out/five.done" &
wait
python3 bench/bench_planner.py 2>&1 | quiet_xla > "$out/bench_planner.txt"
tail -16 "$out/bench_planner.txt"
for name in w256 w1024 w4096 w8192 five tf32; do echo "== $name"; tail -4 "$out/$name.log"; done
