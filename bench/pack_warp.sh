#!/usr/bin/env bash
# Packs warp-lang for a GPU machine that has none and takes at most 64 MiB per transfer (the
# working tree included): the wheel (149 MB) without its CPU compiler (warp-clang.so, only for
# CPU kernels), examples and tests, as one xz tarball (~79 MB) in four parts of at most 20 MB,
# .wp1/ ... .wp4/ (git-ignored), with the tarball's SHA-256 in .wp1/warp.sha256. Four parts,
# because two calls cannot carry it beside the MuJoCo wheels (.whl/, 22 MB) and a working tree
# of 15-20 MB: bench/device_queue.sh carries .wp1 in its first call, .wp2 and .wp3 in its
# second, .wp4 in its third, and stashes each part in /tmp/wparts on the machine. Then:
#   cat /tmp/wparts/part* | xz -dc | tar x -C /tmp/site && export PYTHONPATH=/tmp/site:$PWD
#   python bench/bench_clutter.py --worlds 8192 --ray_chunks 256 --config physics_impl=warp
# (Warp allocates some memory outside XLA's pool: keep XLA_PYTHON_CLIENT_MEM_FRACTION below 0.9.)
#   bash bench/pack_warp.sh [WARP_VERSION]
set -euo pipefail
cd "$(dirname "$0")/.."
version=${1:-1.20.1}
work=$(mktemp -d)
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
  --platform manylinux_2_28_x86_64 -d "$work" "warp-lang==$version"
mkdir "$work/site"
(cd "$work/site" && unzip -q "$work"/warp_lang-*.whl)
rm -rf "$work/site/warp/bin/warp-clang.so" "$work/site/warp/examples" "$work/site/warp/tests"
tar cf - -C "$work/site" . | xz -9e -T0 > "$work/warp.tar.xz"
split -b 20000000 -d "$work/warp.tar.xz" "$work/part"
parts=("$work"/part*)
if [ "${#parts[@]}" -ne 4 ]; then
  echo "pack_warp: warp-lang $version packs into ${#parts[@]} parts of 20 MB, the queue expects 4" >&2
  exit 1
fi
rm -rf .wp1 .wp2 .wp3 .wp4 .wp
for i in 1 2 3 4; do mkdir ".wp$i" && mv "${parts[$((i - 1))]}" ".wp$i/"; done
(cd "$work" && sha256sum warp.tar.xz | cut -d' ' -f1) > .wp1/warp.sha256
du -sh .wp1 .wp2 .wp3 .wp4
rm -rf "$work"
