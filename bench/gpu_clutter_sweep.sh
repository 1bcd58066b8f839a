#!/usr/bin/env bash
# One GPU call: bench_clutter.py at 256 ... 8192 worlds, and at 4096 worlds with a model
# that holds only 5 objects (how much the parked objects' degrees of freedom cost).
# Every process compiles at once (16 CPU cores); they time one after another (--wait_for),
# so no two timings share the card.
#   bash bench/gpu_clutter_sweep.sh OUT_DIR
set -u
out=${1:?output folder}
mkdir -p "$out"
export XLA_PYTHON_CLIENT_PREALLOCATE=false
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$out/gpu.txt"
bench() {  # name, args...  (each touches $out/NAME.compiled once compiled, $out/NAME.done at the end)
  local name=$1; shift
  timeout "${BENCH_TIMEOUT_S:-570}" python3 bench/bench_clutter.py "$@" --out "$out/$name.json" \
    --compiled_marker "$out/$name.compiled" --wait_timeout_s 560 2>&1 | grep -v -i -E "warp|cuda_timer|constant.fold|slow_operation|this isn't|xla has some|if you'd like|^\s*%|^$|operation took" > "$out/$name.log"
  touch "$out/$name.done"
}
# The first job times (and measures C MuJoCo on all cores) only once the others are compiled.
bench small --worlds 256 1024 --wait_for "$out/w4096.compiled" "$out/w8192.compiled" "$out/five.compiled" &
bench w4096 --worlds 4096 --wait_for "$out/small.done" &
bench w8192 --worlds 8192 --wait_for "$out/w4096.done" &
bench five --worlds 4096 --object_set brown_brick,sprite_can,spoon,banana,clamp --wait_for "$out/w8192.done" &
wait
for name in small w4096 w8192 five; do echo "== $name"; tail -4 "$out/$name.log"; done
