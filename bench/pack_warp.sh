#!/usr/bin/env bash
# Packs warp-lang for a GPU machine that has none and takes at most 64 MiB per transfer:
# the wheel (149 MB) without its CPU compiler (warp-clang.so, only for CPU kernels), examples
# and tests, as one xz tarball (~79 MB) split into .wp1/ (27 MB: fits beside the MuJoCo
# wheels in .whl/) and .wp2/ (the rest); both folders are git-ignored. On the GPU machine,
# after the first part has been copied to /tmp/wparts and the second arrives:
#   cat /tmp/wparts/* .wp2/* | xz -dc | tar x -C /tmp/site && export PYTHONPATH=/tmp/site:$PWD
#   python bench/bench_clutter.py --worlds 8192 --ray_chunks 256 --config physics_impl=warp
# (Warp allocates some memory outside XLA's pool: keep XLA_PYTHON_CLIENT_MEM_FRACTION below 0.9.)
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
du -sh .wp1 .wp2
rm -rf "$work"
