#!/usr/bin/env bash
# Packs warp-lang for the device machine, which has none and takes at most 64 MiB a call:
# the wheel (149 MB) without its CPU compiler (warp-clang.so, only for CPU kernels), examples
# and tests, as one xz tarball (~79 MB) split into .wp1/ (27 MB: fits beside .whl_mj and
# .whl_eval) and .wp2/ (the rest). Both folders are git-ignored. Then two calls in a row on
# one warm machine (it goes back after 30 s idle):
#   1. carry [".whl_mj", ".whl_eval", ".wp1"]:
#      mkdir -p /tmp/wparts && cp .wp1/* /tmp/wparts/ && python3 -m pip install -q --no-index
#      --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site .whl_mj/*.whl .whl_eval/*.whl
#      (anything else may follow, e.g. a JAX bench row)
#   2. carry [".wp2"]:
#      [ -f /tmp/wparts/part00 ] || exit 3; cat /tmp/wparts/* .wp2/* | xz -dc | tar x -C /tmp/site
#      && export PYTHONPATH=/tmp/site:$PWD && ROWS="w8192 warp" ROW_ARGS_warp="--worlds 8192
#      --ray_chunks 256 --config physics_impl=warp" ROW_MEM_warp=0.45 ROW_MEM_w8192=0.4
#      RUN_PLANNER=0 bash bench/gpu_clutter_sweep.sh $OUT/c
# (Warp allocates some memory outside XLA's pool: keep the memory fractions below 0.9.)
#   bash bench/pack_warp.sh [WARP_VERSION]
set -euo pipefail
cd "$(dirname "$0")/.."
version=${1:-1.19.0}
work=$(mktemp -d)
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
  --platform manylinux_2_28_x86_64 -d "$work" "warp-lang==$version"
mkdir "$work/site"
(cd "$work/site" && unzip -q "$work"/warp_lang-*.whl)
rm -rf "$work/site/warp/bin/warp-clang.so" "$work/site/warp/examples" "$work/site/warp/tests"
tar cf - -C "$work/site" . | xz -9e -T0 > "$work/warp.tar.xz"
rm -rf .wp1 .wp2 && mkdir .wp1 .wp2
split -b 27000000 -d "$work/warp.tar.xz" "$work/part"
mv "$work/part00" .wp1/ && mv "$work"/part* .wp2/
grep -qx '/.wp1/' .git/info/exclude || printf '/.wp1/\n/.wp2/\n' >> .git/info/exclude
du -sh .wp1 .wp2
rm -rf "$work"
